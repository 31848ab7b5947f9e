"""Waypoints -> the paper's discrete actions (forward 0.1 m, left/right 10 degrees, stop).

The rule, as we read the paper (docs/expert-trajectories.md): look 25 waypoints (25 cm)
ahead; turn toward that target while it is more than 20 degrees off the heading; otherwise
drive forward while it is farther than one step (0.1 m); when it is reached, look further
ahead, and stop at the last waypoint. Two refinements: a target within one step counts as
reached whatever its bearing (the rule as written would turn in place beside the goal, where
the bearing of a point a few centimetres away says nothing); and after each forward step the
nearest waypoint is searched only in a window ahead of the current one, so a path that passes
near itself never makes the robot skip or rewind a stretch of it.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from itertools import islice

import numpy as np

from ..sim.actions import Action
from ..sim.pose import Pose2D, wrap_angle
from ..sim.robot import RobotConfig

LOOKAHEAD = 25  # waypoints (1 cm apart: 25 cm)
TURN_THRESHOLD = math.radians(20.0)
SEARCH_WINDOW = 60  # waypoints searched ahead for the nearest one after a forward step


class DiscretizeError(RuntimeError):
    """The rule did not reach the goal within its step budget."""


def _nearest(waypoints: np.ndarray, pose: Pose2D, lo: int) -> int:
    hi = min(len(waypoints), lo + SEARCH_WINDOW + 1)
    d = np.hypot(waypoints[lo:hi, 0] - pose.x, waypoints[lo:hi, 1] - pose.y)
    return lo + int(np.argmin(d))


def follow(start: Pose2D, waypoints: np.ndarray, robot: RobotConfig | None = None
           ) -> Iterator[Action]:
    """The actions that follow ``waypoints`` from ``start``, one at a time, ending with STOP
    within one forward step of the last waypoint (endless where the rule never gets there).
    Collisions are not checked here (the simulator executes the actions and checks them)."""
    robot = robot or RobotConfig()
    last = len(waypoints) - 1
    pose = start
    i = _nearest(waypoints, pose, 0)
    while True:
        t = min(i + LOOKAHEAD, last)
        tx, ty = waypoints[t]
        error = wrap_angle(math.atan2(ty - pose.y, tx - pose.x) - pose.yaw)
        dist = math.hypot(tx - pose.x, ty - pose.y)
        if dist <= robot.forward_step:
            if t == last:
                yield Action.STOP
                return
            i = t
            continue
        if abs(error) > TURN_THRESHOLD:
            yield Action.LEFT if error > 0 else Action.RIGHT
            pose = pose.turned(robot.turn_step if error > 0 else -robot.turn_step)
        else:
            yield Action.FORWARD
            pose = pose.forward(robot.forward_step)
            i = _nearest(waypoints, pose, i)


def discretize(start: Pose2D, waypoints: np.ndarray, robot: RobotConfig | None = None,
               max_steps: int | None = None) -> list[Action]:
    """The whole action sequence of ``follow``; ``DiscretizeError`` where it has not stopped
    within ``max_steps`` (default: 200 + 4 steps per forward step of the path's length)."""
    robot = robot or RobotConfig()
    if max_steps is None:
        length = float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum())
        max_steps = 200 + int(4 * length / robot.forward_step)
    actions = list(islice(follow(start, waypoints, robot), max_steps + 1))
    if len(actions) > max_steps:
        raise DiscretizeError(f"no stop within {max_steps} actions")
    return actions
