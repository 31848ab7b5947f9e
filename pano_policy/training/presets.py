"""Training presets, named like the datasets' (``tiny``, ``default``, ``paper``)."""

from __future__ import annotations

from dataclasses import dataclass

from pano_dataset.errors import PanoError


@dataclass(frozen=True)
class Stage:
    """One model's epochs, batch size and learning-rate schedule in a preset."""

    epochs: int
    batch_size: int
    lr_schedule: str = "constant"
    """``constant`` (the paper's) or ``cosine`` (``training.loop.Schedule``)."""


@dataclass(frozen=True)
class TrainPreset:
    """What ``pano-policy train --preset NAME`` trains with; every value can be overridden."""

    encoder_layers: int
    """Stride-2 layers of the autoencoder: the paper's 6, but 5 for ``tiny``'s 32² images
    (6 halvings of 32 leave nothing)."""
    autoencoder: Stage
    nav: Stage
    goal_checker: Stage
    learning_rate: float = 1e-3
    """The paper's, for all three."""


PRESETS = {
    # seconds, on the tiny datasets (32²): for tests and trying things out
    "tiny": TrainPreset(5, Stage(2, 32), Stage(3, 32), Stage(3, 32)),
    # the default datasets (64²) on a 2-core CPU: docs/models.md gives the times. The policy
    # and the goal checker go down a cosine: the policy's 25 epochs then navigate better, and
    # the goal checker's 100 score what the paper's 300 at a constant rate do
    "default": TrainPreset(6, Stage(8, 64), Stage(25, 256, "cosine"),
                           Stage(100, 256, "cosine")),
    # the paper's epochs (256², a GPU)
    "paper": TrainPreset(6, Stage(200, 64), Stage(200, 256), Stage(300, 256)),
}


def preset(name: str) -> TrainPreset:
    if name not in PRESETS:
        raise PanoError(f"unknown training preset {name!r}; choose one of {', '.join(PRESETS)}")
    return PRESETS[name]
