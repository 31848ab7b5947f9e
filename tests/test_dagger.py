"""DAgger: the expert's label at any pose, the visits as training examples, and
``pipelines/dagger.py`` end to end on the tiny preset (rollouts, labels, a retrained policy,
its evaluation beside round 0)."""

import json
import math
import runpy
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from pano_dataset.expert.goals import Goal
from pano_dataset.expert.trajectories import NO_LABEL, expert_actions, expert_trajectories
from pano_dataset.hashing import file_sha256
from pano_dataset.sim.actions import Action
from pano_dataset.sim.pose import Pose2D
from pano_policy.evaluation.episodes import EpisodeSet
from pano_policy.evaluation.harness import RECORDS, WorldArgs, read_records
from pano_policy.training.dagger import Visits, label_visits
from pano_policy.training.samples import STOP, Examples

ROOT = Path(__file__).resolve().parents[1]


def test_the_expert_labels_any_pose_with_its_first_action(house2_map, house2_sim):
    (goal,) = house2_map.sample_poses(np.random.default_rng(3), 1)
    (traj,) = expert_trajectories(house2_sim, house2_map, Goal(0, goal, "train"), 1,
                                  np.random.default_rng(4), Counter())
    start, robot = traj.start, house2_sim.robot
    at_goal = Pose2D(goal.x, goal.y, 0.0)
    # the trajectory's own start plans the same path: the same first action
    ahead = traj.plan[3]  # the plan every 10 cm: 30 cm along it
    toward = math.atan2(ahead[1] - start.y, ahead[0] - start.x)
    labels = expert_actions(house2_map, robot, (goal.x, goal.y),
                            [start, at_goal, Pose2D(start.x, start.y, toward),
                             Pose2D(start.x, start.y, toward + math.pi)])
    assert labels[0] == int(traj.actions[0])
    assert labels[1] == int(Action.STOP)
    assert labels[2] == int(Action.FORWARD)  # facing the path: drive on
    assert labels[3] in (int(Action.LEFT), int(Action.RIGHT))  # facing away: turn back
    # along the whole trajectory the expert mostly agrees with itself
    along = expert_actions(house2_map, robot, (goal.x, goal.y), traj.poses)
    assert np.mean(along == np.array([int(a) for a in traj.actions])) > 0.8
    outside = Pose2D(-100.0, -100.0, 0.0)  # off the map: no plan reaches the goal
    assert expert_actions(house2_map, robot, (goal.x, goal.y), [outside])[0] == NO_LABEL


def test_visits_join_the_training_split_only_with_their_rows_past_the_trajectories():
    base = Examples(np.array([[0, 0], [0, 1]]), np.array([[0, 1], [0, 1]]), 2, np.array([0, 1]),
                    np.array([0, 0]), np.array([0]), np.array([1]))
    labels = np.array([0, NO_LABEL, 2, STOP, 1])
    visits = Visits(np.zeros((5, 3), np.float32), np.array([7, 7, 7, 9, 9]),
                    np.array([1, 1, 1, 0, 0]), labels, np.zeros((5, 4), np.float16), {})
    goal_rows = np.array([[10, 11], [20, 21]])
    extra = visits.examples(goal_rows, [-1, 0], 2, with_stop=False, first_row=2)
    # history within a rollout, its first frame repeated; rows counted from 2
    assert extra.frames.tolist() == [[2, 2], [3, 4], [5, 6]]
    assert extra.labels.tolist() == [0, 2, 1] and extra.goals.tolist() == [[20, 21]] * 2 + [
        [10, 11]]
    joined = base.with_training(extra)
    assert joined.train.tolist() == [0, 2, 3, 4] and joined.test.tolist() == [1]
    assert joined.labels.tolist() == [0, 1, 0, 2, 1]
    assert len(visits.examples(goal_rows, [-1, 0], 2, with_stop=True, first_row=2).labels) == 4


def _dagger(data, models, tmp_path, *extra):
    cmd = [sys.executable, str(ROOT / "pipelines" / "dagger.py"), "--env", "house2",
           "--preset", "tiny", "--rollouts", "2", "--episodes", "1", "--max-steps", "25",
           "--workers", "1", "--data", str(data), "--models", str(models), "--evals",
           str(tmp_path / "evals"), "--out", str(tmp_path / "out"), "--no-progress", *extra]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path)


