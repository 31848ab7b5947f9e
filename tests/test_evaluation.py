"""Evaluation: the measures against hand-computed cases, the episode file (Habitat layout, y-up
frame, round trip, refusals), the Gymnasium env (``check_env``), the navigator's 360° check and
alignment with stand-in models, and ``pano-policy eval`` with the expert, random and
navigator agents on a tiny build: results, resume, bad input."""

import gzip
import json
import math
import runpy
import shutil
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import ForwardPolicy, ScriptedChecker, alive, children, navigate, stub_navigator
from helpers import one_line_error as _one_line_error

from pano_dataset.errors import PanoError
from pano_dataset.sim.actions import Action
from pano_dataset.sim.pose import Pose2D
from pano_policy.cli import main
from pano_policy.evaluation.episodes import (
    EpisodeSet,
    habitat_pose,
    pose_from_habitat,
)
from pano_policy.evaluation.metrics import Outcome, summarize
from pano_policy.navigator import NavigatorConfig

ROOT = Path(__file__).resolve().parents[1]


def one_line_error(capsys, args, *needles):
    _one_line_error(capsys, args, *needles, main=main)


def outcome(k, goal="g0", done=True, distance=0.1, collided=False, steps=50, path=3.0,
            geodesic=2.0, expert=2.5, limit=500):
    return Outcome(k, goal, done, distance, collided, steps, limit, path, geodesic, expert)


# ---------------------------------------------------------------------- measures
def test_the_measures_match_hand_computed_cases():
    cases = [
        outcome(0, path=4.0),                     # success, p = 2 l: SPL 0.5, OOR 2
        outcome(1, path=1.5),                     # success, p < l: SPL uses max(p, l) = l
        outcome(2, done=False, collided=True),    # a collision ends it: failure
        outcome(3, done=False, steps=500),        # timeout
        outcome(4, distance=0.8),                 # done 0.8 m away: a failure, but within 1 m
    ]
    s = summarize(cases)
    assert s["success"]["value"] == pytest.approx(2 / 5)
    assert s["spl"]["value"] == pytest.approx((0.5 + 1.0) / 5)
    assert s["spl_expert"]["value"] == pytest.approx((2.5 / 4.0 + 1.0) / 5)
    assert s["oor"]["value"] == pytest.approx((2.0 + 0.75) / 2)  # successes only
    assert s["oor"]["n"] == 2
    assert s["oor_expert"]["value"] == pytest.approx((4.0 / 2.5 + 1.5 / 2.5) / 2)
    assert s["success_1m"]["value"] == pytest.approx(3 / 5)
    assert s["collision_rate"]["value"] == pytest.approx(1 / 5)
    assert s["timeout_rate"]["value"] == pytest.approx(1 / 5)
    assert s["steps"]["value"] == pytest.approx((50 * 4 + 500) / 5)
    assert not outcome(5, collided=True).success  # done after a collision still fails


def test_intervals_resample_whole_goals():
    # goal a: three successes; goal b: one failure. Resampling goals can only give 0, 3/4, 1
    cases = [outcome(k, goal="a") for k in range(3)] + [outcome(3, goal="b", done=False)]
    s = summarize(cases)["success"]
    assert s["value"] == pytest.approx(0.75)
    assert {s["low"], s["high"]} <= {0.0, 0.75, 1.0} and s["low"] < s["high"]
    no_success = summarize([outcome(0, done=False)])
    assert no_success["oor"]["value"] is None and no_success["success"]["value"] == 0.0


# ---------------------------------------------------------------------- episode file
def _rotate(q, v):
    """Rotate vector v by the quaternion q = [x, y, z, w]."""
    x, y, z, w = q
    u = np.array([x, y, z])
    v = np.asarray(v, float)
    return 2 * u.dot(v) * u + (w * w - u.dot(u)) * v + 2 * w * np.cross(u, v)


