"""Worked example: record a short drive as a raw log, then convert it into a dataset.

    python pipelines/record_drive.py --out /tmp/drive

Drives the robot in house2 (forward until blocked, then turn left, 60 actions), logging every
frame with the topics and metadata of docs/raw-logs.md, exactly as a real robot's recorder
would, then runs ``pano-dataset convert`` on the folder and loads the result with the stock
``LeRobotDataset``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pano_dataset.format.features import FRAME_NS
from pano_dataset.format.rawlog import RawLogWriter
from pano_dataset.read.convert import convert
from pano_dataset.scenes import load_scene
from pano_dataset.sim.actions import ACTION_NAMES, Action
from pano_dataset.sim.navmap import NavMap
from pano_dataset.sim.simulator import Simulator


def record(out: Path, steps: int = 60, resolution: int = 64) -> Path:
    scene = load_scene("house2")
    navmap = NavMap.from_scene(scene)
    start, goal = navmap.sample_poses(np.random.default_rng(7), 2)
    path = out / "raw" / "episode-000000.mcap"
    meta = {"pano": {"env": "house2-drive", "resolution": str(resolution)},
            "episode": {"index": "0", "goal_index": "-1", "split": "train"}}
    with Simulator(scene, resolution=resolution) as sim, \
            RawLogWriter(path, meta, resolution) as log:
        log.write_map(0, navmap.blocked, navmap.origin, navmap.resolution)
        sim.reset(start)
        for k in range(steps):
            action = Action.STOP if k == steps - 1 else Action.FORWARD
            if action == Action.FORWARD and sim.collides(sim.pose.forward(0.15)):
                action = Action.LEFT
            frame = sim.render()
            log.write_frame(k * FRAME_NS, sim.pose, frame.rgb, frame.depth,
                            ACTION_NAMES[int(action)], goal)
            sim.step(action)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    path = record(args.out)
    print(f"recorded {path}")
    root = convert(path.parent, args.out / "dataset")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("pano/house2-drive-trajectories", root=root)
    print(f"loaded {ds.num_episodes} episode, {ds.num_frames} frames, "
          f"features {sorted(ds.features)}")


if __name__ == "__main__":
    main()
