"""pano's three models train through the stock ``lerobot-train`` on pano's datasets, as
docs/models.md prints it: the autoencoder on the autoencoder views, the navigation policy on the
trajectories and the goal checker on the goal pairs, the last two with the goal views joined in
by the ``pano_goal_views`` processor step; each checkpoint reloads in a fresh process."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from helpers import manifest

from pano_dataset.format.card import train_episodes

RELOAD = """
import json, sys
import torch
import pano_policy  # registers the models and the goal-views step
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from pano_policy.policies.frames import DEPTH, GOAL_DEPTH, GOAL_RGB, RGB

kind, path, side = sys.argv[1], sys.argv[2], int(sys.argv[3])
if kind == "reward_model":
    from lerobot.configs.rewards import RewardModelConfig
    from lerobot.rewards.factory import get_reward_model_class
    cfg = RewardModelConfig.from_pretrained(path)
    model = get_reward_model_class(cfg.type).from_pretrained(path)
else:
    from lerobot.configs.policies import PreTrainedConfig
    cfg = PreTrainedConfig.from_pretrained(path)
    model = get_policy_class(cfg.type).from_pretrained(path)
pre, post = make_pre_post_processors(cfg, pretrained_path=path)
# run time: one frame and, for the goal-driven models, its goal's 8 views (no dataset needed)
obs = {RGB: torch.rand(1, 3, side, side), DEPTH: torch.rand(1, 1, side, side) * 5}
if cfg.type != "pano_autoencoder":
    obs |= {GOAL_RGB: torch.rand(1, 8, 3, side, side), GOAL_DEPTH: torch.rand(1, 8, 1, side, side)}
batch = pre(obs)
model.eval()
if cfg.type == "pano_nav":
    out = post(model.select_action(batch)).tolist()
elif cfg.type == "pano_goal_checker":
    out = model.compute_reward(batch).tolist()
else:
    out = list(model.encode(batch).shape)
steps = [type(s).__name__ for s in pre.steps]
goal = next((s for s in pre.steps if type(s).__name__ == "GoalViewsStep"), None)
print(json.dumps({"type": cfg.type, "steps": steps, "out": out,
                  "goal_index": None if goal is None else goal.goal_index.tolist(),
                  "untouched": bool(goal is None or torch.equal(batch[GOAL_RGB], obs[GOAL_RGB]))}))