@pytest.mark.parametrize("yaw", [0.0, 0.5, math.pi / 2, -2.0, math.pi])
def test_habitat_frame_round_trips_and_faces_the_same_way(yaw):
    pose = Pose2D(1.25, -3.5, yaw)
    position, rotation = habitat_pose(pose)
    assert position == [1.25, 0.0, 3.5]  # (x, y) -> (x, 0, -y)
    back = pose_from_habitat(position, rotation)
    assert (back.x, back.y) == (pose.x, pose.y)
    assert math.isclose(math.cos(back.yaw - yaw), 1.0, abs_tol=1e-9)
    # Habitat's agent looks along -Z; rotated, that must be pano's heading mapped to y-up
    facing = _rotate(rotation, [0.0, 0.0, -1.0])
    assert np.allclose(facing, [math.cos(yaw), 0.0, -math.sin(yaw)], atol=1e-9)


def _episode_set(world, n=3, goals="fresh"):
    from pano_policy.evaluation.episodes import make_episodes

    made = make_episodes(world.sim, world.navmap, world.goal_set, n, goals, seed=5)
    return EpisodeSet(world.env, world.scene.sha256, world.sim.resolution, world.sim.robot,
                      goals, 5, tuple(made), world.planner, world.goal_set.content_sha256)


def test_episodes_have_drivable_starts_fresh_goals_and_round_trip(world, tmp_path):
    episodes = _episode_set(world, 4)
    assert episodes == _episode_set(world, 4)  # the seed fixes them
    for e in episodes.episodes:
        assert e.start.distance_to(e.goal) >= 1.0 and e.goal_index is None
        assert 0 < e.geodesic <= e.expert_length + 1e-6 and e.step_limit == 500
        assert not world.goal_set.taken(e.goal)
        assert e.nearest_train_goal == pytest.approx(world.goal_set.nearest_train(e.goal))
    path = tmp_path / "episodes.json.gz"
    episodes.save(path)
    assert EpisodeSet.load(path) == episodes
    # the same episodes, saved again elsewhere, are the same bytes (runs are keyed by them)
    episodes.save(tmp_path / "again" / "other.json.gz")
    assert (tmp_path / "again" / "other.json.gz").read_bytes() == path.read_bytes()
    data = json.loads(gzip.decompress(path.read_bytes()))
    first = data["episodes"][0]
    # Habitat's PointNav fields, nothing else at the top of an episode
    assert set(first) == {"episode_id", "scene_id", "start_position", "start_rotation",
                          "goals", "info"}
    assert set(first["goals"][0]) == {"position", "radius"}
    assert first["info"]["geodesic_distance"] == episodes.episodes[0].geodesic
    for split in ("test", "train"):
        chosen = _episode_set(world, 3, split)
        indices = {g.index for g in world.goal_set.split(split)}
        assert indices and all(e.goal_index in indices for e in chosen.episodes)


def test_a_foreign_or_future_episode_file_is_refused(world, tmp_path):
    episodes = _episode_set(world, 1)
    with pytest.raises(PanoError, match="not 'house2'"):
        world.check_episodes(replace(episodes, env="house1"))
    path = tmp_path / "e.json.gz"
    episodes.save(path)
    data = json.loads(gzip.decompress(path.read_bytes()))
    data["pano"]["version"] = 99
    with gzip.open(path, "wt") as f:
        json.dump(data, f)
    with pytest.raises(PanoError, match="version 99"):
        EpisodeSet.load(path)
    path.write_text("not gzip")
    with pytest.raises(PanoError, match="not a gzipped JSON"):
        EpisodeSet.load(path)


# ---------------------------------------------------------------------- the Gymnasium env
def test_the_env_passes_gymnasiums_checker_and_makes_by_id(world):
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    from pano_policy.evaluation import ENV_ID, ImageNavEnv

    env = ImageNavEnv("house2", world=world)
    check_env(env, skip_render_check=True)
    made = gym.make(ENV_ID, env="house2", resolution=32, renderer="tiny")
    obs, info = made.reset(seed=3)
    assert obs["goal_rgb"].shape == (8, 32, 32, 3) and obs["depth"].dtype == np.uint16
    assert {"pose", "collided", "geodesic_distance"} <= set(info)
    obs2, info2 = made.reset(seed=3)
    assert np.array_equal(info["pose"], info2["pose"])
    _, _, terminated, _, info = made.step(int(Action.STOP))
    assert terminated and info["called_done"]
    made.close()


