"""Can a map host a build? Refuse at once, before any rendering, the kinds whose distance rules
the robot's free space cannot meet (a map or scan too narrow for the robot), instead of failing
after minutes of work.

The build draws every pose uniformly over ``NavMap.free``: the largest connected region where
the robot's centre fits, so every start is reachable from every goal. A seeded dry sample does
the same: candidate poses (and goals, unless the build's own are given), and per goal how many
candidates the build's rules would accept (a start at least ``MIN_START_DISTANCE`` away; an
easy negative at least ``negative_min`` away and not a hard one, which ``sample_pairs`` must
find among its draws). Hard negatives are not required: the build replaces missing ones by easy
ones.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..build.config import PAIR_SAMPLING, BuildConfig
from ..build.jobs import goal_set, scene_and_map
from ..errors import PanoError
from ..sim.navmap import MIN_ROOM, NavMap
from ..sim.pose import Pose2D
from .pairs import _BATCH, _TRIES
from .trajectories import MIN_START_DISTANCE

SAMPLE_GOALS = 64  # goals of the dry sample when the build's are not given
SAMPLE_POSES = 1024  # candidate starts / negatives of the dry sample, shared by its goals
SIGHT_TESTS = 64  # line-of-sight tests per goal, at most, to tell easy negatives from hard
ADVICE = "try a finer map resolution, or --robot FILE with a smaller base_diameter"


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


def shortfalls(navmap: NavMap, kinds: Iterable[str], seed: int = 0, pairs_per_goal: int = 1,
               goals: list[Pose2D] | None = None) -> dict[str, str]:
    """Why the map cannot host each of ``kinds`` (kinds it can host are left out).
    ``pairs_per_goal``: the most positives (and negatives) a goal gets; ``goals``: the build's
    goal set (None: ``SAMPLE_GOALS`` drawn as the build draws them)."""
    kinds = list(kinds)
    if navmap.free_area < MIN_ROOM:
        return {k: f"the robot fits in only {navmap.free_area:.2f} m² (at least {MIN_ROOM} m² "
                   "needed)" for k in kinds}
    rng = np.random.default_rng(seed)
    goals = _xy(navmap.sample_poses(rng, SAMPLE_GOALS) if goals is None else goals)
    poses = _xy(navmap.sample_poses(rng, SAMPLE_POSES))
    dist = np.linalg.norm(goals[:, None] - poses[None], axis=2)  # (goals, poses)
    out = {}
    if "trajectories" in kinds:
        lacking = (dist < MIN_START_DISTANCE).all(axis=1)
        if lacking.any():
            out["trajectories"] = (f"{lacking.sum()} of {len(goals)} goals drawn have no start "
                                   f"{MIN_START_DISTANCE} m away")
    if "goal_pairs" in kinds:
        near, far = PAIR_SAMPLING["negative_min"], PAIR_SAMPLING["hard_max"]
        need = pairs_per_goal - round(pairs_per_goal * PAIR_SAMPLING["hard_fraction"])
        # sample_pairs looks for a goal's easy negatives among _BATCH * _TRIES free poses
        least = need / (_BATCH * _TRIES)
        lacking = np.array([_easy_share(navmap, goal, poses, d, near, far, least) < least
                            for goal, d in zip(goals, dist, strict=True)])
        if lacking.any():
            out["goal_pairs"] = (f"{lacking.sum()} of {len(goals)} goals drawn have too few "
                                 f"easy negatives for {pairs_per_goal} pairs each (free poses "
                                 f"{near} m away or more, not in plain sight within {far} m)")
    return out


def check_room(navmap: NavMap, kinds: Iterable[str], where: str, seed: int = 0,
               pairs_per_goal: int = 1, goals: list[Pose2D] | None = None) -> None:
    """Refuse (``PanoError``, one line) a map that cannot host every one of ``kinds``
    (``shortfalls``): the areas, what falls short, and what to try. ``where``: the env or
    file, for the message."""
    problems = shortfalls(navmap, kinds, seed, pairs_per_goal, goals)
    if not problems:
        return
    report = RoomReport.of(navmap)
    by_reason: dict[str, list[str]] = {}
    for kind, reason in problems.items():
        by_reason.setdefault(reason, []).append(kind)
    reasons = "; ".join(f"{', '.join(ks)}: {r}" for r, ks in by_reason.items())
    raise PanoError(f"{where}: too narrow for a robot of {report.diameter:.2f} m diameter: "
                    f"{report.text()}; {reasons}; {ADVICE}")


def check_build(config: BuildConfig) -> None:
    """``check_room`` for the kinds a build makes: its goal set, the most pairs a goal gets,
    candidates seeded by its seed."""
    _, navmap = scene_and_map(config)
    check_room(navmap, config.kinds(), config.source or config.env, config.seed,
               max(config.per_goal(config.pairs)), [g.pose for g in goal_set(config, navmap)])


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
