"""Evaluation episodes: start–goal pairs with a drivable path, fixed by a seed and frozen in a
versioned file in Habitat's PointNav/ImageNav ``json.gz`` layout.

A file holds ``{"episodes": [...], "pano": {...}}``. Each episode has Habitat's fields
(``episode_id``, ``scene_id``, ``start_position``, ``start_rotation``, ``goals`` with
``position`` and ``radius``, ``info.geodesic_distance``) in Habitat's y-up frame, and pano's
own under ``info`` (Habitat's loaders pass ``info`` through untouched): start and goal as
(x, y, yaw) in pano's z-up map frame, the step limit, both reference lengths and the goal's
distance to the nearest training goal. ``pano`` is the header: version, environment, scene
hash, resolution, robot, planner, seed, goal mode. Nothing read from it is recomputed, so no
later change to the planner or the maps can move a score.

Frames. pano's map frame is z-up: x, y on the floor, yaw counter-clockwise from +x. Habitat's
is y-up with the agent facing -Z at the identity rotation. A pano point (x, y) on the floor is
Habitat's (x, 0, -y); a pano yaw is a rotation of ``yaw - pi/2`` about +Y, stored as the
quaternion [x, y, z, w] = [0, sin(t/2), 0, cos(t/2)].
"""

from __future__ import annotations

import gzip
import json
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from pano_dataset.atomic import atomic_write
from pano_dataset.errors import PanoError
from pano_dataset.expert.goals import Goal
from pano_dataset.expert.planner import PLANNER, PlannerParams
from pano_dataset.expert.trajectories import ExpertError, expert_trajectories
from pano_dataset.sim.navmap import NavMap
from pano_dataset.sim.pose import Pose2D, wrap_angle
from pano_dataset.sim.robot import RobotConfig
from pano_dataset.sim.simulator import Simulator

VERSION = 1
"""Version of pano's episode files; a file of another version is refused."""
FORMAT = "pano-imagenav-episodes"
GOAL_MODES = ("fresh", "test", "train")
"""``fresh``: new goal locations, none in the goal set; ``test``: the goal set's test goals;
``train``: its training goals (the goals the models learned; DAgger's rollouts drive to them)."""
SUCCESS_RADIUS = 0.5  # metres: the paper's success tolerance (Habitat's goal radius)
STEP_LIMITS = (500, 2000)  # actions: small environments (the houses), large ones (the areas)
LARGE_AREA = 300.0  # m² of free space above which an environment gets the larger step limit
SAME_PLACE = 0.01  # metres: a fresh goal this near a goal-set goal counts as that goal
STREAM_GOALS, STREAM_STARTS = 11, 12  # seed streams of the goals and of each episode's start
MAX_GOAL_DRAWS = 50  # fresh goals drawn per episode before giving up


@dataclass(frozen=True)
class Episode:
    """One start–goal pair with what it is scored against."""

    episode_id: int
    start: Pose2D
    goal: Pose2D
    """Goal position and the heading of its panorama's first view."""
    step_limit: int
    """Actions allowed (the 360° check's turns count); ``done`` must come before it."""
    geodesic: float
    """Metres: shortest free path on the eroded map, string-pulled (Habitat's SPL reference)."""
    expert_length: float
    """Metres: the expert planner's costmap path (the paper's reference)."""
    nearest_train_goal: float
    """Metres (straight line) from the goal to the nearest training goal."""
    goal_index: int | None = None
    """The goal set's index for a test or training goal; None for a fresh goal."""

    def to_habitat(self, scene_id: str) -> dict:
        position, rotation = habitat_pose(self.start)
        goal, _ = habitat_pose(self.goal)
        return {
            "episode_id": str(self.episode_id), "scene_id": scene_id,
            "start_position": position, "start_rotation": rotation,
            "goals": [{"position": goal, "radius": SUCCESS_RADIUS}],
            "info": {"geodesic_distance": self.geodesic,
                     "pano": {"start": list(astuple3(self.start)),
                              "goal": list(astuple3(self.goal)),
                              "step_limit": self.step_limit,
                              "geodesic_length": self.geodesic,
                              "expert_length": self.expert_length,
                              "nearest_train_goal": self.nearest_train_goal,
                              "goal_index": self.goal_index}},
        }

    @classmethod
    def from_habitat(cls, data: dict) -> Episode:
        own = data["info"]["pano"]
        return cls(int(data["episode_id"]), Pose2D(*own["start"]), Pose2D(*own["goal"]),
                   int(own["step_limit"]), float(own["geodesic_length"]),
                   float(own["expert_length"]), float(own["nearest_train_goal"]),
                   own["goal_index"])


