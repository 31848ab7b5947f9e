"""The final approach (pano's): depth frames to floor-plan points, the scan matcher against
the truth in house2, and the navigator's drive to where the match puts the goal."""

import math
import runpy
from pathlib import Path

import numpy as np
import pytest
from helpers import ScriptedChecker, navigate, stub_navigator

from pano_dataset.sim.actions import Action
from pano_dataset.sim.pose import Pose2D
from pano_dataset.sim.robot import RobotConfig
from pano_dataset.sim.simulator import PANORAMA_VIEWS
from pano_policy.evaluation.harness import Record
from pano_policy.evaluation.metrics import Outcome
from pano_policy.navigator.approach import (
    RANGE,
    Match,
    check_points,
    clear_steps,
    goal_points,
    match,
    path_clear,
    plan_points,
)

ROOT = Path(__file__).resolve().parents[1]


def test_the_goal_lies_where_the_robots_pose_in_the_goal_frame_says():
    # 1 m ahead of the goal, facing it: straight ahead; beside it, facing along +x: to the right
    assert Match(1.0, 0.0, math.pi, 1.0).goal_from_robot() == pytest.approx((1.0, 0.0))
    distance, bearing = Match(0.0, 1.0, 0.0, 1.0).goal_from_robot()
    assert distance == pytest.approx(1.0) and bearing == pytest.approx(-math.pi / 2)
    assert Match(0.0, 0.0, 0.0, 0.45).trusted is False  # too few inliers
    assert Match(1.45, 0.0, 0.0, 0.9).trusted is False  # at the search window's edge


def test_a_flat_wall_lies_flat_on_the_plan_without_floor_or_ceiling():
    robot = RobotConfig()
    depth = np.full((32, 32), 2000, np.uint16)  # a wall 2 m ahead fills the frame
    points = plan_points(depth, math.pi / 2, robot)  # facing +y
    assert len(points) and np.allclose(points[:, 1], 2.0)
    assert np.abs(points[:, 0]).max() <= 2.0
    rows = len(points) // 32  # rows between the floor cut and the ceiling cut
    assert 0 < rows < 32
    assert not len(plan_points(np.zeros((32, 32), np.uint16), 0.0, robot))  # no returns
    # a wall 5.9 m ahead: its sides lie beyond RANGE on the plan, and are dropped (they once
    # fell off the matcher's grid)
    far = plan_points(np.full((32, 32), 5900, np.uint16), 0.0, robot)
    assert len(far) and np.hypot(far[:, 0], far[:, 1]).max() <= RANGE
    assert np.abs(far[:, 1]).max() < 5.9 * math.tan(math.radians(robot.fov_deg) / 2) - 0.5
    assert match(far, far) is not None


def test_a_drive_is_clear_only_when_nothing_seen_lies_near_its_line():
    wall = np.array([[1.0, y] for y in np.linspace(-1, 1, 41)])  # 1 m ahead, across the way
    assert not path_clear(wall, 0.0, 1.5, 0.25)  # straight through it
    assert path_clear(wall, 0.0, 0.7, 0.25)  # stops 0.3 m short of it: 0.25 needed
    assert not path_clear(wall, 0.0, 0.8, 0.25)
    assert path_clear(wall, math.pi, 1.5, 0.25)  # away from it
    robot = RobotConfig()  # steps of 0.1 m: the most that stop 0.25 m short, up to a limit
    assert clear_steps(wall, 0.0, robot, 20, 0.25) == 7
    assert clear_steps(wall, 0.0, robot, 3, 0.25) == 3
    assert clear_steps(wall, math.pi, robot, 20, 0.25) == 20
    assert clear_steps(wall, 0.0, robot, 20, 1.0) == 0


def _circle(sim, pose: Pose2D) -> list[np.ndarray]:
    """The depth frames a 360° check starting at ``pose`` sees, in the navigator's order."""
    step = sim.robot.turn_step
    return [sim.render(pose.turned(step * (k + 1))).depth for k in range(round(2 * math.pi / step))]


