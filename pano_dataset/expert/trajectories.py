"""Expert trajectories: plan, discretize, execute with collision checks, reject and resample."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from ..errors import PanoError
from ..sim.actions import Action
from ..sim.navmap import NavMap
from ..sim.pose import Pose2D
from ..sim.simulator import Simulator
from .discretizer import DiscretizeError, discretize, follow
from .goals import Goal
from .planner import PLANNER, GoalPlanner, PlannerParams

END_TOLERANCE = 0.1  # metres: an executed trajectory must end this close to its goal
MIN_START_DISTANCE = 1.0  # metres (straight line) between a start and its goal
MAX_CANDIDATES = 50  # candidate starts tried per trajectory before giving up
MAX_START_DRAWS = 10_000  # free poses drawn for one start before giving up


@dataclass(frozen=True)
class Trajectory:
    """An executed expert trajectory: the pose before each action, the actions (ending in
    STOP), the pose it ended at, and what the planner said about it."""

    goal: Goal
    poses: list[Pose2D]
    actions: list[Action]
    end: Pose2D
    geodesic: float
    plan_length: float
    retries: int
    plan: np.ndarray  # the expert's waypoints every 10 cm (for the raw logs' /nav/plan)

    @property
    def start(self) -> Pose2D:
        return self.poses[0]

    @property
    def path_length(self) -> float:
        """Executed path length (m): the sum of the forward steps actually driven."""
        return float(sum(a.distance_to(b) for a, b in zip(self.poses[:-1], self.poses[1:],
                                                          strict=True)))

    @property
    def end_error(self) -> float:
        return self.end.distance_to(self.goal.pose)


class ExpertError(PanoError):
    """No valid trajectory to a goal: the robot barely fits the scene, or the scene is broken."""


def execute(sim: Simulator, start: Pose2D, actions: list[Action]) -> tuple[list[Pose2D], bool]:
    """Run actions from ``start``: the pose before each one, and whether any move collided."""
    sim.reset(start)
    poses = []
    for a in actions:
        poses.append(sim.pose)
        if sim.step(a).collided:
            return poses, True
    return poses, False


def candidates(navmap: NavMap, planner: GoalPlanner, goal: Goal, rng: np.random.Generator,
               robot, rejections: Counter):
    """Endless (start, plan, actions) candidates for ``goal``: random starts at least 1 m
    away, planned and discretized; those that cannot be are counted (by reason) and skipped."""
    while True:
        start = _draw_start(navmap, goal, rng)
        (plan,) = planner.plan([(start.x, start.y)])
        if plan is None:
            rejections["unreachable"] += 1
            continue
        try:
            actions = discretize(start, plan.waypoints, robot)
        except DiscretizeError:
            rejections["no_stop"] += 1
            continue
        yield start, plan, actions


def expert_trajectories(sim: Simulator, navmap: NavMap, goal: Goal, count: int,
                        rng: np.random.Generator, rejections: Counter | None = None,
                        params: PlannerParams = PLANNER) -> list[Trajectory]:
    """``count`` collision-free trajectories from random starts to ``goal``, each ending
    within 0.1 m of it; one planner (two Dijkstra fields) serves them all."""
    rejections = rejections if rejections is not None else Counter()
    if count == 0:
        return []
    planner = GoalPlanner(navmap, (goal.pose.x, goal.pose.y), params)
    stream = candidates(navmap, planner, goal, rng, sim.robot, rejections)
    out: list[Trajectory] = []
    for _ in range(count):
        for retries in range(MAX_CANDIDATES):
            start, plan, actions = next(stream)
            poses, collided = execute(sim, start, actions)
            if collided:
                rejections["collision"] += 1
                continue
            if sim.pose.distance_to(goal.pose) > END_TOLERANCE:
                rejections["end_error"] += 1
                continue
            out.append(Trajectory(goal, poses, actions, sim.pose, plan.geodesic, plan.length,
                                  retries, plan.waypoints[::10]))
            break
        else:
            raise ExpertError(f"goal {goal.index}: no valid trajectory in {MAX_CANDIDATES} "
                              "candidate starts")
    return out


NO_LABEL = -1
"""``expert_actions`` where the goal cannot be reached, or the pose is off the free space."""


def expert_actions(navmap: NavMap, robot, goal: tuple[float, float], poses: list[Pose2D],
                   params: PlannerParams = PLANNER) -> np.ndarray:
    """The expert's action at each of ``poses`` toward ``goal`` (int64, ``NO_LABEL`` where it
    has none): the first action of the plan from that pose, discretized by the rule that made
    the trajectories. DAgger labels the states a policy reaches with it; one planner (two
    Dijkstra fields) serves every pose."""
    planner = GoalPlanner(navmap, goal, params)
    out = np.full(len(poses), NO_LABEL, np.int64)
    for k, pose in enumerate(poses):
        try:
            (plan,) = planner.plan([(pose.x, pose.y)], geodesic=False)
        except ValueError:  # not in the free space (a pose grazing the eroded map's edge)
            continue
        if plan is not None:
            out[k] = int(next(follow(pose, plan.waypoints, robot)))
    return out


def _draw_start(navmap: NavMap, goal: Goal, rng: np.random.Generator) -> Pose2D:
    """A free pose at least ``MIN_START_DISTANCE`` from the goal (the build's room check
    refuses maps without any; a bound keeps an unchecked caller from looping forever)."""
    for _ in range(MAX_START_DRAWS):
        (p,) = navmap.sample_poses(rng, 1)
        if math.hypot(p.x - goal.pose.x, p.y - goal.pose.y) >= MIN_START_DISTANCE:
            return p
    raise ExpertError(f"goal {goal.index}: no free pose {MIN_START_DISTANCE} m away in "
                      f"{MAX_START_DRAWS} draws")
