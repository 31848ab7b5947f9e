"""A LeRobot policy folder drives pano's env both ways: through the harness's agent interface
(``--agent lerobot``) and through ``lerobot-eval --env.type=pano``. The policy is stock ACT
trained for 2 steps on the tiny house2 build by the card's recipe (``act_args``), made small."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import manifest

from pano_dataset.errors import PanoError
from pano_dataset.format.card import act_args
from pano_dataset.sim.actions import Action

STEPS = 10  # step limit of the episodes played: an untrained policy seldom stops on its own
SMALL_ACT = ["--policy.dim_model=64", "--policy.n_heads=2", "--policy.dim_feedforward=128",
             "--policy.n_encoder_layers=1", "--policy.n_vae_encoder_layers=1",
             "--policy.chunk_size=5", "--policy.n_action_steps=5"]
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}


def _tool(name):
    return str(Path(sys.executable).with_name(name))


@pytest.fixture(scope="module")
def act_folder(tiny_build, tmp_path_factory):
    """A ``pretrained_model`` folder of ACT on the RGB camera and the pose, as lerobot-train
    writes it."""
    root = tiny_build["trajectories"]
    out = tmp_path_factory.mktemp("act") / "train"
    cmd = [_tool("lerobot-train"), *act_args(manifest(root), str(root)), *SMALL_ACT,
           "--policy.device=cpu", "--steps=2", "--batch_size=2", "--num_workers=0",
           "--save_freq=2", f"--output_dir={out}", "--wandb.enable=false"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=ENV)
    assert result.returncode == 0, result.stderr[-3000:]
    return out / "checkpoints" / "last" / "pretrained_model"


def test_the_lerobot_agent_plays_episodes_with_valid_actions(act_folder, world):
    import pano_policy.baselines.lerobot_policy  # noqa: F401  (registers the agent)
    from pano_policy.evaluation.agents import AgentSpec, agent_class, make_agent
    from pano_policy.evaluation.env import ImageNavEnv

    spec = AgentSpec(name="lerobot", policy=act_folder)
    record = agent_class("lerobot").check(spec, world)["policy"]
    assert record["folder"] == str(act_folder) and record["type"] == "act"
    assert len(record["sha256"]) == 64
    agent = make_agent(spec, world)
    assert agent.keys == {"observation.images.rgb", "observation.state"}
    env = ImageNavEnv(world=world, step_limit=STEPS)
    for seed in range(2):
        observation, info = env.reset(seed=seed)
        agent.reset(observation, info)
        done = False
        while not done:
            action = agent.act(observation, info)
            assert type(action) is int and 0 <= action < len(Action)
            observation, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        assert 1 <= info["steps"] <= STEPS


def test_a_pano_nav_folder_gets_the_goal_panorama(world, tmp_path):
    """pano_nav's goal views are no input feature: its pre-processor's goal-views step adds
    them, and the agent hands them in from the env."""
    from lerobot.configs import FeatureType, PolicyFeature
    from lerobot.policies.factory import make_pre_post_processors

    from pano_policy.baselines.lerobot_policy import LeRobotAgent
    from pano_policy.evaluation.agents import AgentSpec
    from pano_policy.evaluation.env import ImageNavEnv
    from pano_policy.policies import PanoNavConfig
    from pano_policy.policies.encoder import EncoderConfig
    from pano_policy.policies.pano_nav.modeling_pano_nav import PanoNavPolicy

    config = PanoNavConfig(encoder=EncoderConfig(resolution=32, num_layers=5), device="cpu")
    config.input_features = {
        "observation.images.rgb": PolicyFeature(FeatureType.VISUAL, (3, 32, 32)),
        "observation.images.depth": PolicyFeature(FeatureType.VISUAL, (1, 32, 32))}
    config.output_features = {"action": PolicyFeature(FeatureType.ACTION, (len(Action),))}
    PanoNavPolicy(config).save_pretrained(tmp_path)
    for processor in make_pre_post_processors(config):
        processor.save_pretrained(tmp_path)
    spec = AgentSpec(name="lerobot", policy=tmp_path)
    assert LeRobotAgent.check(spec, world)["policy"]["type"] == "pano_nav"
    agent = LeRobotAgent(spec, world)
    assert {"observation.goal.rgb", "observation.goal.depth"} <= agent.keys
    env = ImageNavEnv(world=world, step_limit=3)
    observation, info = env.reset(seed=0)
    agent.reset(observation, info)
    assert agent.act(observation, info) in (Action.FORWARD, Action.LEFT, Action.RIGHT)


def test_check_refuses_what_it_cannot_drive_in_one_line(act_folder, world, tmp_path):
    from pano_policy.baselines.lerobot_policy import LeRobotAgent
    from pano_policy.evaluation.agents import AgentSpec

    other_res = tmp_path / "other-res"
    other_res.mkdir()
    for f in act_folder.iterdir():
        (other_res / f.name).symlink_to(f)
    config = json.loads((act_folder / "config.json").read_text())
    config["input_features"]["observation.images.rgb"]["shape"] = [3, 64, 64]
    (other_res / "config.json").unlink()
    (other_res / "config.json").write_text(json.dumps(config))
    unknown = tmp_path / "unknown"
    shutil.copytree(other_res, unknown, symlinks=True)
    (unknown / "config.json").write_text(json.dumps({**config, "type": "no_such_policy"}))
    cases = {None: "needs --policy", tmp_path / "absent": "no such policy folder",
             tmp_path: "not a LeRobot policy folder", unknown: "type 'no_such_policy'",
             other_res: "this env renders 32²"}
    for folder, needle in cases.items():
        with pytest.raises(PanoError) as err:
            LeRobotAgent.check(AgentSpec(name="lerobot", policy=folder), world)
        assert needle in str(err.value) and "\n" not in str(err.value)


def test_the_env_config_reports_an_experts_success():
    """``lerobot-eval`` reads success from the vector env's ``final_info["is_success"]``."""
    from lerobot.envs.utils import NEW_ROLLOUT_OPTION

    from pano_policy.baselines.expert import ExpertAgent
    from pano_policy.evaluation.agents import AgentSpec
    from pano_policy.evaluation.lerobot_env import PanoEnvConfig

    vec = PanoEnvConfig(task="house2", resolution=32, renderer="tiny").create_envs(1)["pano"][0]
    observation, info = vec.reset(seed=[3], options={NEW_ROLLOUT_OPTION: True})
    assert observation["pixels"]["rgb"].shape == (1, 32, 32, 3)
    assert observation["images.depth"].shape == (1, 1, 32, 32)
    assert observation["goal.rgb"].shape == (1, 8, 3, 32, 32)
    np.testing.assert_array_equal(observation["agent_pos"], info["pose"])
    expert = ExpertAgent(AgentSpec(name="expert"), vec.envs[0].unwrapped.world)
    expert.reset(None, {k: info[k][0] for k in ("pose", "goal", "episode_id")})
    for _ in range(vec.call("_max_episode_steps")[0]):
        one_hot = np.eye(len(Action), dtype=np.float32)[[expert.act(None, None)]]
        _, _, terminated, truncated, info = vec.step(one_hot)
        if terminated[0] or truncated[0]:
            break
    assert terminated[0] and info["final_info"]["is_success"][0]
    vec.close()