def test_a_collision_ends_the_episode_as_a_failure(world):
    from pano_policy.evaluation import ImageNavEnv

    env = ImageNavEnv("house2", world=world)
    env.reset(seed=0)
    for _ in range(400):  # drive straight into a wall
        _, _, terminated, truncated, info = env.step(int(Action.FORWARD))
        if terminated or truncated:
            break
    assert terminated and info["collided"] and not info["success"]


# ---------------------------------------------------------------------- the navigator's check
def test_the_360_check_says_done_when_its_mean_is_over_the_threshold(world):
    # 3 policy steps below the trigger, then 0.995 starts a check; its 36 readings average 0.95
    checker = ScriptedChecker([0.5, 0.5, 0.5, 0.995] + [0.95] * 36)
    actions, phases, nav = navigate(world, checker, align=False)
    assert phases.count("check") == 36 and nav.checks == 1
    assert actions[:3] == [Action.LEFT] * 3 and actions[-1] == Action.STOP
    assert len(actions) == 3 + 36 + 1


def test_a_failed_check_resumes_the_policy_and_waits_before_the_next(world):
    # the check's readings average 0.5: resume; the trigger stays high, but a new check waits
    # for the cooldown's 10 policy actions
    checker = ScriptedChecker([0.995] + [0.5] * 36, rest=0.999)
    actions, phases, nav = navigate(world, checker, limit=80, align=False)
    first_end = phases.index("check") + 36
    assert phases[first_end:first_end + 10] == ["policy"] * 10
    assert phases[first_end + 10] == "check" and nav.checks >= 2
    assert Action.STOP not in actions[:first_end + 10]


def test_a_policy_turning_in_place_draws_its_actions_until_it_drives_forward(world):
    # the stand-in's argmax is left forever; after 5 turns in a row its actions are drawn from
    # its softmax (forward and right 0.21 each), and a forward starts the count again
    never = ScriptedChecker([], rest=0.0)
    assert set(navigate(world, never, limit=40)[0]) == {Action.LEFT}
    actions = navigate(world, never, limit=60, unstick_turns=5)[0]
    assert actions == navigate(world, never, limit=60, unstick_turns=5)[0]  # seeded
    assert actions[:5] == [Action.LEFT] * 5 and Action.FORWARD in actions
    since_forward = 0
    for a in actions:
        assert a == Action.LEFT or since_forward >= 5  # no draw before 5 turns in a row
        since_forward = 0 if a == Action.FORWARD else since_forward + 1


