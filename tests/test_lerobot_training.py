"""The recipes each dataset card prints work as printed: stock ACT trains on the trajectories
through ``lerobot-train`` (train split, RGB and pose), and ``lerobot-dataset-viz`` shows an
episode with its depth map."""

import os
import subprocess
import sys
from pathlib import Path

from helpers import manifest

from pano_dataset.format.card import act_args, viz_args


def _tool(name):
    return str(Path(sys.executable).with_name(name))


def test_the_cards_act_recipe_trains(tiny_build, tmp_path):
    root = tiny_build["trajectories"]
    m = manifest(root)
    out = tmp_path / "act"
    cmd = [_tool("lerobot-train"), *act_args(m, str(root)), "--policy.device=cpu",
           "--policy.chunk_size=10", "--policy.n_action_steps=10", "--steps=2",
           "--batch_size=4", "--num_workers=0", "--log_freq=1", "--save_freq=2",
           f"--output_dir={out}", "--wandb.enable=false"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600,
                            env={**os.environ, "HF_HUB_OFFLINE": "1"})
    assert result.returncode == 0, result.stderr[-3000:]
    assert list(out.rglob("model.safetensors")), "no checkpoint written"
    log = result.stdout + result.stderr
    assert "step:2" in log and "loss:" in log
    n_train = m["counts"]["train_episodes"]
    assert f"dataset.num_episodes={n_train}" in log  # the train split only


def test_the_cards_viz_recipe_shows_rgb_and_depth(tiny_build, tmp_path):
    root = tiny_build["trajectories"]
    cmd = [_tool("lerobot-dataset-viz"), *viz_args(manifest(root), str(root)), "--save=1",
           f"--output-dir={tmp_path}", "--num-workers=0"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600,
                            env={**os.environ, "HF_HUB_OFFLINE": "1"})
    assert result.returncode == 0, result.stderr[-3000:]
    (rrd,) = tmp_path.glob("*.rrd")
    data = rrd.read_bytes()
    # the depth map is logged as rerun's DepthImage (with its metres), beside the RGB camera
    assert b"observation.images.depth" in data and b"DepthImage" in data
    assert b"observation.images.rgb" in data
