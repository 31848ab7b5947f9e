"""The one way pano writes a LeRobot dataset: lerobot's own ``LeRobotDataset.create``,
``add_frame``, ``save_episode`` and ``finalize``; then the ``splits`` (which lerobot resets)."""

from __future__ import annotations

import json
from pathlib import Path

from .features import FPS, features


class LeRobotWriter:
    """Writes episodes of one kind into a new root (which must not exist yet)."""

    def __init__(self, root: Path, repo_id: str, kind: str, resolution: int) -> None:
        import datasets
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        datasets.disable_progress_bars()  # a build shows one bar, its own
        self.root = Path(root)
        self._ds = LeRobotDataset.create(repo_id, fps=FPS, features=features(kind, resolution),
                                         root=self.root, use_videos=False)
        self.episodes = 0

    def add_episode(self, frames: list[dict]) -> None:
        for frame in frames:
            self._ds.add_frame(frame)
        self._ds.save_episode()
        self.episodes += 1

    def finalize(self, n_train: int) -> None:
        """Close the files and write the train/test split: episodes [0, n_train) train."""
        self._ds.finalize()
        path = self.root / "meta" / "info.json"
        info = json.loads(path.read_text())
        info["splits"] = {"train": f"0:{n_train}", "test": f"{n_train}:{self.episodes}"}
        path.write_text(json.dumps(info, indent=4))