@pytest.mark.parametrize("variant, look", [("loc", "unstick"), ("no-loc", "check")])
def test_a_policy_turning_in_place_looks_around_and_drives_the_clear_way(world, variant, look):
    # the stand-in turns left forever; after 5 turns in a row the navigator looks around (36
    # turns; in no-loc a 360° check, which the checker declines), turns toward the clear
    # heading nearest its own and drives up to 3 steps, then the policy resumes: it never
    # collides, and every drive is one the look showed clear
    never = ScriptedChecker([], rest=0.0)
    actions, phases, nav = navigate(world, never, limit=300, variant=variant, unstick_turns=5,
                                    unstick_drive=3, loc_radius=0.01)
    assert len(actions) == 300  # no collision ended it
    assert phases[:5] == ["policy"] * 5 and phases[5:41] == [look] * 36
    assert actions[5:41] == [Action.LEFT] * 36
    assert nav.checks == -(-phases.count("check") // 36)  # each look a check (the last cut off)
    drives = [a for a, phase in zip(actions, phases, strict=True) if phase == "unstick"]
    assert drives.count(Action.FORWARD) >= 6 and Action.FORWARD not in [
        a for a, phase in zip(actions, phases, strict=True) if phase == "policy"]
    # after each look: turns one way, then 1 to 3 forwards
    text = "".join("f" if a == Action.FORWARD else "t" if phase == "unstick" else " "
                   for a, phase in zip(actions, phases, strict=True))
    escapes = [run.lstrip("t") for run in text.split() if run.lstrip("t")]  # drove
    assert escapes and all(set(run) == {"f"} and 1 <= len(run) <= 3 for run in escapes)
    with pytest.raises(PanoError, match="add --unstick-turns"):
        NavigatorConfig(unstick_drive=3)
    with pytest.raises(PanoError, match="--unstick-drive must be a whole number"):
        NavigatorConfig(unstick_turns=5, unstick_drive=-1)


def test_a_check_that_accepts_ends_the_unstick_drives_look_at_the_goal(world):
    # the look of a robot stuck turning is a 360° check: where it accepts, the robot says done
    # there, as after any check, and does not drive
    checker = ScriptedChecker([0.0] * 5 + [0.95] * 36)
    actions, phases, nav = navigate(world, checker, unstick_turns=5, unstick_drive=3,
                                    align=False)
    assert phases[5:41] == ["check"] * 36 and nav.checks == 1
    assert actions[41:] == [Action.STOP] and "unstick" not in phases


def test_the_guard_turns_instead_of_driving_into_what_the_camera_sees(world):
    never = ScriptedChecker([], rest=0.0)
    # a policy that only drives forward hits a wall well before the step limit ...
    plain, phases, _ = navigate(world, never, limit=200, policy=ForwardPolicy())
    assert len(plain) < 200 and set(plain) == {Action.FORWARD} and "guard" not in phases
    # ... with the guard it turns (its likelier way) where the depth shows that wall, by the
    # forward that hit it at the latest, and drives on past it
    actions, phases, _ = navigate(world, never, limit=200, policy=ForwardPolicy(), guard=True)
    first = phases.index("guard")
    assert first < len(plain) and actions[:first] == plain[:first]
    assert len(actions) > len(plain) + 10 and actions[first:].count(Action.FORWARD) > 10
    assert {a for a, phase in zip(actions, phases, strict=True) if phase == "guard"} == {
        Action.LEFT}
    with pytest.raises(PanoError, match="guard must be true or false"):
        NavigatorConfig(guard=2)


@pytest.mark.parametrize("view, turns, way", [(0, 0, None), (2, 9, Action.RIGHT),
                                             (6, 9, Action.LEFT), (1, 4, Action.RIGHT)])
def test_alignment_turns_back_to_the_first_goal_view(world, view, turns, way):
    nav = stub_navigator(world)
    goal = torch.eye(8)[None]  # view k's embedding: the k-th unit vector
    nav.goal, nav.pending = goal, []
    actions = [nav.finish(goal[:, view])]
    while nav.pending:
        actions.append(nav.pending.pop()[0])
    assert actions[-1] == Action.STOP and len(actions) == turns + 1
    assert all(a == way for a in actions[:-1])


# ---------------------------------------------------------------------- pano-policy eval
def _eval(data, out, *extra):
    return main(["eval", "--env", "house2", "--data", str(data), "--out", str(out),
                 "--no-progress", "--workers", "1", *extra])


def test_the_expert_succeeds_and_the_random_agent_does_not(tiny_build, tmp_path, capsys):
    data = tiny_build["panoramas"].parent
    assert _eval(data, tmp_path, "--agent", "expert", "--episodes", "5") == 0
    run = tmp_path / "house2" / "expert"
    result = json.loads((run / "results.json").read_text())
    s = result["summary"]
    assert s["success"]["value"] == 1.0 and s["collision_rate"]["value"] == 0.0
    assert s["spl_expert"]["value"] > 0.95 and s["oor"]["value"] >= 1.0
    assert {"episodes.csv", "results.md", "trajectories.png", "episodes.jsonl"} <= {
        p.name for p in run.iterdir()}
    plain = tmp_path / "plain.txt"
    plain.write_text("")  # results are as readable as any file the user writes
    for name in ("results.json", "results.md", "episodes.csv"):
        assert (run / name).stat().st_mode & 0o777 == plain.stat().st_mode & 0o777, name
    text = (run / "results.md").read_text()
    assert "| expert" in text and "| nearest training goal | episodes | success |" in text
    assert _eval(data, tmp_path, "--agent", "random", "--episodes", "5") == 0
    random = json.loads((tmp_path / "house2" / "random" / "results.json").read_text())
    assert random["summary"]["success"]["value"] <= 0.4
    # the same episode file served both
    assert result["episodes"]["file"] == random["episodes"]["file"]
    assert random["command"].startswith("pano-policy eval --env house2") and random[
        "command"].endswith("--agent random --episodes 5")  # as run, in-process here
    # pipelines/collisions.py on the random run: a row for its colliding forwards, one for a
    # sample of the others; a folder that is no run is refused in one line
    probe = runpy.run_path(str(ROOT / "pipelines" / "collisions.py"))["main"]
    capsys.readouterr()
    assert probe(["--run", str(tmp_path / "house2" / "random"), "--data", str(data),
                  "--sample", "3"]) == 0
    collided = round(random["summary"]["collision_rate"]["value"] * 5)
    rows = capsys.readouterr().out
    assert f"| that collided | {collided} | " in rows and " | 3 | " in rows.splitlines()[-1]
    with pytest.raises(SystemExit, match="not a finished evaluation run"):
        probe(["--run", str(tmp_path), "--data", str(data)])
    assert _eval(data, tmp_path, "--agent", "expert", "--episodes", "5") == 0
    assert "up to date" in capsys.readouterr().err


def test_a_stopped_run_resumes_with_its_finished_episodes(tiny_build, tmp_path):
    data = tiny_build["panoramas"].parent
    assert _eval(data, tmp_path, "--agent", "random", "--episodes", "6") == 0
    run = tmp_path / "house2" / "random"
    whole = json.loads((run / "results.json").read_text())["summary"]
    lines = (run / "episodes.jsonl").read_text().splitlines()
    # a run killed after three episodes, mid-way through writing the fourth
    (run / "results.json").unlink()
    (run / "episodes.jsonl").write_text("\n".join(lines[:3]) + "\n" + lines[3][:20])
    assert _eval(data, tmp_path, "--agent", "random", "--episodes", "6") == 0
    resumed = json.loads((run / "results.json").read_text())
    assert resumed["throughput"]["episodes"] == 3 and resumed["summary"] == whole


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_killed_evaluation_leaves_no_worker_behind(tiny_build, tmp_path):
    # an orphaned pool worker would wait for work forever on its memory (a GB with a model)
    data = tiny_build["panoramas"].parent
    proc = subprocess.Popen(
        [sys.executable, "-c", "import sys; from pano_policy.cli import main; "
         "sys.exit(main(sys.argv[1:]))", "eval", "--env", "house2", "--data", str(data),
         "--out", str(tmp_path), "--no-progress", "--workers", "2", "--agent", "expert",
         "--episodes", "30"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    records = tmp_path / "house2" / "expert" / "episodes.jsonl"  # ~100 actions an episode
    deadline = time.monotonic() + 120
    while not (records.is_file() and records.stat().st_size):  # the workers are at work
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    workers = children(proc.pid)
    assert len(workers) >= 2
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 30
    while any(alive(k) for k in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [k for k in workers if alive(k)]


def test_the_navigator_runs_with_trained_models(tiny_models, tmp_path):
    data, models = tiny_models
    for variant, extra, tag in (("no-loc", [], "navigator-no-loc"), ("loc", [], "navigator-loc"),
                                ("no-loc", ["--check-accept", "0.5"],
                                 "navigator-no-loc-check-accept0.5")):
        assert _eval(data, tmp_path, "--models", str(models), "--variant", variant,
                     "--episodes", "2", "--max-steps", "60", *extra) == 0
        result = json.loads((tmp_path / "house2" / tag / "results.json").read_text())
        assert result["summary"]["steps"]["value"] <= 60
        assert "policy" in result["models"]


def test_bad_input_is_one_line_before_any_work(tiny_models, tmp_path, capsys):
    data, models = tiny_models
    base = ["eval", "--env", "house2", "--data", str(data), "--out", str(tmp_path),
            "--no-progress"]
    one_line_error(capsys, [*base, "--agent", "nope"], "unknown agent 'nope'", "navigator")
    one_line_error(capsys, [*base, "--variant", "nope", "--models", str(models)],
                   "unknown variant 'nope'", "no-loc")
    one_line_error(capsys, [*base, "--models", str(tmp_path / "empty")], "needs its policy")
    one_line_error(capsys, [*base, "--variant", "policy-done", "--models", str(models)],
                   "needs its policy", "5h8g-done")
    one_line_error(capsys, [*base, "--episodes", "0"], "--episodes")
    one_line_error(capsys, [*base, "--workers", "0"], "--workers must be an integer >= 1")
    one_line_error(capsys, [*base, "--check-accept", "1.5", "--models", str(models)],
                   "--check-accept must be a probability")
    one_line_error(capsys, [*base, "--loc-radius", "0", "--models", str(models)],
                   "--loc-radius must be a positive")
    one_line_error(capsys, [*base, "--unstick-turns", "-1", "--models", str(models)],
                   "--unstick-turns must be a whole number")
    one_line_error(capsys, [*base, "--variant", "loc", "--approach", "--models", str(models)],
                   "--approach follows the no-loc variant")
    one_line_error(capsys, [*base, "--approach", "--approach-from", "1.5", "--models",
                            str(models)], "--approach-from must be a probability")
    one_line_error(capsys, [*base, "--agent", "expert", "--check-accept", "0.5"],
                   "takes no config overrides")
    one_line_error(capsys, [*base, "--env", "house1"], "house1-panoramas")
    # models of another resolution
    other = tmp_path / "other"
    shutil.copytree(models, other)
    config = other / "pano" / "house2-pano_nav" / "config.json"
    data_ = json.loads(config.read_text())
    data_["encoder"]["resolution"] = 64
    config.write_text(json.dumps(data_))
    one_line_error(capsys, [*base, "--models", str(other), "--variant", "loc"], "64²")
    # an episode file of another environment
    from pano_policy.evaluation.world import world_from_dataset

    world = world_from_dataset(data, "house2", "tiny")
    path = tmp_path / "foreign.json.gz"
    replace(_episode_set(world, 1), env="house1").save(path)
    one_line_error(capsys, [*base, "--agent", "expert", "--episode-file", str(path)],
                   "for env 'house1'")
    assert not (tmp_path / "house2" / "expert").exists()


def test_the_docs_gymnasium_example_runs():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "evaluation.md").read_text()
    block = text.split("## The Gymnasium environment")[1].split("```python")[1].split("```")[0]
    namespace: dict = {}
    exec(block, namespace)  # noqa: S102 - the docs' own example
    assert namespace["obs"]["goal_rgb"].shape == (8, 64, 64, 3)
    assert "pose" in namespace["info"]


def test_the_evaluation_benchmark_runs_on_a_tiny_build(tiny_models, capsys):
    import importlib.util
    from pathlib import Path

    data, models = tiny_models
    path = Path(__file__).resolve().parents[1] / "pipelines" / "bench_eval.py"
    spec = importlib.util.spec_from_file_location("bench_eval", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    assert bench.main(["--env", "house2", "--data", str(data), "--models", str(models),
                       "--episodes", "2", "--workers", "1", "--frames", "40",
                       "--variant", "loc"]) == 0
    out = capsys.readouterr().out
    assert "| torch threads | render + encode frames/s |" in out and "peak RSS" in out


def test_the_report_counts_the_guards_turns_the_unstick_drives_and_how_they_ended():
    from pano_policy.evaluation.harness import Record
    from pano_policy.evaluation.report import phase_table

    def record(k, phases, done=True, collided=False):
        return Record(outcome(k, done=done, collided=collided, steps=len(phases)),
                      [0.0, 0.0, 0.0], [[1.0, 0.0, 0.0]] * (len(phases) + 1), phases)

    records = [record(0, "ppggpa"), record(1, "pgp", done=False, collided=True),
               record(2, "pppa"), record(3, "pgpgpguuu", done=False)]
    assert "| depth guard (--guard): episodes it turned in | turns |" in phase_table(
        records, "guard")
    assert "| 3 of 4 | 6 | 1 | 1 |" in phase_table(records, "guard")
    assert "| 1 of 4 | 3 | 0 | 0 |" in phase_table(records, "unstick")
    assert phase_table(records[2:3], "guard") == phase_table(records[:3], "unstick") == ""