def astuple3(pose: Pose2D) -> tuple[float, float, float]:
    return (pose.x, pose.y, pose.yaw)


def habitat_pose(pose: Pose2D) -> tuple[list[float], list[float]]:
    """pano's (x, y, yaw) as Habitat's y-up position [x, 0, -y] and rotation quaternion
    [x, y, z, w] about +Y (Habitat's agent faces -Z, i.e. pano's +y, at the identity)."""
    t = pose.yaw - math.pi / 2
    return [pose.x, 0.0, -pose.y], [0.0, math.sin(t / 2), 0.0, math.cos(t / 2)]


def pose_from_habitat(position: list[float], rotation: list[float]) -> Pose2D:
    """The inverse of ``habitat_pose`` (the rotation's angle about +Y, any sign of w)."""
    qy, qw = rotation[1], rotation[3]
    return Pose2D(float(position[0]), float(-position[2]),
                  wrap_angle(2 * math.atan2(qy, qw) + math.pi / 2))


@dataclass(frozen=True)
class EpisodeSet:
    """The episodes of one evaluation and everything they were made with."""

    env: str
    scene_sha256: str
    resolution: int
    robot: RobotConfig
    goals: str
    """``fresh``, ``test`` or ``train`` (``GOAL_MODES``)."""
    seed: int
    episodes: tuple[Episode, ...]
    planner: PlannerParams = PLANNER
    goal_set_sha256: str = ""
    """Content hash of the panoramas dataset whose goals were kept out (fresh) or used (test)."""
    source: str | None = None
    """An imported environment's file; None for a built-in."""
    version: int = VERSION

    def header(self) -> dict:
        head = {k: v for k, v in asdict(self).items() if k != "episodes"}
        return {"format": FORMAT, **head, "episode_count": len(self.episodes),
                "frame": "Habitat fields: y-up, (x, y) -> (x, 0, -y), yaw -> rotation of "
                         "yaw - pi/2 about +Y; info.pano: pano's z-up (x, y, yaw)"}

    def save(self, path: Path) -> None:
        """Write the set as ``json.gz`` (atomically: a file there is whole)."""
        scene_id = self.source or f"pano/{self.env}"
        data = {"episodes": [e.to_habitat(scene_id) for e in self.episodes],
                "pano": self.header()}
        path.parent.mkdir(parents=True, exist_ok=True)

        def write(tmp: str) -> None:
            # no name or time in the gzip header: the same episodes give the same file bytes
            # (an evaluation is keyed by the file's hash, so a set made again resumes it)
            with open(tmp, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", filename="",
                                                       mtime=0) as f:
                f.write(json.dumps(data).encode("utf-8"))
        atomic_write(path, write)

    @classmethod
    def load(cls, path: Path) -> EpisodeSet:
        """Read a file ``save`` wrote; a broken file, another format or version is refused."""
        path = Path(path)
        try:
            with gzip.open(path, "rt", encoding="utf-8") as f:
                data = json.load(f)
        except FileNotFoundError:
            raise PanoError(f"{path}: no such episode file") from None
        except (OSError, ValueError, EOFError) as exc:
            raise PanoError(f"{path}: not a gzipped JSON episode file ({exc})") from None
        head = data.get("pano") if isinstance(data, dict) else None
        if not isinstance(head, dict) or head.get("format") != FORMAT:
            raise PanoError(f"{path}: not a pano episode file (no 'pano' header of format "
                            f"{FORMAT!r})")
        if head.get("version") != VERSION:
            raise PanoError(f"{path}: episode file version {head.get('version')!r}; this pano "
                            f"reads version {VERSION} (make the episodes again)")
        try:
            episodes = tuple(Episode.from_habitat(e) for e in data["episodes"])
            return cls(env=head["env"], scene_sha256=head["scene_sha256"],
                       resolution=int(head["resolution"]),
                       robot=RobotConfig.from_dict(head["robot"]), goals=head["goals"],
                       seed=int(head["seed"]), episodes=episodes,
                       planner=PlannerParams(**head["planner"]),
                       goal_set_sha256=head["goal_set_sha256"], source=head["source"])
        except (KeyError, TypeError, ValueError) as exc:
            raise PanoError(f"{path}: a malformed episode file ({exc.__class__.__name__}: "
                            f"{exc})") from None