def _round_one(data: Path, models: Path, tmp_path: Path) -> tuple[Path, dict]:
    """``pipelines/dagger.py``'s first round on the tiny models: its folder and visits' meta."""
    result = _dagger(data, models, tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    round1 = tmp_path / "out" / "round-1"
    return round1, json.loads((round1 / "visits" / "meta.json").read_text())


def test_a_dagger_round_trains_on_the_visits_and_is_evaluated_beside_round_0(tiny_models,
                                                                             tmp_path, capsys):
    data, models = tiny_models
    round1, meta = _round_one(data, models, tmp_path)
    assert meta["rollouts"] == 2 and meta["visits"] > 0
    assert sum(meta["labels"].values()) == meta["visits"]
    trained = json.loads((round1 / "models" / "pano" / "house2-pano_nav" / "training.json")
                         .read_text())
    assert trained["dagger"] == [meta]
    assert trained["command"].startswith("python pipelines/dagger.py --env house2 --preset tiny")
    report = (tmp_path / "out" / "dagger.md").read_text()
    for row in ("| round 0, loc |", "| round 0, no-loc |", "| round 1, loc |",
                "| round 1, no-loc |", "python pipelines/dagger.py --env house2 --preset tiny",
                "done within 0.2 m of the goal"):
        assert row in report
    # the rollouts stopped at dagger.STOP_RADIUS (0.2 m); labelling on two processes gives
    # the labels the pipeline's one process did
    rollouts = round1 / "rollouts" / "house2" / "navigator-loc-loc-radius0.2"
    episodes = EpisodeSet.load(rollouts.parent / "episodes-train-2-seed1-limit25.json.gz")
    with np.load(round1 / "visits" / "visits.npz") as stored:
        labels = stored["labels"]
    two = label_visits(WorldArgs(data, "house2").open(), episodes,
                       read_records(rollouts / RECORDS), workers=2)
    assert np.array_equal(two["labels"], labels)
    # the collection benchmark runs on these rollouts and prints every figure
    bench = runpy.run_path(str(ROOT / "pipelines" / "bench_dagger.py"))["main"]
    assert bench(["--rollouts", str(round1 / "rollouts"), "--env", "house2", "--data", str(data),
                  "--models", str(models), "--count", "2", "--workers", "1"]) == 0
    printed = capsys.readouterr().out
    for row in ("| label_visits, 1 process(es) |", "| raw: plan per pose, 1 process |",
                "| embed_poses (render + embed), 1 process |",
                "| raw: encode, batches of 256 |",
                "labels the same on every worker count: True"):
        assert row in printed
    # again, evaluating the last round only, with the test episodes gone: they are made
    # anew (the same file), round 1's evaluations are up to date, round 0 is not evaluated
    test_file = tmp_path / "evals" / "house2" / "episodes-fresh-1-seed0-limit25.json.gz"
    made = file_sha256(test_file)
    test_file.unlink()
    again = _dagger(data, models, tmp_path, "--evaluate", "last")
    assert again.returncode == 0, again.stderr[-3000:]
    assert file_sha256(test_file) == made
    assert (again.stdout + again.stderr).count("up to date") >= 6
    assert f"--out {tmp_path / 'evals'} " not in again.stderr
    report = (tmp_path / "out" / "dagger.md").read_text()
    assert "| round 0, loc |" not in report and "| round 1, no-loc |" in report
    assert "| 0 | 0 |" in report and "(--evaluate last)" in report
    # the starting models are untouched: round 1 trained into its own folder
    assert "dagger" not in json.loads((models / "pano" / "house2-pano_nav" / "training.json")
                                      .read_text())


@pytest.mark.slow
def test_other_navigator_settings_collect_again_and_evaluate_apart(tiny_models, tmp_path):
    data, models = tiny_models
    round1, meta = _round_one(data, models, tmp_path)
    # rollouts ended at the success radius, by a navigator that breaks its turns in place:
    # their own folder, the visits collected again from them and the policy trained again on
    # those; the evaluations in folders of their own too, with the final approach's no-LOC
    # runs (driving after every check, the depth guard on, turns in place broken by a drive)
    # beside them
    wider = _dagger(data, models, tmp_path, "--stop-radius", "0.5", "--unstick-turns", "5",
                    "--approach", "--approach-from", "0", "--guard", "--unstick-drive", "3")
    assert wider.returncode == 0, wider.stderr[-3000:]
    run = round1 / "rollouts" / "house2" / "navigator-loc-unstick-turns5"
    assert json.loads((run / "run.json").read_text())["agent"]["config"] == [
        ["unstick_turns", 5]]
    assert (round1 / "eval" / "house2" / "navigator-no-loc-unstick-turns5" / "results.json"
            ).is_file()
    assert "collecting again" in wider.stderr
    again_meta = json.loads((round1 / "visits" / "meta.json").read_text())
    assert again_meta["records_sha256"] != meta["records_sha256"]
    retrained = json.loads((round1 / "models" / "pano" / "house2-pano_nav" / "training.json")
                           .read_text())
    assert retrained["dagger"] == [again_meta]
    for evals in (tmp_path / "evals", round1 / "eval"):
        run = (evals / "house2"
               / "navigator-no-loc-unstick-turns5-unstick-drive3-approach1-approach-from0-guard1")
        assert json.loads((run / "run.json").read_text())["agent"]["config"] == [
            ["unstick_turns", 5], ["unstick_drive", 3], ["approach", True], ["approach_from", 0],
            ["guard", True]]
    report = (tmp_path / "out" / "dagger.md").read_text()
    for row in ("done within 0.5 m of the goal",
                "| round 0, no-loc, approach from 0, guard, unstick drive 3 |",
                "| round 1, no-loc, approach from 0, guard, unstick drive 3 |",
                "--unstick-turns=5 --unstick-drive=3 --approach --approach-from=0 --guard",
                "driving after checks of a mean over 0 and the depth guard",
                "driving up to 3 steps the clear way"):
        assert row in report


@pytest.mark.parametrize("bad, says", [(["--rounds", "0"], "at least 1"),
                                       (["--rollouts", "0"], "at least 1"),
                                       (["--stop-radius", "0"], "must be a positive number"),
                                       (["--unstick-turns", "-1"], "at least 0"),
                                       (["--workers", "0"], "at least 1"),
                                       (["--max-steps", "0"], "--max-steps must be at least 1"),
                                       (["--guard"], "add --approach"),
                                       (["--unstick-drive", "3"], "add --approach"),
                                       (["--approach", "--unstick-drive", "3"],
                                        "add --unstick-turns"),
                                       (["--approach", "--approach-from", "1"],
                                        "--approach-from must be a probability in [0, 1)")])
def test_bad_values_are_refused_before_any_work(bad, says, tmp_path, capsys):
    main = runpy.run_path(str(ROOT / "pipelines" / "dagger.py"))["main"]
    with pytest.raises(SystemExit) as exit:
        main(["--env", "house2", *bad, "--out", str(tmp_path / "out")])
    assert exit.value.code == 2 and says in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
