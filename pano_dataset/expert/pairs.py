"""Goal-checker pairs: current views near a goal of the goal set (positives) or away from it
(negatives, hard and easy).

A pair is a current view and a goal; the goal's panorama is episode ``goal.index`` of the
sibling ``<env>-panoramas`` root, so a pair dataset stores only the current views. Distances
are checked on the poses as the dataset stores them (float32), so every stored positive is
within the radius and every stored negative outside it exactly.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass
from enum import IntEnum

import numpy as np

from ..errors import PanoError
from ..sim.navmap import NavMap
from ..sim.pose import Pose2D


class PairKind(IntEnum):
    """What a current view is to its goal: the datasets' ``pair.kind`` values."""

    POSITIVE = 0
    HARD_NEGATIVE = 1
    EASY_NEGATIVE = 2


POSITIVE, HARD_NEGATIVE, EASY_NEGATIVE = PairKind
PAIR_KINDS = [k.name.lower() for k in PairKind]  # "positive", "hard_negative", "easy_negative"


@dataclass(frozen=True)
class PairSampling:
    """Where the goal checker's current views are drawn (docs/dataset-format.md)."""

    positive_radius: float = 0.1
    """Metres: positives lie within this distance of the goal (the trajectories' end
    tolerance)."""
    negative_min: float = 1.0
    """Metres: negatives lie at least this far from the goal."""
    hard_max: float = 2.0
    """Metres: hard negatives lie ``negative_min``..``hard_max`` away, the goal in sight."""
    hard_fraction: float = 0.5
    """Share of the negatives that are hard; the rest are easy (anywhere else)."""

    def to_dict(self) -> dict:
        return asdict(self)


PAIR_SAMPLING = PairSampling()  # the builds'
_BATCH = 64  # candidates drawn at a time
_TRIES = 200  # batches per class before giving up on it
MAX_DRAWS = _BATCH * _TRIES  # candidates of one class drawn for a goal, at most


@dataclass(frozen=True)
class Pair:
    """A current view's pose and what it is to its goal."""

    pose: Pose2D
    kind: PairKind

    @property
    def label(self) -> int:
        """1 when the view is at the goal (a positive), else 0."""
        return int(self.kind == POSITIVE)


def stored_distance(a: Pose2D, b: Pose2D) -> float:
    """Distance between two positions as they are stored (float32 x, y)."""
    pa, pb = a.as_array()[:2].astype(np.float64), b.as_array()[:2].astype(np.float64)
    return float(np.hypot(*(pa - pb)))


def _ring(rng: np.random.Generator, centre: Pose2D, r0: float, r1: float) -> list[Pose2D]:
    """Poses uniform over the area of the ring r0..r1 around ``centre``, uniform headings."""
    r = np.sqrt(rng.uniform(r0 * r0, r1 * r1, _BATCH))
    a = rng.uniform(-math.pi, math.pi, _BATCH)
    yaw = rng.uniform(-math.pi, math.pi, _BATCH)
    return [Pose2D(float(centre.x + d * math.cos(t)), float(centre.y + d * math.sin(t)), float(h))
            for d, t, h in zip(r, a, yaw, strict=True)]


def _draw(n: int, propose: Callable[[], list[Pose2D]], check: Callable[[Pose2D], str | None],
          name: str, rejections: Counter) -> list[Pose2D]:
    """Up to ``n`` proposed poses that pass ``check`` (which names why it rejects one)."""
    out: list[Pose2D] = []
    for _ in range(_TRIES):
        if len(out) >= n:
            break
        for pose in propose():
            reason = check(pose)
            if reason is None:
                out.append(pose)
                if len(out) == n:
                    break
            else:
                rejections[f"{name}: {reason}"] += 1
    return out


def sample_pairs(navmap: NavMap, goal: Pose2D, n: int, rng: np.random.Generator,
                 rejections: Counter, sampling: PairSampling = PAIR_SAMPLING) -> list[Pair]:
    """``n`` positives and ``n`` negatives for ``goal``, in random order; every pose is one the
    robot fits at (a free cell of the map), with a uniform heading.

    Positives lie within ``positive_radius`` of the goal. Of the negatives, ``hard_fraction``
    are hard (``negative_min``..``hard_max`` away with nothing in the robot's height band
    between them and the goal: the goal is in plain sight) and the rest easy (free space at
    least ``negative_min`` away that is not a hard negative). A goal with too few hard
    candidates gets easy negatives instead, counted in ``rejections``.
    """
    radius, near, far = sampling.positive_radius, sampling.negative_min, sampling.hard_max
    gxy = (goal.x, goal.y)

    def is_hard(p: Pose2D, d: float) -> bool:
        return near <= d <= far and navmap.in_view((p.x, p.y), gxy)

    def positive(p: Pose2D) -> str | None:
        if not navmap.is_free(p.x, p.y):
            return "not free"
        return None if stored_distance(p, goal) <= radius else "outside the radius"

    def hard(p: Pose2D) -> str | None:
        if not navmap.is_free(p.x, p.y):
            return "not free"
        d = stored_distance(p, goal)
        if not near <= d <= far:
            return "outside the ring"
        return None if is_hard(p, d) else "goal out of sight"

    def easy(p: Pose2D) -> str | None:  # proposed from the free cells
        d = stored_distance(p, goal)
        if d < near:
            return "too near"
        return "a hard negative" if is_hard(p, d) else None

    positives = _draw(n, lambda: _ring(rng, goal, 0.0, radius), positive, "positive",
                      rejections)
    if len(positives) < n:  # the goal itself is always free
        rejections["positive: at the goal itself"] += n - len(positives)
        positives += [Pose2D(goal.x, goal.y, float(h))
                      for h in rng.uniform(-math.pi, math.pi, n - len(positives))]
    n_hard = int(round(n * sampling.hard_fraction))
    hards = _draw(n_hard, lambda: _ring(rng, goal, near, far), hard, "hard_negative",
                  rejections)
    if len(hards) < n_hard:
        rejections["hard_negative: replaced by an easy one"] += n_hard - len(hards)
    n_easy = n - len(hards)
    easies = _draw(n_easy, lambda: navmap.sample_poses(rng, _BATCH), easy, "easy_negative",
                   rejections)
    if len(easies) < n_easy:
        raise PanoError(f"found only {len(easies)} of {n_easy} free poses at least {near} m "
                        f"from the goal at ({goal.x:.2f}, {goal.y:.2f}): the free space is too "
                        "small for goal pairs")
    pairs = ([Pair(p, POSITIVE) for p in positives] + [Pair(p, HARD_NEGATIVE) for p in hards]
             + [Pair(p, EASY_NEGATIVE) for p in easies])
    return [pairs[k] for k in rng.permutation(len(pairs))]

