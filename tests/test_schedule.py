"""The training loop's learning-rate schedules: the cosine's values, the rate each epoch
really trains with, a resumed cosine run identical to an unbroken one, and the records that
decide "up to date" and which work folder a run resumes."""

import math

import numpy as np
import pytest
import torch
from torch import nn

from pano_policy.training.loop import Schedule, Trainer, accelerator_for


def _schedule(lr_schedule: str, epochs: int = 4) -> Schedule:
    return Schedule(epochs=epochs, batch_size=8, learning_rate=1e-2, seed=0,
                    lr_schedule=lr_schedule)


def test_the_cosine_falls_from_the_learning_rate_towards_zero():
    s = _schedule("cosine", epochs=4)
    rates = [s.lr(e) for e in range(1, 5)]
    assert rates[0] == pytest.approx(1e-2)
    assert rates == sorted(rates, reverse=True) and rates[-1] > 0
    assert rates[2] == pytest.approx(1e-2 * 0.5 * (1 + math.cos(math.pi / 2)))
    assert {_schedule("constant").lr(e) for e in range(1, 5)} == {1e-2}


def test_a_constant_schedule_records_what_it_recorded_before_it_had_a_choice():
    with pytest.raises(ValueError, match="cosine"):
        _schedule("linear")
    assert "lr_schedule" not in _schedule("constant").describe()
    assert _schedule("cosine").describe()["lr_schedule"] == "cosine"
    # a constant schedule's longer run resumes a shorter one's; a cosine's rates depend on the
    # epochs, so its work folder does too
    assert _schedule("constant", 4).work_key() == _schedule("constant", 9).work_key()
    assert _schedule("cosine", 4).work_key() != _schedule("cosine", 9).work_key()


class _Regression(nn.Module):
    def __init__(self):
        super().__init__()
        self.linear = nn.Linear(3, 1)

    def forward(self, batch):
        loss = ((self.linear(batch["x"]) - batch["y"]) ** 2).mean()
        return loss, {}


class _Stop(Exception):
    pass


def _run(work, schedule, stop_at=None):
    """Train a small regression; returns its weights and the rate each epoch trained at."""
    torch.manual_seed(0)
    model = _Regression()
    trainer = Trainer(model, model.parameters(), schedule, work, accelerator_for("cpu"),
                      "test_loss", higher_is_better=False)
    trainer.resume()
    data = np.random.default_rng(1).normal(size=(32, 3)).astype(np.float32)
    rates = {}

    def train(rng, rank, world):
        epoch = len(trainer.history) + 1
        if epoch == stop_at:
            raise _Stop
        rates[epoch] = trainer.optimizer.param_groups[0]["lr"]
        for rows in np.array_split(rng.permutation(32), 4):
            x = torch.from_numpy(data[rows])
            yield {"x": x, "y": x.sum(1, keepdim=True)}

    def evaluate(model):
        x = torch.from_numpy(data)
        return {"test_loss": model({"x": x, "y": x.sum(1, keepdim=True)})[0].item()}

    trainer.fit(train, 4, evaluate, progress=False)
    return trainer.unwrapped.state_dict(), rates


def test_each_epoch_trains_at_its_rate_and_a_resumed_cosine_run_is_an_unbroken_one(tmp_path):
    schedule = _schedule("cosine", epochs=5)
    whole, rates = _run(tmp_path / "whole", schedule)
    assert rates == {e: pytest.approx(schedule.lr(e)) for e in range(1, 6)}
    with pytest.raises(_Stop):
        _run(tmp_path / "broken", schedule, stop_at=3)
    resumed, later = _run(tmp_path / "broken", schedule)
    assert sorted(later) == [3, 4, 5]  # epochs 1 and 2 came from the checkpoint
    for key, value in whole.items():
        assert torch.equal(value, resumed[key]), key
