"""Can a map host what a build asks of it? The geometry of the answer: how much room the map
leaves the robot, a seeded dry sample of goals and poses, and the distance rules the expert's
kinds need (starts far enough from their goal, easy negatives). Each dataset kind says which
rules it needs (``DatasetKind.room``); ``build/room.py`` asks them before any work.

The build draws every pose uniformly over ``NavMap.free``, the largest connected region where
the robot's centre fits, so every start drawn is reachable from every goal; the dry sample
draws the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sim.navmap import NavMap
from ..sim.pose import Pose2D
from .pairs import MAX_DRAWS, PairSampling
from .trajectories import MIN_START_DISTANCE

SAMPLE_POSES = 1024  # candidate starts / negatives of the dry sample, shared by its goals
SIGHT_TESTS = 64  # line-of-sight tests per goal, at most, to tell easy negatives from hard


@dataclass(frozen=True)
class RoomReport:
    """How much room a map leaves the robot (m²), for messages and ``show``."""

    open_area: float  # floor with nothing in the robot's height band, before its footprint
    fit_area: float  # where the robot's centre fits, after its footprint (every region)
    region_area: float  # the largest connected part of that: where every pose is drawn
    diameter: float  # the robot's base diameter (m)

    @classmethod
    def of(cls, navmap: NavMap) -> RoomReport:
        return cls(navmap.open_area, navmap.fit_area, navmap.free_area, 2 * navmap.robot_radius)

    def text(self) -> str:
        return (f"open floor {self.open_area:.1f} m² before the robot's footprint, "
                f"{self.fit_area:.2f} m² after it (where its centre fits), "
                f"{self.region_area:.2f} m² in the largest connected region")


@dataclass(frozen=True)
class DrySample:
    """Goals and candidate poses drawn as a build draws them, and their distances."""

    goals: np.ndarray  # (n, 2) x, y
    poses: np.ndarray  # (m, 2) x, y
    dist: np.ndarray  # (n, m) metres

    @classmethod
    def draw(cls, navmap: NavMap, goals: list[Pose2D], rng: np.random.Generator) -> DrySample:
        g, p = _xy(goals), _xy(navmap.sample_poses(rng, SAMPLE_POSES))
        return cls(g, p, np.linalg.norm(g[:, None] - p[None], axis=2))


def lacking_starts(sample: DrySample, distance: float = MIN_START_DISTANCE) -> str | None:
    """Why trajectories cannot be built (None: they can): goals with no start ``distance``
    away."""
    lacking = int((sample.dist < distance).all(axis=1).sum())
    return (f"{lacking} of {len(sample.goals)} goals drawn have no start {distance} m away"
            if lacking else None)


def lacking_easy_negatives(navmap: NavMap, sample: DrySample, pairs_per_goal: int,
                           sampling: PairSampling) -> str | None:
    """Why goal pairs cannot be drawn (None: they can): goals whose easy negatives (at least
    ``negative_min`` away, not hard ones) are too rare for ``sample_pairs`` to find the goal's
    share among its ``MAX_DRAWS``. Hard negatives are not needed: missing ones are replaced by
    easy ones."""
    near, far = sampling.negative_min, sampling.hard_max
    need = pairs_per_goal - round(pairs_per_goal * sampling.hard_fraction)
    least = need / MAX_DRAWS
    lacking = sum(_easy_share(navmap, goal, sample.poses, d, near, far, least) < least
                  for goal, d in zip(sample.goals, sample.dist, strict=True))
    return (f"{lacking} of {len(sample.goals)} goals drawn have too few easy negatives for "
            f"{pairs_per_goal} pairs each (free poses {near} m away or more, not in plain sight "
            f"within {far} m)" if lacking else None)


def _xy(poses) -> np.ndarray:
    return np.array([(p.x, p.y) for p in poses], np.float64).reshape(-1, 2)


def _easy_share(navmap: NavMap, goal: np.ndarray, poses: np.ndarray, dist: np.ndarray,
                near: float, far: float, least: float) -> float:
    """The share of ``poses`` (at ``dist`` from ``goal``) that are easy negatives: beyond
    ``far``, or in the ring near..far out of the goal's sight; the sight is tested on at most
    ``SIGHT_TESTS`` of the ring (the poses are in random order), and not at all when the
    poses beyond ``far`` are ``least`` already."""
    share = float((dist > far).mean())
    ring = np.flatnonzero((dist >= near) & (dist <= far))
    if share >= least or len(ring) == 0:
        return share
    tested = ring[:SIGHT_TESTS]
    hidden = sum(not navmap.in_view(tuple(poses[k]), tuple(goal)) for k in tested)
    return share + len(ring) / len(dist) * hidden / len(tested)