"""


def _tool(name):
    return str(Path(sys.executable).with_name(name))


def _env():
    # one thread: a 2-step update of the tiny policy takes 0.02 s instead of 0.8 s on 2 cores
    return {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}


def _train(root, model: str, kind: str, out: Path, *extra: str
           ) -> tuple[subprocess.CompletedProcess, float]:
    """``lerobot-train`` of a pano model (``kind``: policy or reward_model) for 2 steps on the
    train split of a tiny root, as docs/models.md prints it."""
    m = manifest(root)
    res = m["config"]["resolution"]
    device = "--reward_model.device=cpu" if kind == "reward_model" else "--policy.device=cpu"
    cmd = [_tool("lerobot-train"), f"--{kind}.type={model}",
           f"--{kind}.discover_packages_path=pano_policy",
           f"--dataset.repo_id={m['repo_id']}", f"--dataset.root={root}",
           train_episodes(m["counts"]["train_episodes"]),
           f"--{kind}.encoder.resolution={res}", f"--{kind}.encoder.num_layers=5", device,
           "--steps=2", "--batch_size=4", "--num_workers=0", "--save_freq=2", "--log_freq=1",
           "--wandb.enable=false", f"--output_dir={out}", *extra]
    if kind == "policy":
        cmd.append("--policy.push_to_hub=false")
    start = time.perf_counter()
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=_env())
    return result, time.perf_counter() - start


def _reload(kind: str, folder: Path, side: int) -> dict:
    """The checkpoint loaded in a fresh process (model and processors), run on one frame."""
    result = subprocess.run([sys.executable, "-c", RELOAD, kind, str(folder), str(side)],
                            capture_output=True, text=True, timeout=300, env=_env())
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


# lerobot 0.6.1's loader gives depth in mm unless --dataset.depth_output_unit=m: the models
# read float depth in the unit the loader gives (encoder.depth_unit, adopted from the dataset)
@pytest.mark.parametrize("model, kind, data, unit", [
    # the autoencoder takes pano_nav's policy route (19 s): with -m slow
    pytest.param("pano_autoencoder", "policy", "autoencoder", "mm", marks=pytest.mark.slow),
    ("pano_nav", "policy", "trajectories", "m"),
    ("pano_goal_checker", "reward_model", "goal_pairs", "mm"),
])
def test_lerobot_train_trains_and_the_checkpoint_reloads(tiny_build, tmp_path, model, kind,
                                                         data, unit):
    root = tiny_build[data]
    m = manifest(root)
    out = tmp_path / model
    extra = ["--dataset.depth_output_unit=m"] if unit == "m" else []
    result, seconds = _train(root, model, kind, out, *extra)
    assert result.returncode == 0, result.stderr[-3000:]
    log = result.stdout + result.stderr
    assert "step:2" in log and "loss:" in log
    assert f"dataset.num_episodes={m['counts']['train_episodes']}" in log  # train split only
    folder = out / "checkpoints" / "last" / "pretrained_model"
    assert (folder / "model.safetensors").is_file()
    config = json.loads((folder / "config.json").read_text())
    assert config["type"] == model
    assert config["encoder"]["depth_unit"] == unit
    print(f"lerobot-train {model}: {seconds:.1f} s")

    side = m["config"]["resolution"]
    got = _reload(kind, folder, side)
    assert got["type"] == model
    assert got["steps"][:2] == ["RenameObservationsProcessorStep", "AddBatchDimensionProcessorStep"]
    if model == "pano_autoencoder":
        assert "GoalViewsStep" not in got["steps"]
        return
    # the goal table saved beside the weights: each episode's goal.index
    assert config["dataset_root"] == str(root)
    assert got["steps"][2] == "GoalViewsStep"
    from helpers import frames_table

    t = frames_table(root, ["episode_index", "goal.index"]).to_pandas()
    expected = t.groupby("episode_index")["goal.index"].first()
    assert got["goal_index"] == expected.tolist()
    assert got["untouched"]  # run time: the goal views given go through as they are
    if model == "pano_nav":
        assert len(got["out"]) == 1 and sorted(got["out"][0]) == [0, 0, 0, 1]
    else:
        assert len(got["out"]) == 1 and 0.0 <= got["out"][0] <= 1.0


def _stock(root, depth_unit="mm"):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(manifest(root)["repo_id"], root=root, depth_output_unit=depth_unit)


@pytest.mark.parametrize("depth_unit", ["m", "mm"])
def test_goal_views_step_adds_each_episodes_goal_panorama(tiny_build, depth_unit):
    from lerobot.processor import TransitionKey
    from lerobot.processor.converters import batch_to_transition
    from lerobot.utils.constants import OBS_PREFIX

    from pano_policy.policies.frames import DEPTH, GOAL_DEPTH, GOAL_RGB, RGB
    from pano_policy.policies.goal_views import GoalViewsStep

    # the stock loader's frames, depth in the unit the step is asked for
    trajectories = _stock(tiny_build["trajectories"], depth_unit)
    panoramas = _stock(tiny_build["panoramas"], depth_unit)
    step = GoalViewsStep.from_dataset(tiny_build["trajectories"], depth_unit=depth_unit)
    assert Path(step.panoramas_root) == tiny_build["panoramas"]
    episodes = [0, 3, 5, 7]  # train and test episodes, several goals
    firsts = [trajectories.meta.episodes["dataset_from_index"][e] for e in episodes]
    frames = [trajectories[i] for i in firsts]
    batch = {RGB: torch.stack([f[RGB] for f in frames]),
             DEPTH: torch.stack([f[DEPTH] for f in frames]),
             "episode_index": torch.tensor(episodes), "index": torch.tensor(firsts)}
    obs = step(batch_to_transition(batch))[TransitionKey.OBSERVATION]
    assert all(k.startswith(OBS_PREFIX) for k in obs)
    side = manifest(tiny_build["panoramas"])["config"]["resolution"]
    assert obs[GOAL_RGB].shape == (4, 8, 3, side, side) and obs[GOAL_RGB].dtype == torch.float32
    assert obs[GOAL_DEPTH].shape == (4, 8, 1, side, side)
    for b, frame in enumerate(frames):
        goal = int(frame["goal.index"])
        first = panoramas.meta.episodes["dataset_from_index"][goal]
        views = [panoramas[first + k] for k in range(8)]
        assert [int(v["view.index"]) for v in views] == list(range(8))
        torch.testing.assert_close(obs[GOAL_RGB][b], torch.stack([v[RGB] for v in views]),
                                   rtol=0, atol=0)
        torch.testing.assert_close(obs[GOAL_DEPTH][b], torch.stack([v[DEPTH] for v in views]),
                                   rtol=0, atol=0)
    # an observation that already holds goal views goes through untouched
    given = {**batch, GOAL_RGB: torch.zeros(4, 8, 3, side, side),
             GOAL_DEPTH: torch.zeros(4, 8, 1, side, side)}
    kept = step(batch_to_transition(given))[TransitionKey.OBSERVATION]
    assert kept[GOAL_RGB] is given[GOAL_RGB] and kept[GOAL_DEPTH] is given[GOAL_DEPTH]


def test_goal_views_state_round_trips_and_pairs_use_their_own_goals(tiny_build, tmp_path):
    from lerobot.processor import PolicyProcessorPipeline

    from pano_policy.policies.goal_views import GoalViewsStep, goal_table

    root = tiny_build["goal_pairs"]
    pairs = _stock(root)
    table = goal_table(root)
    for e in range(pairs.meta.total_episodes):
        first = pairs.meta.episodes["dataset_from_index"][e]
        assert int(table[e]) == int(pairs[first]["goal.index"])
    pipeline = PolicyProcessorPipeline(steps=[GoalViewsStep.from_dataset(root)], name="pre")
    pipeline.save_pretrained(tmp_path)
    assert list(tmp_path.glob("*pano_goal_views.safetensors"))
    loaded = PolicyProcessorPipeline.from_pretrained(tmp_path, config_filename="pre.json")
    (step,) = loaded.steps
    assert torch.equal(step.goal_index, table)
    assert step.panoramas_root == str(tiny_build["panoramas"])


@pytest.mark.parametrize("model", ["pano_nav", "pano_goal_checker"])
def test_autoencoder_path_starts_the_encoder_from_a_trained_autoencoder(tmp_path, model):
    import shutil

    from pano_dataset.hashing import files_sha256
    from pano_policy.policies.encoder import EncoderConfig
    from pano_policy.policies.pano_autoencoder import PanoAutoencoderConfig
    from pano_policy.policies.pano_autoencoder.modeling_pano_autoencoder import (
        PanoAutoencoderPolicy,
    )
    from pano_policy.policies.pano_goal_checker import PanoGoalCheckerConfig
    from pano_policy.policies.pano_goal_checker.modeling_pano_goal_checker import (
        PanoGoalCheckerRewardModel,
    )
    from pano_policy.policies.pano_nav import PanoNavConfig
    from pano_policy.policies.pano_nav.modeling_pano_nav import PanoNavPolicy

    def encoder():
        return EncoderConfig(resolution=32, num_layers=5)

    torch.manual_seed(0)
    autoencoder = PanoAutoencoderPolicy(PanoAutoencoderConfig(encoder=encoder(), device="cpu"))
    folder = tmp_path / "autoencoder"
    autoencoder.save_pretrained(folder)
    sha = files_sha256([folder / "config.json", folder / "model.safetensors"], folder)[0]
    cls, config = ((PanoNavPolicy, PanoNavConfig) if model == "pano_nav" else
                   (PanoGoalCheckerRewardModel, PanoGoalCheckerConfig))
    made = cls(config(encoder=encoder(), device="cpu", autoencoder_path=str(folder)))
    assert made.config.autoencoder_sha256 == sha
    for k, v in autoencoder.encoder.state_dict().items():
        assert torch.equal(made.encoder.state_dict()[k], v), k
    # a saved model holds its encoder: reloading it never reads the autoencoder folder
    made.save_pretrained(tmp_path / model)
    shutil.rmtree(folder)
    again = cls.from_pretrained(tmp_path / model)
    assert again.config.autoencoder_sha256 == sha
    for k, v in autoencoder.encoder.state_dict().items():
        assert torch.equal(again.encoder.state_dict()[k], v), k
    # an autoencoder of another shape is refused, naming the field
    other = PanoAutoencoderPolicy(PanoAutoencoderConfig(
        encoder=EncoderConfig(resolution=32, num_layers=4, compression=16), device="cpu"))
    other.save_pretrained(folder)
    with pytest.raises(ValueError, match="num_layers=4"):
        cls(config(encoder=encoder(), device="cpu", autoencoder_path=str(folder)))
