"""One model's training: epochs on ``accelerate.Accelerator`` (CPU or GPU alike, and
data-parallel over several processes when launched so), a checkpoint after every epoch, the
best epoch on the test split kept, and an interrupted run resumed from its last checkpoint.

The work folder holds ``epoch-NNNN/`` (accelerate's state: weights, optimiser, RNG, plus
``history.json``; only the last is kept) and ``best.safetensors``. Each is written under a
``.partial`` name and renamed when complete, so a kill leaves the previous epoch intact.

Under several processes the batches are the same as in one (``batches``): each process trains
on its share of every batch. The main process alone evaluates, writes the work folder and
prints; the others wait for it.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from accelerate import Accelerator
from accelerate.utils import broadcast_object_list, send_to_device
from safetensors.torch import load_file, save_file
from torch import nn

from pano_dataset.atomic import atomic_write, is_partial, partial_path

CHECKPOINT = "epoch-{:04d}"
BEST = "best.safetensors"
LR_SCHEDULES = ("constant", "cosine")


@dataclass(frozen=True)
class Schedule:
    """How long and how one model trains."""

    epochs: int
    batch_size: int
    learning_rate: float
    seed: int
    lr_schedule: str = "constant"
    """``constant``: ``learning_rate`` throughout (the paper's Adam); ``cosine``: ``learning_rate``
    in the first epoch, then down a half cosine towards 0 after the last, one value per epoch
    (a pure function of the epoch, so a resumed run goes on exactly as an unbroken one)."""

    def __post_init__(self):
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule must be one of {', '.join(LR_SCHEDULES)}, got "
                             f"{self.lr_schedule!r}")

    def lr(self, epoch: int) -> float:
        """The learning rate of ``epoch`` (1-based)."""
        if self.lr_schedule == "constant":
            return self.learning_rate
        return self.learning_rate * 0.5 * (1 + math.cos(math.pi * (epoch - 1) / self.epochs))

    def describe(self) -> dict:
        """The schedule as recorded in ``training.json``, whose hash decides "up to date": a
        constant schedule leaves ``lr_schedule`` out, so models trained before it existed
        stay up to date."""
        record = asdict(self)
        if self.lr_schedule == "constant":
            del record["lr_schedule"]
        return record

    def work_key(self) -> dict:
        """What the work folder is keyed by: the epochs too where the learning rate depends
        on them, so that only a constant schedule's longer run resumes a shorter one's."""
        key = self.describe()
        if self.lr_schedule == "constant":
            key["epochs"] = None
        return key


def accelerator_for(device: str) -> Accelerator:
    """``auto`` uses a GPU where there is one; ``cpu`` / ``cuda`` force it."""
    if device not in ("auto", "cpu", "cuda"):
        raise ValueError(f"device must be auto, cpu or cuda, got {device!r}")
    return Accelerator(cpu=device == "cpu" or (device == "auto" and not torch.cuda.is_available()))


def batches(indices: np.ndarray, batch_size: int, rng: np.random.Generator, world: int = 1
            ) -> Iterator[np.ndarray]:
    """A shuffled pass over ``indices`` in batches of ``batch_size`` (the last one smaller),
    the same whatever the number of processes ``world``: process ``rank`` trains on
    ``batch[rank::world]``, so all take the same steps. A last batch with fewer than two
    examples per process is dropped (BatchNorm cannot train on one)."""
    order = rng.permutation(indices)
    for at in range(0, len(order), batch_size):
        chunk = order[at:at + batch_size]
        if len(chunk) >= 2 * world:
            yield chunk


def _last_checkpoint(work: Path) -> Path | None:
    done = sorted(p for p in work.glob("epoch-*") if p.is_dir() and not is_partial(p))
    return done[-1] if done else None


def _replace_dir(tmp: Path, final: Path) -> None:
    shutil.rmtree(final, ignore_errors=True)
    tmp.replace(final)


class Trainer:
    """Trains ``model`` (whose ``forward(batch)`` gives ``(loss, info)``) for a schedule."""

    def __init__(self, model: nn.Module, params, schedule: Schedule, work: Path,
                 accelerator: Accelerator, score: str, higher_is_better: bool):
        self.schedule, self.work, self.acc = schedule, work, accelerator
        self.score, self.higher = score, higher_is_better
        torch.manual_seed(schedule.seed)
        optimizer = torch.optim.Adam(params, lr=schedule.learning_rate)
        self.model, self.optimizer = accelerator.prepare(model, optimizer)
        self.history: list[dict] = []

    @property
    def unwrapped(self) -> nn.Module:
        return self.acc.unwrap_model(self.model)

    def resume(self) -> int:
        """Load the last checkpoint in the work folder, every process the same: the epochs
        already done (0 where the checkpoint is past this schedule's epochs: that run starts
        afresh)."""
        last = _last_checkpoint(self.work)
        history = json.loads((last / "history.json").read_text()) if last else []
        if len(history) > self.schedule.epochs:
            history = []
            self.acc.wait_for_everyone()  # every process has looked before it goes
            if self.acc.is_main_process:
                shutil.rmtree(self.work)
        elif history:
            self.acc.load_state(str(last))
        self.history = history
        self.acc.wait_for_everyone()  # loaded everywhere before the main process rotates it
        return len(history)

    def best_state(self) -> dict[str, torch.Tensor]:
        return load_file(self.work / BEST)

    def best(self) -> dict:
        key = self.score
        pick = max if self.higher else min
        return pick(self.history, key=lambda h: h[key])

    def fit(self, train: Callable[[np.random.Generator, int, int], Iterator[dict]],
            steps: int, evaluate: Callable[[nn.Module], dict], progress: bool = True) -> list[dict]:
        """Run the remaining epochs: ``train(rng, rank, world)`` yields this process's batches
        of one epoch (``steps`` of them, for the bar); ``evaluate(model)`` gives the test
        metrics, among them ``self.score`` (on the main process). Returns one record per
        epoch, the same on every process."""
        from tqdm import tqdm

        acc = self.acc
        for epoch in range(len(self.history) + 1, self.schedule.epochs + 1):
            rng = np.random.default_rng([self.schedule.seed, epoch])
            start = time.perf_counter()
            self.model.train()
            total, count = 0.0, 0
            for group in self.optimizer.param_groups:
                group["lr"] = self.schedule.lr(epoch)
            bar = tqdm(train(rng, acc.process_index, acc.num_processes), total=steps,
                       desc=f"epoch {epoch}/{self.schedule.epochs}", unit="batch",
                       disable=not (progress and acc.is_main_process), leave=False)
            for batch in bar:
                loss, _ = self.model(send_to_device(batch, acc.device))
                self.optimizer.zero_grad(set_to_none=True)
                acc.backward(loss)
                self.optimizer.step()
                total, count = total + loss.item(), count + 1
                bar.set_postfix(loss=f"{total / count:.4f}")
            bar.close()
            # the mean batch loss over every process's batches
            total, count = acc.reduce(torch.tensor([total, count], dtype=torch.float64,
                                                   device=acc.device), "sum").tolist()
            record = None
            if acc.is_main_process:
                self.model.eval()
                with torch.no_grad():
                    metrics = evaluate(self.unwrapped)
                record = {"epoch": epoch, "train_loss": total / max(count, 1), **metrics,
                          "seconds": round(time.perf_counter() - start, 2)}
            record = broadcast_object_list([record])[0]
            self.history.append(record)
            self._checkpoint(epoch, record)
        return self.history

    def _checkpoint(self, epoch: int, record: dict) -> None:
        """Every process saves its part of accelerate's state (its RNG) into the main
        process's ``.partial`` folder, which the main process then completes and renames."""
        main = self.acc.is_main_process
        final = self.work / CHECKPOINT.format(epoch)
        tmp = partial_path(final)
        if main:
            self.work.mkdir(parents=True, exist_ok=True)
            if self.best()["epoch"] == epoch:
                state = {k: v.contiguous() for k, v in self.unwrapped.state_dict().items()}
                atomic_write(self.work / BEST, lambda tmp: save_file(state, tmp))
            shutil.rmtree(tmp, ignore_errors=True)
        self.acc.wait_for_everyone()
        self.acc.save_state(str(tmp))
        self.acc.wait_for_everyone()
        if not main:
            return
        (tmp / "history.json").write_text(json.dumps(self.history, indent=1))
        _replace_dir(tmp, final)
        for old in self.work.glob("epoch-*"):
            if old != final:
                shutil.rmtree(old, ignore_errors=True)
        print(f"epoch {epoch}/{self.schedule.epochs}: "
              + ", ".join(f"{k} {v:.4f}" for k, v in record.items()
                          if k != "epoch" and isinstance(v, float)), flush=True)
