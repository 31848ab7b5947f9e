import dataclasses
import math

import numpy as np
import pytest

from pano_dataset.expert.discretizer import discretize
from pano_dataset.expert.planner import PLANNER, GoalPlanner, resample
from pano_dataset.sim.actions import Action
from pano_dataset.sim.navmap import NavMap
from pano_dataset.sim.pose import Pose2D
from pano_dataset.sim.robot import RobotConfig

ROBOT = RobotConfig()


def rollout(start: Pose2D, actions):
    """The poses the actions drive through (kinematics only)."""
    poses = [start]
    for a in actions:
        p = poses[-1]
        if a == Action.FORWARD:
            p = p.forward(ROBOT.forward_step)
        elif a == Action.LEFT:
            p = p.turned(ROBOT.turn_step)
        elif a == Action.RIGHT:
            p = p.turned(-ROBOT.turn_step)
        poses.append(p)
    return poses


def check(start, corners, max_turns=None):
    waypoints = resample(np.array(corners, float))
    actions = discretize(start, waypoints, ROBOT)
    poses = rollout(start, actions)
    assert actions[-1] == Action.STOP and Action.STOP not in actions[:-1]
    end = poses[-1]
    assert math.hypot(end.x - corners[-1][0], end.y - corners[-1][1]) <= 0.1
    length = float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum())
    forwards = actions.count(Action.FORWARD)
    assert length / 0.1 - 2 <= forwards <= length / 0.1 * 1.15 + 2
    if max_turns is not None:
        assert actions.count(Action.LEFT) + actions.count(Action.RIGHT) <= max_turns
    # the robot never strays far from the path
    dev = [np.hypot(waypoints[:, 0] - p.x, waypoints[:, 1] - p.y).min() for p in poses]
    return actions, poses, max(dev)


def test_straight_line_is_forward_only():
    actions, _, dev = check(Pose2D(0, 0, 0), [(0, 0), (3, 0)], max_turns=0)
    assert actions.count(Action.FORWARD) in (29, 30)
    assert dev < 0.01


def test_start_facing_away_turns_first():
    actions, _, _ = check(Pose2D(0, 0, math.pi), [(0, 0), (2, 0)])
    turns = actions[:actions.index(Action.FORWARD)]
    assert len(turns) >= 16 and len(set(turns)) == 1  # one direction, about 160 degrees


def test_l_turn_turns_left_about_90_degrees():
    actions, _, dev = check(Pose2D(0, 0, 0), [(0, 0), (2, 0), (2, 2)])
    assert actions.count(Action.LEFT) - actions.count(Action.RIGHT) in range(7, 11)
    assert dev < 0.2


def test_u_turn():
    actions, _, dev = check(Pose2D(0, 0, 0), [(0, 0), (2, 0), (2, 1), (0, 1)])
    assert actions.count(Action.LEFT) - actions.count(Action.RIGHT) in range(16, 20)
    assert dev < 0.2


def test_through_a_narrow_door_stays_in_free_space():
    """Two rooms joined by a 0.8 m door: the planned, discretized drive never leaves free space."""
    res = 0.01
    blocked = np.zeros((400, 800), bool)
    blocked[:6], blocked[-6:], blocked[:, :6], blocked[:, -6:] = True, True, True, True
    blocked[:, 394:406] = True  # a wall at x = 4 m ...
    blocked[160:240, 394:406] = False  # ... with a 0.8 m door at y = 1.6-2.4 m
    navmap = NavMap.from_blocked(blocked, (0.0, 0.0), ROBOT, res)
    start, goal = Pose2D(1.0, 0.7, 0.0), (7.0, 3.3)
    planner = GoalPlanner(navmap, goal)
    (plan,) = planner.plan([(start.x, start.y)])
    assert np.allclose(plan.waypoints[0], (start.x, start.y))
    assert np.allclose(plan.waypoints[-1], goal)
    assert all(navmap.is_free(x, y) for x, y in plan.waypoints)
    actions = discretize(start, plan.waypoints, ROBOT)
    poses = rollout(start, actions)
    assert all(navmap.clearance_at(p.x, p.y) > ROBOT.radius for p in poses)
    assert math.hypot(poses[-1].x - goal[0], poses[-1].y - goal[1]) <= 0.1
    # the geodesic goes through the door corner, the costmap path keeps off the jambs
    straight = math.hypot(goal[0] - start.x, goal[1] - start.y)
    assert straight < plan.geodesic <= plan.length


def test_resample_spacing():
    pts = resample(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.5]]))
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert steps.max() <= 0.0101 and pts[-1] == pytest.approx([1.0, 0.5])


def test_every_planner_parameter_reaches_the_planner():
    """The config hash covers weight and falloff: each must change the expert's path (a wall
    penalty of 0 hugs the door jamb, the default keeps off it), and factor its grid."""
    blocked = np.zeros((400, 800), bool)
    blocked[:6], blocked[-6:], blocked[:, :6], blocked[:, -6:] = True, True, True, True
    blocked[:, 394:406] = True
    blocked[100:300, 394:406] = False  # a 2 m door: room to keep off its jambs
    navmap = NavMap.from_blocked(blocked, (0.0, 0.0), ROBOT, 0.01)
    start, goal = (1.0, 0.7), (7.0, 0.7)

    def path(**changed):
        params = dataclasses.replace(PLANNER, **changed)
        planner = GoalPlanner(navmap, goal, params)
        assert planner.factor == params.factor
        return planner.plan([start])[0]

    default = path()
    # through the door's middle by default; with no wall penalty, along its lower jamb
    def lowest_in_door(p):
        return p.waypoints[np.abs(p.waypoints[:, 0] - 4.0) < 0.06][:, 1].min()

    assert lowest_in_door(path(weight=0.0)) < lowest_in_door(default) - 0.2
    assert lowest_in_door(path(falloff=0.05)) < lowest_in_door(default) - 0.2
    assert path(factor=5).length != default.length