def test_batch_members_play_distinct_episodes_of_a_file(world, tmp_path):
    from lerobot.envs.utils import NEW_ROLLOUT_OPTION

    from pano_policy.evaluation.episodes import EpisodeSet, make_episodes
    from pano_policy.evaluation.lerobot_env import PanoEnvConfig

    episodes = make_episodes(world.sim, world.navmap, world.goal_set, 3, "fresh", seed=0)
    path = tmp_path / "episodes.json.gz"
    EpisodeSet(world.env, world.scene.sha256, world.sim.resolution, world.sim.robot, "fresh", 0,
               tuple(episodes)).save(path)
    config = PanoEnvConfig(task="house2", episodes=str(path), renderer="tiny")
    vec = config.create_envs(2)["pano"][0]
    played = [vec.reset(options={NEW_ROLLOUT_OPTION: True})[1]["episode_id"].tolist()
              for _ in range(2)]
    assert played == [[0, 1], [2, 0]]  # member k plays k, k + 2, ... (modulo the file's 3)
    vec.close()


def test_lerobot_eval_runs_the_policy_in_the_pano_env(act_folder, tmp_path):
    out = tmp_path / "eval"
    cmd = [_tool("lerobot-eval"), "--env.discover_packages_path=pano_policy.evaluation",
           "--env.type=pano", "--env.task=house2", "--env.resolution=32",
           "--env.renderer=tiny", f"--env.step_limit={STEPS}", f"--policy.path={act_folder}",
           "--policy.device=cpu", "--eval.n_episodes=2", "--eval.batch_size=1",
           f"--output_dir={out}"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=ENV,
                            cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    overall = json.loads((out / "eval_info.json").read_text())["overall"]
    assert overall["n_episodes"] == 2 and 0.0 <= overall["pc_success"] <= 100.0
    assert "pc_success" in result.stdout + result.stderr
