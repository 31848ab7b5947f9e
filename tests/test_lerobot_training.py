"""An off-the-shelf LeRobot policy trains on a pano dataset as it is (lerobot-train, ACT)."""

import os
import subprocess
import sys
from pathlib import Path


def test_stock_act_trains_on_the_trajectories(tiny_build, tmp_path):
    root = tiny_build["trajectories"]
    train = Path(sys.executable).with_name("lerobot-train")
    out = tmp_path / "act"
    cmd = [str(train), "--dataset.repo_id=pano/house2-trajectories", f"--dataset.root={root}",
           "--dataset.use_imagenet_stats=false", "--policy.type=act", "--policy.device=cpu",
           "--policy.push_to_hub=false", "--policy.pretrained_backbone_weights=null",
           "--policy.chunk_size=10", "--policy.n_action_steps=10", "--steps=3",
           "--batch_size=4", "--num_workers=0", "--eval_freq=0", "--log_freq=1",
           "--save_freq=3", f"--output_dir={out}", "--wandb.enable=false"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600,
                            env={**os.environ, "HF_HUB_OFFLINE": "1"})
    assert result.returncode == 0, result.stderr[-3000:]
    assert list(out.rglob("model.safetensors")), "no checkpoint written"
    assert "loss" in result.stdout + result.stderr