def default_step_limit(navmap: NavMap) -> int:
    """500 actions where the free space is under ``LARGE_AREA`` (the three houses), else
    2,000 (the two areas): the paper's 5H+8G averaged 275 actions."""
    return STEP_LIMITS[navmap.free_area >= LARGE_AREA]


@dataclass
class GoalSet:
    """The goals the models were trained and tested on (the panoramas dataset's)."""

    goals: list[Goal]
    content_sha256: str = ""
    _train: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._train = np.array([(g.pose.x, g.pose.y) for g in self.goals if g.split == "train"]
                               ).reshape(-1, 2)

    def nearest_train(self, pose: Pose2D) -> float:
        if not len(self._train):
            return math.inf
        return float(np.hypot(*(self._train - (pose.x, pose.y)).T).min())

    def taken(self, pose: Pose2D) -> bool:
        """True when ``pose`` is (within a cell of) a goal of the set, train or test."""
        return any(g.pose.distance_to(pose) < SAME_PLACE for g in self.goals)

    def split(self, name: str) -> list[Goal]:
        """The goals of one split (``train`` or ``test``)."""
        return [g for g in self.goals if g.split == name]


def make_episodes(sim: Simulator, navmap: NavMap, goal_set: GoalSet, count: int, goals: str,
                  seed: int, step_limit: int | None = None,
                  progress: Callable[[int], None] | None = None) -> list[Episode]:
    """``count`` episodes: each a goal (fresh, or a test or training goal of the set) and a
    start at least 1 m away from which the expert's plan, discretized and executed, reaches
    the goal without a collision (the trajectories' own rule), so a valid path exists. Every
    choice draws from ``seed``: the goals from one stream, each episode's start from its
    own."""
    if goals not in GOAL_MODES:
        raise PanoError(f"unknown goal mode {goals!r}; choose one of {', '.join(GOAL_MODES)}")
    limit = step_limit or default_step_limit(navmap)
    goal_rng = np.random.default_rng([seed, STREAM_GOALS])
    chosen = [] if goals == "fresh" else goal_set.split(goals)
    if goals != "fresh" and not chosen:
        raise PanoError(f"the goal set has no {goals} goals")
    out: list[Episode] = []
    for k in range(count):
        start_rng = np.random.default_rng([seed, STREAM_STARTS, k])
        for _ in range(MAX_GOAL_DRAWS):
            goal = _draw_goal(navmap, goal_set, goal_rng, chosen)
            try:
                (traj,) = expert_trajectories(sim, navmap, goal, 1, start_rng, Counter())
            except ExpertError:
                continue  # no drivable start for this goal: draw another
            out.append(Episode(k, traj.start, goal.pose, limit, traj.geodesic, traj.plan_length,
                               goal_set.nearest_train(goal.pose),
                               None if goals == "fresh" else goal.index))
            break
        else:
            raise PanoError(f"episode {k}: no goal with a drivable start in {MAX_GOAL_DRAWS} "
                            "draws; the map leaves the robot too little room")
        if progress:
            progress(1)
    return out


def _draw_goal(navmap: NavMap, goal_set: GoalSet, rng: np.random.Generator,
               chosen: list[Goal]) -> Goal:
    """One of ``chosen`` (the set's goals of a split), or where it is empty a fresh goal."""
    if chosen:
        return chosen[int(rng.integers(len(chosen)))]
    while True:
        (pose,) = navmap.sample_poses(rng, 1)
        if not goal_set.taken(pose):
            return Goal(-1, pose, "fresh")
