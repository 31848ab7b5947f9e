"""The goal set: goal locations in free space, each seen by an 8-view panorama, split by goal."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import PanoError
from ..sim.navmap import NavMap
from ..sim.pose import Pose2D

TEST_FRACTION = 0.2  # the paper's 80/20


@dataclass(frozen=True)
class Goal:
    """Goal ``index`` (its episode in ``<env>-panoramas``): location, heading of view 0, split."""

    index: int
    pose: Pose2D
    split: str  # train | test


def split_counts(n: int, test_fraction: float = TEST_FRACTION) -> tuple[int, int]:
    """(train, test) goal counts: at least one test goal, at least one train goal."""
    if n < 2:
        raise PanoError(f"need at least 2 goals (one train, one test), got {n}")
    n_test = min(n - 1, max(1, round(n * test_fraction)))
    return n - n_test, n_test


def sample_goals(navmap: NavMap, n: int, rng: np.random.Generator) -> list[Goal]:
    """``n`` goals at uniformly drawn free cells with uniform view-0 headings. Goals are iid,
    so the first 80 % are a random train split and the rest the test split (train first, the
    order LeRobot's contiguous ``splits`` need)."""
    n_train, _ = split_counts(n)
    poses = navmap.sample_poses(rng, n)
    return [Goal(k, p, "train" if k < n_train else "test") for k, p in enumerate(poses)]