def _goal_depth(sim, goal: Pose2D) -> np.ndarray:
    return np.stack([f.depth for f in sim.panorama(goal)])


def _match_at(sim, goal: Pose2D, robot: Pose2D) -> Match:
    return match(check_points(_circle(sim, robot), sim.robot),
                 goal_points(_goal_depth(sim, goal), sim.robot))


def _nearby(navmap, sim, rng, low, high, goal: Pose2D | None = None):
    """A goal pose (``goal``, else drawn) and a free robot pose ``low``–``high`` metres
    from it."""
    goal = navmap.sample_poses(rng, 1)[0] if goal is None else goal
    while True:
        d, a = rng.uniform(low, high), rng.uniform(-math.pi, math.pi)
        robot = Pose2D(goal.x + d * math.cos(a), goal.y + d * math.sin(a),
                       float(rng.uniform(-math.pi, math.pi)))
        if navmap.is_free(robot.x, robot.y) and not sim.collides(robot):
            return goal, robot


def _truth(goal: Pose2D, robot: Pose2D) -> tuple[float, float, float]:
    c, s = math.cos(goal.yaw), math.sin(goal.yaw)
    dx, dy = robot.x - goal.x, robot.y - goal.y
    return c * dx + s * dy, -s * dx + c * dy, math.remainder(robot.yaw - goal.yaw, 2 * math.pi)


def test_the_matcher_finds_the_robot_near_the_goal(house2_sim, house2_map):
    rng = np.random.default_rng(3)
    errors = []
    for _ in range(4):
        goal, robot = _nearby(house2_map, house2_sim, rng, 0.2, 1.0)
        found = _match_at(house2_sim, goal, robot)
        x, y, yaw = _truth(goal, robot)
        errors.append((math.hypot(found.x - x, found.y - y),
                       abs(math.degrees(math.remainder(found.yaw - yaw, 2 * math.pi))),
                       found.trusted))
    # every pose found to a few cm; a robot that sees much the goal views do not (occlusions)
    # fits fewer of its points and may go untrusted, never the other way round (next test)
    assert max(e for e, *_ in errors) < 0.1 and max(a for _, a, _ in errors) < 3.0, errors
    assert sum(trusted for *_, trusted in errors) >= 3, errors


def test_a_robot_far_from_the_goal_is_not_trusted(house2_sim, house2_map):
    rng = np.random.default_rng(4)
    goal, robot = _nearby(house2_map, house2_sim, rng, 4.0, 6.0)
    found = _match_at(house2_sim, goal, robot)
    assert found is None or not found.trusted


def test_an_accepted_check_drives_to_the_goal_faces_its_first_view_and_stops(
        world, house2_sim, house2_map):
    # the navigator on the tiny world (its robot), the frames 64² (at 32² few matches pass)
    assert world.sim.robot == house2_sim.robot
    sim, rng = house2_sim, np.random.default_rng(5)
    nav = stub_navigator(world, approach=True)
    goal, start = _nearby(house2_map, sim, rng, 0.6, 1.0)
    goal_depth = _goal_depth(sim, goal)
    moves = nav.approach_moves(_circle(sim, start), goal_depth, accepted=True)
    assert moves and moves[-1] == (Action.STOP, "align")
    assert {phase for _, phase in moves} == {"approach", "align"}
    sim.reset(start)
    for action, _ in moves:
        assert not sim.step(action).collided
    assert sim.pose.distance_to(goal) < min(0.25, start.distance_to(goal) / 2)
    assert abs(math.degrees(math.remainder(sim.pose.yaw - goal.yaw, 2 * math.pi))) <= 10


def _near_a_wall(navmap, sim) -> tuple[Pose2D, Pose2D]:
    """A goal 0.30–0.32 m from a wall (the map keeps the robot's centre radius + MARGIN,
    0.30 m, off anything) and a free start 0.6–1 m from it, in house2."""
    rng = np.random.default_rng(11)
    goal = next(g for g in iter(lambda: navmap.sample_poses(rng, 1)[0], None)
                if 0.30 <= navmap.clearance_at(g.x, g.y) < 0.32)
    return _nearby(navmap, sim, rng, 0.6, 1.0, goal)


