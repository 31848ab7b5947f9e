"""A tiny build as a user meets it: stock LeRobot loading, replay, splits, reruns, bad input."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import episodes, frames_table, manifest

from pano_dataset.build.config import BuildConfig, preset_values
from pano_dataset.build.estimate import estimate
from pano_dataset.build.executor import LocalExecutor
from pano_dataset.build.kinds import kinds_for
from pano_dataset.cli import main
from pano_dataset.scenes import load_scene
from pano_dataset.sim.actions import Action
from pano_dataset.sim.pose import Pose2D
from pano_dataset.sim.simulator import Simulator

TRAJ = "pano/house2-trajectories"
PANO = "pano/house2-panoramas"


def test_stock_loader_finds_the_roots_without_root(tiny_build):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(TRAJ)
    assert ds.root == tiny_build["trajectories"]
    m = manifest(tiny_build["trajectories"])
    assert ds.num_episodes == m["counts"]["episodes"] == 8
    assert ds.num_frames == m["counts"]["frames"]
    item = ds[0]
    assert tuple(item["observation.images.rgb"].shape) == (3, 32, 32)
    assert tuple(item["observation.images.depth"].shape) == (1, 32, 32)
    assert float(item["action"].sum()) == 1.0
    stats = ds.meta.stats
    for key in ("observation.images.rgb", "observation.images.depth", "observation.state",
                "action"):
        assert key in stats and "mean" in stats[key]
    pano = LeRobotDataset(PANO)
    assert pano.num_episodes == 4 and pano.num_frames == 32


def test_delta_timestamps_give_four_past_frames_and_the_current(tiny_build):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    deltas = [-0.4, -0.3, -0.2, -0.1, 0.0]
    ds = LeRobotDataset(TRAJ, delta_timestamps={"observation.images.rgb": deltas,
                                                "observation.state": deltas})
    plain = LeRobotDataset(TRAJ)
    k = 10  # frame 10 of episode 0: all five frames inside the episode
    item = ds[k]
    assert tuple(item["observation.images.rgb"].shape) == (5, 3, 32, 32)
    assert not item["observation.images.rgb_is_pad"].any()
    for j, offset in enumerate(range(-4, 1)):
        assert (item["observation.state"][j] == plain[k + offset]["observation.state"]).all()
    first = ds[0]  # at an episode start the history is padded, and flagged
    assert first["observation.state_is_pad"].tolist() == [True] * 4 + [False]


def test_every_action_replays_to_the_next_stored_pose(tiny_build):
    table = frames_table(tiny_build["trajectories"],
                         ["observation.state", "action", "episode_index"]).to_pandas()
    with Simulator(load_scene("house2"), resolution=16, renderer="tiny") as sim:
        for _, ep in table.groupby("episode_index"):
            states = np.stack(ep["observation.state"].to_numpy())
            actions = np.stack(ep["action"].to_numpy()).argmax(1)
            assert actions[-1] == Action.STOP and (actions[:-1] != Action.STOP).all()
            for s, a, nxt in zip(states[:-1], actions[:-1], states[1:], strict=True):
                sim.reset(Pose2D.from_array(s))
                result = sim.step(int(a))
                assert not result.collided
                assert np.allclose(result.pose.as_array(), nxt, atol=1e-4)


def test_goals_and_episode_table(tiny_build):
    traj, pano = tiny_build["trajectories"], tiny_build["panoramas"]
    eps, goals = episodes(traj), episodes(pano)
    assert len(goals) == 4 and list(goals["split"]) == ["train"] * 3 + ["test"]
    info = json.loads((traj / "meta" / "info.json").read_text())
    n_train = int((eps["split"] == "train").sum())
    assert info["splits"] == {"train": f"0:{n_train}", "test": f"{n_train}:{len(eps)}"}
    test_goals = set(goals.loc[goals["split"] == "test", "goal_index"])
    # no test goal in a train episode, in the episode table and in the frames themselves
    assert not test_goals & set(eps.loc[eps["split"] == "train", "goal_index"])
    frames = frames_table(traj, ["goal.index", "episode_index"]).to_pandas()
    train_frames = frames[frames["episode_index"] < n_train]
    assert not test_goals & set(train_frames["goal.index"].to_numpy().ravel().tolist())
    assert (eps["end_error"] <= 0.1).all()
    assert (eps["geodesic_length"] <= eps["path_length"] + 0.15).all()
    assert (eps["geodesic_length"] > 0.9).all()
    for col in ("start_x", "goal_x", "end_x", "plan_length", "retries", "num_frames"):
        assert col in eps
    m = manifest(traj)
    assert m["panoramas"]["content_sha256"] == manifest(pano)["content_sha256"]
    assert (traj / "pano" / "scene" / "navmap.yaml").exists()


def test_panorama_views_are_45_degrees_apart(tiny_build):
    table = frames_table(tiny_build["panoramas"],
                         ["observation.state", "view.index", "episode_index"]).to_pandas()
    ep = table[table["episode_index"] == 1]
    yaws = np.stack(ep["observation.state"].to_numpy())[:, 2]
    steps = np.diff(np.unwrap(yaws))
    assert np.allclose(steps, np.pi / 4, atol=1e-5)
    assert ep["view.index"].to_numpy().ravel().tolist() == list(range(8))


def test_same_config_is_up_to_date(tiny_build, capsys):
    before = (tiny_build["trajectories"] / "pano" / "manifest.json").stat().st_mtime_ns
    assert main(["build", "--env", "house2", "--preset", "tiny"]) == 0
    assert "up to date" in capsys.readouterr().out
    assert (tiny_build["trajectories"] / "pano" / "manifest.json").stat().st_mtime_ns == before


def test_other_config_is_refused_without_overwrite(tiny_build, capsys):
    assert main(["build", "--env", "house2", "--preset", "tiny", "--seed", "3"]) == 2
    err = capsys.readouterr().err
    assert "--overwrite" in err and "another config" in err


def test_build_is_deterministic_and_overwrite_replaces(tiny_build, tmp_path):
    args = ["build", "--env", "house2", "--preset", "tiny", "--out", str(tmp_path)]
    assert main([*args, "--workers", "1"]) == 0
    for kind, root in tiny_build.items():  # every kind: the same data on 1 and 2 workers
        ours, reference = manifest(tmp_path / root.name), manifest(root)
        assert ours["config_sha256"] == reference["config_sha256"], kind
        assert ours["content_sha256"] == reference["content_sha256"], kind
    assert main([*args, "--seed", "5", "--overwrite"]) == 0
    for root in tiny_build.values():
        assert manifest(tmp_path / root.name)["content_sha256"] != manifest(root)[
            "content_sha256"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(r.name
                                                                for r in tiny_build.values())


def test_dry_run_estimate_is_close_to_the_real_size(tiny_build, capsys):
    scene = load_scene("house2")
    config = BuildConfig(env="house2", scene_sha256=scene.sha256, workers=2,
                         **preset_values("tiny", "house2"))
    with LocalExecutor(2) as ex:
        est = estimate(config, ex, kinds_for(config))
    for kind, root in tiny_build.items():
        real = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
        assert abs(est.bytes[kind] - real) <= 0.3 * real, (kind, est.bytes[kind], real)
    assert est.frames["trajectories"] == manifest(tiny_build["trajectories"])["counts"]["frames"]
    assert main(["build", "--env", "house2", "--preset", "tiny", "--dry-run",
                 "--out", "/nonexistent/pano-dry-run"]) == 0
    assert "estimate:" in capsys.readouterr().out
    assert not Path("/nonexistent/pano-dry-run").exists()


@pytest.mark.parametrize("extra,message", [
    (["--goals", "1"], "--goals must be an integer >= 2"),
    (["--episodes", "0"], "--episodes must be an integer >= 1"),
    (["--resolution", "8"], "--resolution must be an integer in [16, 1024]"),
    (["--resolution", "5000"], "--resolution must be an integer in [16, 1024]"),
    (["--seed", "-1"], "--seed must be an integer"),
    (["--repo-prefix", "a/b"], "invalid repo prefix"),
    (["--workers", "0"], "--workers must be a positive integer"),
    (["--kind", "maps"], "unknown kind 'maps'; choose one of panoramas, trajectories, "
                         "autoencoder, goal_pairs or all"),
    (["--preset", "huge"], "unknown preset 'huge'; choose one of tiny, default, paper"),
    (["--views", "150"], "--views must be an integer >= 200"),
    (["--pairs", "3"], "--pairs must be an integer >= --goals (4"),
    (["--env", "house9"], "unknown env 'house9'"),
])
def test_bad_input_fails_before_any_work(tmp_path, extra, message):
    args = ["build", "--env", "house2", "--preset", "tiny", "--out", str(tmp_path / "out")]
    result = subprocess.run([sys.executable, "-m", "pano_dataset.cli", *args, *extra],
                            capture_output=True, text=True)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert message in result.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.parametrize("env", ["house1", "house17", "area2", "area1"])
def test_tiny_build_of_every_builtin_env(env, tmp_path):
    assert main(["build", "--env", env, "--preset", "tiny", "--out", str(tmp_path)]) == 0
    m = manifest(tmp_path / f"{env}-trajectories")
    assert m["counts"]["episodes"] == 8 and m["counts"]["test_episodes"] >= 1
    eps = episodes(tmp_path / f"{env}-trajectories")
    assert (eps["end_error"] <= 0.1).all()


def test_a_robot_that_does_not_fit_is_refused(tmp_path):
    robot = tmp_path / "wide.json"
    robot.write_text(json.dumps({"base_diameter": 2.5}))
    result = subprocess.run([sys.executable, "-m", "pano_dataset.cli", "build", "--env", "house2",
                             "--preset", "tiny", "--out", str(tmp_path / "out"), "--robot",
                             str(robot)], capture_output=True, text=True)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "fits in only" in result.stderr
    assert not (tmp_path / "out").exists()


def test_a_build_without_the_free_disk_refuses_to_start(tmp_path, monkeypatch):
    import shutil as shutil_module

    from pano_dataset.build import estimate as estimate_module
    from pano_dataset.build import run as build_module

    real = shutil_module.disk_usage
    monkeypatch.setattr(estimate_module.shutil, "disk_usage",
                        lambda p: real(p)._replace(free=1_000_000))
    scene = load_scene("house2")
    config = BuildConfig(env="house2", scene_sha256=scene.sha256, out=tmp_path, workers=1,
                         **preset_values("tiny", "house2"))
    with pytest.raises(build_module.PanoError, match="not enough free disk"):
        build_module.build(config, log=lambda *_: None)
    assert list(tmp_path.iterdir()) == []


def test_raw_logs_beside_the_datasets_match_them_exactly(tiny_build):
    from mcap.reader import make_reader

    from pano_dataset.format.rawlog import read_frames

    traj = tiny_build["trajectories"]
    m = manifest(traj)
    logs = sorted((traj / "raw").glob("*.mcap"))
    assert m["raw_logs"] == {"written": True, "files": len(logs)} and len(logs) == 8
    assert all(f"raw/{p.name}" in m["files"] for p in logs)
    assert manifest(tiny_build["panoramas"])["raw_logs"]["files"] == 1
    import io

    import pyarrow.compute as pc
    from PIL import Image

    from pano_dataset.format.features import decode_depth

    table = frames_table(traj, ["observation.images.rgb", "observation.images.depth",
                                "episode_index"])
    table = table.filter(pc.equal(table["episode_index"], 2))
    frames = read_frames(logs[2])
    assert len(frames) == table.num_rows
    pngs = table["observation.images.rgb"].combine_chunks().field("bytes").to_pylist()
    depth = [decode_depth(b) for b in
             table["observation.images.depth"].combine_chunks().field("bytes").to_pylist()]
    for k, got in enumerate(frames):
        np.testing.assert_array_equal(got["rgb"], np.asarray(Image.open(io.BytesIO(pngs[k]))))
        np.testing.assert_array_equal(got["depth"], depth[k])  # uint16 mm on both sides
        assert got["depth"].dtype == np.uint16
    with open(logs[2], "rb") as f:
        meta = {r.name: r.metadata for r in make_reader(f, validate_crcs=True).iter_metadata()}
    eps = episodes(traj)
    assert meta["episode"] == {"index": "2", "goal_index": str(eps["goal_index"][2]),
                               "split": eps["split"][2]}
    assert meta["pano"]["env"] == "house2"


def test_no_raw_skips_the_logs(tmp_path):
    assert main(["build", "--env", "house2", "--preset", "tiny", "--kind", "panoramas",
                 "--no-raw", "--out", str(tmp_path)]) == 0
    root = tmp_path / "house2-panoramas"
    assert not (root / "raw").exists()
    assert manifest(root)["raw_logs"] == {"written": False, "files": 0}
    assert manifest(root)["config"]["raw_logs"] is False


@pytest.mark.parametrize("kind,roots", [("autoencoder", ["autoencoder"]),
                                        ("goal_pairs", ["goal_pairs", "panoramas"])])
def test_one_kind_builds_alone_with_what_it_refers_to(tiny_build, tmp_path, kind, roots):
    assert main(["build", "--env", "house2", "--preset", "tiny", "--kind", kind, "--no-raw",
                 "--workers", "1", "--out", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"house2-{k}" for k in roots)
    m = manifest(tmp_path / f"house2-{kind}")
    assert m["config"]["raw_logs"] is False and m["kind"] == kind


def test_a_goal_plan_survives_its_file_exactly(tmp_path):
    from pano_dataset.build.kinds.trajectories import GoalPlan, plan_goal
    from pano_dataset.build.world import world

    config = BuildConfig(env="house2", scene_sha256=load_scene("house2").sha256,
                         **preset_values("tiny", "house2"))
    plan = plan_goal(config, 1)
    plan.save(tmp_path / "p.npz")
    back = GoalPlan.load(tmp_path / "p.npz", world(config).goals[1])
    assert back.rejections == plan.rejections and back.goal == plan.goal
    assert len(back.trajectories) == len(plan.trajectories) == 2
    for a, b in zip(back.trajectories, plan.trajectories, strict=True):
        assert a.poses == b.poses and a.actions == b.actions and a.end == b.end
        assert (a.geodesic, a.plan_length, a.retries) == (b.geodesic, b.plan_length, b.retries)
        assert a.goal == b.goal and np.array_equal(a.plan, b.plan)


def test_the_default_preset_gives_each_trajectory_its_own_goal():
    values = preset_values("default", "house1")
    assert values["goals"] == values["episodes"] == 1400 and values["pairs"] == 60_000
    paper = preset_values("paper", "house1")
    assert paper["episodes"] == 7000 and paper["goals"] == 700


def test_a_trajectories_shard_holds_about_ten_trajectories_of_whole_goals(tmp_path):
    import pyarrow.parquet as pq

    from pano_dataset.build.kinds.trajectories import goals_per_shard

    def config(goals, episodes):
        return BuildConfig(env="house2", scene_sha256="0" * 64, goals=goals, episodes=episodes)

    assert goals_per_shard(config(8, 80)) == 1  # ten trajectories a goal: a goal a shard
    assert goals_per_shard(config(20, 20)) == 10  # one a goal: ten goals a shard
    assert goals_per_shard(config(4, 400)) == 1
    assert main(["build", "--env", "house2", "--preset", "tiny", "--kind", "trajectories",
                 "--goals", "20", "--episodes", "20", "--no-raw", "--workers", "1", "--out",
                 str(tmp_path)]) == 0
    root = tmp_path / "house2-trajectories"
    files = sorted((root / "data").rglob("*.parquet"))
    assert len(files) == 2
    table = episodes(root)
    assert sorted(table["goal_index"]) == list(range(20))  # every goal its own trajectory
    goals = [set(np.ravel(pq.read_table(f, columns=["goal.index"])["goal.index"].to_pylist())
                 .tolist()) for f in files]
    assert goals == [set(range(10)), set(range(10, 20))]  # whole goals, in order
