"""The RL baselines: rewards against hand-computed cases, the observation wrappers under
``check_env``, PPO trained a few hundred frames, resumed, and evaluated through the harness,
and the target-driven actor-critic (its shared encoder, its targets) trained and evaluated."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest


def test_pointnav_reward_hand_computed():
    from pano_policy.baselines.rl.rewards import REWARDS

    reward = REWARDS["pointnav"]()
    reward.reset({"geodesic_distance": 3.0})
    # 0.1 m closer: -0.01 + 0.1
    assert reward.step({"geodesic_distance": 2.9, "success": False}) == pytest.approx(0.09)
    # a turn on the spot: the slack only
    assert reward.step({"geodesic_distance": 2.9, "success": False}) == pytest.approx(-0.01)
    # 0.05 m farther
    assert reward.step({"geodesic_distance": 2.95, "success": False}) == pytest.approx(-0.06)
    # done at the goal: slack + 0.15 closer + 2.5
    assert reward.step({"geodesic_distance": 2.8, "success": True}) == pytest.approx(2.64)


def test_target_reward_hand_computed():
    from pano_policy.baselines.rl.rewards import REWARDS

    reward = REWARDS["target"]()
    reward.reset({"geodesic_distance": 3.0})
    assert reward.step({"geodesic_distance": 2.0, "success": False}) == pytest.approx(-0.01)
    assert reward.step({"geodesic_distance": 0.3, "success": True}) == pytest.approx(10.0)


def test_goal_vector_and_rgbd():
    from pano_policy.baselines.rl.observation import goal_vector, rgbd

    # robot at the origin facing +y; goal 2 m along +x: 90° to its right
    d, c, s = goal_vector(np.array([0.0, 0.0, math.pi / 2]), np.array([2.0, 0.0, 0.0]))
    assert (d, c, s) == pytest.approx((2.0, 0.0, -1.0), abs=1e-6)
    obs = {"rgb": np.full((2, 2, 3), 7, np.uint8),
           "depth": np.array([[0, 10_000], [5_000, 2_000]], np.uint16)}
    image = rgbd(obs, depth_max=10.0)
    assert image.shape == (2, 2, 4) and image.dtype == np.uint8
    assert image[..., 3].tolist() == [[0, 255], [128, 51]]  # 0 stays "no return"
    assert (image[..., :3] == 7).all()


@pytest.fixture(scope="module")
def wrapped_env():
    from pano_policy.baselines.rl.envs import WorldSpec, make_env

    return make_env(WorldSpec("house2", resolution=32, renderer="tiny"), "pointnav")


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_wrapper_passes_check_env(wrapped_env):
    from gymnasium.utils.env_checker import check_env

    check_env(wrapped_env, skip_render_check=True)
    assert wrapped_env.action_space.n == 3


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_dfp_wrapper_passes_check_env_and_measures(wrapped_env):
    from gymnasium.utils.env_checker import check_env

    from pano_policy.baselines.rl.envs import WorldSpec, make_env
    from pano_policy.baselines.rl.observation import MeasurementWrapper

    env = make_env(WorldSpec("house2", resolution=32, renderer="tiny"), "pointnav",
                   wrapper=MeasurementWrapper, collisions="block")
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=2)
    assert obs["measure"].tolist() == pytest.approx([info["geodesic_distance"], 0.0])
    assert set(obs) == {"rgbd", "goal", "measure"}


def test_wrapper_stops_by_position(wrapped_env):
    from pano_dataset.sim.pose import Pose2D
    from pano_policy.baselines.rl.observation import STOP_RADIUS

    wrapped_env.reset(seed=3)
    inner = wrapped_env.unwrapped
    goal = inner.episode.goal
    # put the robot just outside the stop radius, facing the goal, then step forward
    yaw = 0.0
    start = Pose2D(goal.x - (STOP_RADIUS + 0.05) * math.cos(yaw),
                   goal.y - (STOP_RADIUS + 0.05) * math.sin(yaw), yaw)
    inner.sim.reset(start)
    if inner.sim.step(0).collided:  # a wall beside this goal: nothing to check here
        pytest.skip("no free approach to this goal")
    inner.sim.reset(start)
    _, reward, terminated, _, info = wrapped_env.step(0)
    assert terminated and info["success"] and info["called_done"]
    assert reward > 2.0  # the success bonus


@pytest.mark.parametrize("collisions", ["end", "block"])
def test_collisions_end_or_block_the_episode(collisions):
    from pano_policy.evaluation.env import ImageNavEnv

    env = ImageNavEnv("house2", resolution=32, renderer="tiny", collisions=collisions)
    env.reset(seed=1)
    for _ in range(400):  # forward until the first wall
        before = env.pose
        _, _, terminated, truncated, info = env.step(0)
        if info["collided"]:
            break
    assert info["collided"] and info["collisions"] == 1 and env.pose == before
    assert terminated == (collisions == "end") and not truncated
    if collisions == "block":  # the episode goes on: a turn moves nobody into the wall
        _, _, terminated, _, info = env.step(1)
        assert not terminated and not info["collided"] and info["collisions"] == 1


def test_unknown_collision_rule_is_refused():
    from pano_dataset.errors import PanoError
    from pano_policy.evaluation.env import ImageNavEnv

    with pytest.raises(PanoError, match="choose one of end, block"):
        ImageNavEnv("house2", resolution=32, renderer="tiny", collisions="slide")


def _train(out, data, steps, *extra, method="ppo"):
    from pano_policy.cli import main

    return main(["baseline", "train", "--method", method, "--env", "house2", "--data", str(data),
                 "--out", str(out), "--steps", str(steps), "--envs", "2",
                 "--checkpoint-every", "128", "--eval-every", "100000", "--eval-episodes", "1",
                 "--eval-max-steps", "60", "--no-progress", *extra])


@pytest.mark.parametrize("bad, says", [(["--steps", "0"], "at least one frame"),
                                       (["--envs", "0"], "--envs must be an integer >= 1"),
                                       (["--eval-max-steps", "0"], "at least one step"),
                                       (["--method", "sac"], "ppo")])
def test_bad_training_values_are_refused_before_any_work(bad, says, tmp_path, capsys):
    from pano_policy.cli import main

    assert main(["baseline", "train", "--method", "ppo", "--env", "house2", "--out",
                 str(tmp_path / "models"), *bad]) == 2
    assert says in capsys.readouterr().err
    assert not (tmp_path / "models").exists()


def _evaluate(agent, tmp_path, data):
    """``pano-policy eval --agent <agent> --episodes 2 --max-steps 60`` of the run under
    ``tmp_path/models`` (an untrained model drives to the step limit: 60, not 500, keeps the
    test short): its results.json."""
    from pano_policy.cli import main

    out = tmp_path / "eval"
    assert main(["eval", "--env", "house2", "--agent", agent, "--models",
                 str(tmp_path / "models"), "--data", str(data), "--out", str(out),
                 "--episodes", "2", "--max-steps", "60", "--workers", "1",
                 "--no-progress"]) == 0
    results = json.loads((out / "house2" / agent / "results.json").read_text())
    assert results["episodes"]["count"] == 2
    return results


def test_ppo_trains_resumes_and_evaluates(tiny_build, tmp_path):
    from pano_policy.baselines.rl.train import run_folder

    data = tiny_build["panoramas"].parent
    assert _train(tmp_path / "models", data, 256) == 0
    folder = run_folder(tmp_path / "models", "house2", "ppo")
    run = json.loads((folder / "run.json").read_text())
    assert run["budget"]["done"] == 256 and run["budget"]["frames"] == 256
    assert run["key"]["resolution"] == 32 and run["key"]["from_datasets"]
    assert run["key"]["collisions"] == "block"  # Habitat's training rule, the default
    assert (folder / "curve.png").is_file()
    assert json.loads((folder / "curve.json").read_text())[-1]["frames"] == 256
    # the same command: up to date; a larger budget continues with the count kept
    assert _train(tmp_path / "models", data, 256) == 0
    assert _train(tmp_path / "models", data, 512) == 0
    run = json.loads((folder / "run.json").read_text())
    assert run["budget"]["done"] == 512
    # the curve: the untrained model at 0, each session's end; none repeated on resuming;
    # each point's held-out episodes under --eval-max-steps
    curve = json.loads((folder / "curve.json").read_text())
    assert [p["frames"] for p in curve] == [0, 256, 512]
    assert {p["step_limit"] for p in curve} == {60}
    # another seed in the same folder is refused in one line
    assert _train(tmp_path / "models", data, 768, "--seed", "1") == 2

    results = _evaluate("ppo", tmp_path, data)
    assert results["models"]["ppo"]["frames"] == 512


@pytest.fixture(scope="module")
def target_env():
    from pano_policy.baselines.rl.envs import WorldSpec, draw_targets, make_env
    from pano_policy.baselines.rl.observation import TargetImageWrapper

    spec = WorldSpec("house2", resolution=32, renderer="tiny")
    targets = draw_targets(spec.open(), 3, seed=0)
    return make_env(spec, "target", wrapper=TargetImageWrapper, targets=targets), targets, spec


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_target_wrapper_passes_check_env_and_trains_on_its_targets(target_env):
    from gymnasium.utils.env_checker import check_env

    from pano_policy.baselines.rl.observation import rgbd

    env, targets, spec = target_env
    check_env(env, skip_render_check=True)
    assert set(env.observation_space.spaces) == {"rgbd", "target"}  # no goal vector
    for seed in range(4):
        obs, info = env.reset(seed=seed)
        goal = env.unwrapped.episode.goal
        assert min(math.hypot(goal.x - x, goal.y - y) for x, y, _ in targets) < 1e-9
        raw = env.unwrapped._observation()
        first = {"rgb": raw["goal_rgb"][0], "depth": raw["goal_depth"][0]}
        assert (obs["target"] == rgbd(first, env.depth_max)).all()  # the panorama's first view
    # the same seed draws the same targets; another seed others
    from pano_policy.baselines.rl.envs import draw_targets

    world = spec.open()
    assert draw_targets(world, 3, seed=0) == targets != draw_targets(world, 3, seed=1)


def test_actor_critic_encoder_is_shared(target_env):
    import torch
    from stable_baselines3.common.preprocessing import preprocess_obs
    from stable_baselines3.common.vec_env import DummyVecEnv

    from pano_policy.baselines.rl.methods import method

    env = target_env[0]
    model = method("actor-critic").build(DummyVecEnv([lambda: env]), seed=0, device="cpu")
    extractor = model.policy.features_extractor
    calls = []
    extractor.encoder.register_forward_hook(lambda module, args, out: calls.append(module))
    obs, _ = env.reset(seed=0)
    batch = preprocess_obs(model.policy.obs_to_tensor(obs)[0], model.observation_space)
    features = extractor(batch)
    assert len(calls) == 2 and calls[0] is calls[1] is extractor.encoder
    # one encoder's parameters in the whole extractor: no second copy for the target
    own = {id(p) for m in (extractor.encoder, extractor.fusion, extractor.scene)
           for p in m.parameters()}
    assert {id(p) for p in extractor.parameters()} == own
    assert features.shape == (1, 512) and model.policy.action_net.out_features == 3
    swapped = extractor({"rgbd": batch["target"], "target": batch["rgbd"]})
    assert not torch.allclose(swapped, features)  # both images reach the fused layer, in order


def test_actor_critic_trains_and_evaluates(tiny_build, tmp_path):
    from pano_policy.baselines.rl.train import run_folder

    data = tiny_build["panoramas"].parent
    assert _train(tmp_path / "models", data, 200, method="actor-critic") == 0
    folder = run_folder(tmp_path / "models", "house2", "actor-critic")
    run = json.loads((folder / "run.json").read_text())
    assert run["budget"]["done"] >= 200 and run["key"]["config"]["method"] == "actor-critic"
    assert run["key"]["config"]["reward"] == "target" and len(run["targets"]) == 100
    assert (folder / "model.zip").is_file() and (folder / "curve.png").is_file()

    results = _evaluate("actor-critic", tmp_path, data)
    assert results["models"]["actor-critic"]["frames"] == run["budget"]["done"]


def test_ppo_agent_refuses_missing_run(tiny_build, tmp_path, capsys):
    from pano_policy.cli import main

    data = tiny_build["panoramas"].parent
    assert main(["eval", "--env", "house2", "--agent", "ppo", "--models", str(tmp_path),
                 "--data", str(data), "--out", str(tmp_path / "eval"), "--episodes", "1",
                 "--workers", "1", "--no-progress"]) == 2
    assert "no trained ppo model" in capsys.readouterr().err


def test_agent_resets_recurrent_state():
    from pano_policy.baselines.rl.driver import RecurrentDriver

    class Model:
        def __init__(self):
            self.starts = []

        def predict(self, obs, state, start, deterministic):
            self.starts.append(bool(start[0]))
            return np.array([1]), "state"

    model = Model()
    driver = RecurrentDriver(model)
    obs = {"rgbd": np.zeros((4, 4, 4), np.uint8), "goal": np.zeros(3, np.float32)}
    driver.act(obs), driver.act(obs)
    driver.reset()
    driver.act(obs)
    assert model.starts == [True, False, True] and driver.state == "state"


@pytest.mark.slow
def test_a_killed_ppo_training_resumes_from_its_newest_checkpoint(tiny_build, tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    from pano_policy.baselines.rl.train import newest_checkpoint, run_folder

    data = tiny_build["panoramas"].parent
    folder = run_folder(tmp_path / "models", "house2", "ppo")
    args = ["baseline", "train", "--method", "ppo", "--env", "house2", "--data", str(data),
            "--out", str(tmp_path / "models"), "--envs", "2", "--checkpoint-every", "256",
            "--eval-every", "100000", "--eval-episodes", "1", "--eval-max-steps", "60",
            "--no-progress"]
    proc = subprocess.Popen([sys.executable, "-m", "pano_policy.cli", *args, "--steps",
                             "100000"], env={**os.environ}, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while newest_checkpoint(folder)[0] < 512 and time.monotonic() < deadline:
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    done, _ = newest_checkpoint(folder)
    assert 512 <= done < 100_000 and not (folder / "model.zip").exists()
    from pano_policy.cli import main

    assert main([*args, "--steps", str(done + 256)]) == 0
    run = json.loads((folder / "run.json").read_text())
    assert run["budget"]["done"] == done + 256


def test_dfp_targets_hand_computed():
    from pano_policy.baselines.rl.dfp import future_targets

    # geodesic and collisions at each of 3 steps' observations, then after the last action
    measures = np.array([[3.0, 0], [2.9, 0], [2.9, 1], [2.8, 1]])
    targets = future_targets(measures, offsets=(1, 2, 4)).reshape(3, 3, 2)
    # step 0: +1 -> 2.9 (-0.1, 0); +2 -> 2.9 (-0.1, +1); +4 is past the end: the last (2.8, 1)
    assert targets[0] == pytest.approx(np.array([[-0.1, 0], [-0.1, 1], [-0.2, 1]]))
    # the last step: every offset sees the measurement after its action
    assert targets[2] == pytest.approx(np.array([[-0.1, 0]] * 3))


def test_dfp_acts_by_the_goal_weighted_prediction():
    import torch

    from pano_policy.baselines.rl.dfp import DFP, goal_vector
    from pano_policy.baselines.rl.methods import DFPConfig

    config = DFPConfig(offsets=(1, 2), offset_weights=(0.0, 1.0), measure_weights=(-1.0, -2.0))
    assert goal_vector(config).tolist() == [0.0, 0.0, -1.0, -2.0]  # offset-major, as targets
    with pytest.raises(ValueError, match="one offset weight per offset"):
        DFPConfig(offsets=(1, 2))
    model = DFP(None, config, size=16, inputs=3)
    # action 1 is predicted to bring the goal 0.5 m nearer at +2 with one collision (score 0.5 -
    # 2 = -1.5); action 2 to bring it 0.2 m nearer with none (score 0.2): action 2 is chosen
    predicted = torch.tensor([[[0, 0, 0.0, 0], [0, 0, -0.5, 1], [9, 9, -0.2, 0]]])
    model.net.forward = lambda *args: predicted
    obs = {"rgbd": np.zeros((1, 16, 16, 4), np.uint8), "goal": np.zeros((1, 3), np.float32)}
    assert model.scores(obs)[0] == pytest.approx([0.0, -1.5, 0.2])
    assert model.predict(obs)[0].tolist() == [2]


def test_dfp_replay_keeps_the_most_recent():
    from pano_policy.baselines.rl.dfp import Replay

    replay = Replay(capacity=4)
    replay.add(x=np.arange(3))
    replay.add(x=np.arange(3, 6))
    assert replay.size == 4 and sorted(replay.arrays["x"].tolist()) == [2, 3, 4, 5]
    assert set(replay.sample(np.random.default_rng(0), 50)["x"].tolist()) == {2, 3, 4, 5}


@pytest.mark.slow  # 18 s; DFP's targets, acting and replay are tested above in the default suite
def test_dfp_trains_resumes_and_evaluates(tiny_build, tmp_path):
    import torch

    from pano_policy.baselines.rl.methods import method
    from pano_policy.baselines.rl.train import run_folder

    data = tiny_build["panoramas"].parent
    assert _train(tmp_path / "models", data, 300, method="dfp") == 0
    folder = run_folder(tmp_path / "models", "house2", "dfp")
    run = json.loads((folder / "run.json").read_text())
    assert run["budget"]["done"] == 300 and run["key"]["config"]["method"] == "dfp"
    first = method("dfp").load(folder / "model.zip")
    assert first.num_timesteps == 300 and first.size == 32
    assert _train(tmp_path / "models", data, 600, method="dfp") == 0  # continued
    resumed = method("dfp").load(folder / "model.zip")
    assert resumed.num_timesteps == 600
    before, after = first.net.state_dict(), resumed.net.state_dict()
    changed = [not torch.equal(before[k], after[k]) for k in before]
    assert any(changed)  # it learned: the minibatch updates ran

    results = _evaluate("dfp", tmp_path, data)
    assert results["models"]["dfp"]["frames"] == 600


@pytest.mark.slow  # 13 s
def test_the_rl_benchmark_runs(capsys):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "pipelines" / "bench_rl.py"
    spec = importlib.util.spec_from_file_location("bench_rl", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    assert bench.main(["--method", "dfp", "--resolution", "32", "--frames", "64",
                       "--envs", "1"]) == 0
    out = capsys.readouterr().out
    assert "| dfp | training loop (baseline train), 1 thread(s) |" in out
    assert "update per frame" in out