def test_a_drive_reaches_a_goal_as_near_a_wall_as_the_navigation_map_allows(
        world, house2_sim, house2_map):
    # the drive is tested on the check's own points, unthinned (thinned to 5 cm squares they
    # lie up to 3.5 cm off, and with a 5 cm margin they once refused such drives)
    sim, robot = house2_sim, house2_sim.robot
    goal, start = _near_a_wall(house2_map, sim)
    frames = _circle(sim, start)
    moves = stub_navigator(world, approach=True).approach_moves(frames, _goal_depth(sim, goal),
                                                                accepted=True)
    forwards = [a for a, phase in moves if phase == "approach" and a == Action.FORWARD]
    assert forwards and moves[-1] == (Action.STOP, "align")
    turns = [a for a, phase in moves if phase == "approach" and a != Action.FORWARD]
    turned = robot.turn_step * (turns.count(Action.LEFT) - turns.count(Action.RIGHT))
    thinned = check_points(frames, robot)  # what the drive was once tested on: refused
    assert not path_clear(thinned, turned, len(forwards) * robot.forward_step, robot.radius + 0.05)
    sim.reset(start)
    for action, _ in moves:
        assert not sim.step(action).collided
    assert sim.pose.distance_to(goal) < 0.25


def test_pipelines_drives_executes_each_checks_drive_and_tables_the_clearance_tests(
        house2_sim, house2_map, tmp_path, capsys):
    drives = runpy.run_path(str(ROOT / "pipelines" / "drives.py"))
    goal, start = _near_a_wall(house2_map, house2_sim)
    outcome = Outcome(0, "g", False, 0.8, False, 40, 500, 0.0, 1.0, 1.0, checks=1)
    record = Record(outcome, [goal.x, goal.y, goal.yaw], [start.as_array().tolist()] * 40,
                    "p" * 2 + "c" * 36 + "p" * 2, 0.0, [0.6])
    checks, found = drives["drives"](house2_sim, record)
    assert checks == 1 and len(found) == 1
    drive = found[0]
    assert not drive.collided and drive.end < 0.25 and drive.mean == 0.6
    radius = house2_sim.robot.radius
    # refused by the old test (thinned, 5 cm), allowed by the navigator's (unthinned, 2 cm)
    assert drive.clearance[True] <= radius + 0.05 and drive.clearance[False] > radius + 0.02
    table = drives["report"](checks, found, radius, [0.05, 0.02])
    assert "| thinned points, radius + 5 cm | 0 | 0 | 0 |" in table
    assert "| unthinned points, radius + 2 cm | 1 | 0 | 1 |" in table
    assert "| 0.5–0.7 | 1 | 1 | 0 |" in table
    with pytest.raises(SystemExit, match="not a finished evaluation run"):
        drives["main"](["--run", str(tmp_path)])
    with pytest.raises(SystemExit):
        drives["main"](["--run", str(tmp_path), "--margins", "a"])
    assert "--margins must be numbers" in capsys.readouterr().err


def test_a_declined_check_near_the_goal_approaches_and_checks_again(world, house2_sim,
                                                                     house2_map):
    sim, rng = house2_sim, np.random.default_rng(5)
    nav = stub_navigator(world, approach=True)
    goal, start = _nearby(house2_map, sim, rng, 0.6, 1.0)
    goal_depth = _goal_depth(sim, goal)
    moves = nav.approach_moves(_circle(sim, start), goal_depth, accepted=False)
    assert moves[-1] == (Action.LEFT, "check") and Action.STOP not in [a for a, _ in moves]
    # a re-check does not drive again
    assert nav.approach_moves(_circle(sim, start), goal_depth, False, drive=False) == []


def test_a_check_at_the_goal_says_done_aligned_even_declined(world, house2_sim, house2_map):
    sim, rng = house2_sim, np.random.default_rng(5)
    nav = stub_navigator(world, approach=True)
    goal = _nearby(house2_map, sim, rng, 0.6, 1.0)[0]
    here = Pose2D(goal.x, goal.y, goal.yaw + math.radians(50))  # on the goal, turned away
    for accepted, drive in ((True, True), (False, True), (False, False)):
        moves = nav.approach_moves(_circle(sim, here), _goal_depth(sim, goal), accepted,
                                   drive=drive)
        assert moves[-1] == (Action.STOP, "align")
        assert {phase for _, phase in moves} == {"align"}  # no drive: nowhere to go
        sim.reset(here)
        for action, _ in moves:
            sim.step(action)
        assert abs(math.degrees(math.remainder(sim.pose.yaw - goal.yaw, 2 * math.pi))) <= 10


def test_the_approach_is_off_by_default_and_its_settings_are_checked():
    from pano_dataset.errors import PanoError
    from pano_policy.navigator import NavigatorConfig

    assert NavigatorConfig().approach is False
    assert NavigatorConfig.from_overrides((("approach", True),)).approach is True
    with pytest.raises(PanoError, match="approach-from"):
        NavigatorConfig.from_overrides((("approach_from", 1.5),))


def test_a_declined_check_over_approach_from_approaches_and_checks_once_more(world, monkeypatch):
    from pano_policy.navigator import Navigator

    calls = []

    def approach_moves(self, depths, goal_depth, accepted, drive):  # a stand-in drive (turns)
        calls.append((len(depths), goal_depth.shape[0], accepted, drive))
        return [(Action.LEFT, "approach")] * 2 + [(Action.LEFT, "check")] if drive else []

    monkeypatch.setattr(Navigator, "approach_moves", approach_moves)
    checker = ScriptedChecker([0.995] + [0.6] * 36 + [0.6] * 36, rest=0.0)
    actions, phases, nav = navigate(world, checker, limit=100, align=False, approach=True)
    assert phases[:36] == ["check"] * 36 and phases[36:38] == ["approach"] * 2
    assert phases[38:74] == ["check"] * 36 and phases[74] == "policy"
    # the re-check declined: asked for no second drive
    assert calls == [(36, PANORAMA_VIEWS, False, True), (36, PANORAMA_VIEWS, False, False)]
    assert nav.checks == 2 and nav.check_means == [0.6, 0.6]
    # under approach_from, or without approach, a declined check goes straight back to the
    # policy
    for config in ({"approach": True, "approach_from": 0.7}, {}):
        checker = ScriptedChecker([0.995] + [0.6] * 36, rest=0.0)
        phases = navigate(world, checker, limit=60, align=False, **config)[1]
        assert phases[36] == "policy"
    assert len(calls) == 2


def test_the_report_counts_the_drives_and_where_the_last_one_left_the_robot():
    from pano_policy.evaluation.harness import Record
    from pano_policy.evaluation.metrics import Outcome
    from pano_policy.evaluation.report import final_approach

    def record(k, phases, after, done=True, collided=False):
        """An episode to the goal at the origin whose last drive ends at ``after``."""
        last = phases.rindex("m") if "m" in phases else len(phases) - 1
        poses = [[2.0, 0.0, 0.0]] * (last + 1) + [[*after, 0.0]] * (len(phases) - last)
        outcome = Outcome(k, f"g{k}", done, math.hypot(*after), collided, len(phases), 500,
                          1.0, 1.0, 1.0)
        return Record(outcome, [0.0, 0.0, 0.0], poses, phases)

    records = [record(0, "ppcmma", (0.03, 0.04)),  # drove, aligned, said done: a success
               record(1, "ppcmm", (0.3, 0.4), done=False, collided=True),  # hit a wall
               record(2, "pcmmcmmpp", (0.6, 0.8), done=False),  # two drives, then drove on
               record(3, "ppp", (2.0, 0.0), done=False)]  # never drove
    table = final_approach(records)
    assert "| 3 of 4 | 4 | 1 | 0.50 / 0.90 / 1.00 m | 1 |" in table
    assert final_approach(records[3:]) == ""
