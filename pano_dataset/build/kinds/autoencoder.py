"""``<env>-autoencoder``: RGBD views at random collision-free poses, for the autoencoder."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

from ...expert.goals import split_counts
from ..config import BuildConfig, check_count
from ..jobs import Stills, stills_shard
from ..shards import EPISODES_PER_SHARD, Shard, chunks, episode_shards
from ..world import STREAM_VIEWS, seeded, world
from .base import NATIVE_DEPTH, DatasetKind, KindEstimate, register_kind

VIEWS_PER_EPISODE = 100  # views are grouped into episodes of this many frames
TEST_FRACTION = 0.1  # the paper's 90/10 split of the views (here by episode: views are iid)


@register_kind
class Autoencoder(DatasetKind):
    name = "autoencoder"
    version = "2.0.0"
    changelog = {"2.0.0": NATIVE_DEPTH, "1.0.0": "first release"}
    uses_goals = False
    summary = ("RGBD views at random collision-free poses with uniform headings, in episodes "
               f"of {VIEWS_PER_EPISODE} views, for training the RGBD autoencoder (the paper: "
               "120K views per environment, 90/10 split).")
    split = "90/10 by episode of independent views (the paper's 90/10 by view)"

    def content(self, config: BuildConfig) -> dict:
        return {"views": config.views, "views_per_episode": VIEWS_PER_EPISODE}

    def validate(self, config: BuildConfig) -> None:
        check_count("views", config.views, 2 * VIEWS_PER_EPISODE,
                    f"two {VIEWS_PER_EPISODE}-view episodes: one train, one test")

    def total(self, config: BuildConfig) -> int:
        return config.views

    def episodes(self, config: BuildConfig) -> list[int]:
        """Frames of each episode: ``VIEWS_PER_EPISODE``, the last one fewer."""
        return [len(r) for r in chunks(config.views, VIEWS_PER_EPISODE)]

    def train_episodes(self, config: BuildConfig) -> int:
        """Train episodes: the first 90 %."""
        return split_counts(len(self.episodes(config)), TEST_FRACTION)[0]

    def layout(self, config: BuildConfig) -> list[Shard]:
        return episode_shards(self.name, self.episodes(config))

    def write_shard(self, config: BuildConfig, shard: Shard, staging: Path) -> dict:
        """Each episode's views at free poses with uniform headings, drawn from the
        episode's own generator."""
        navmap = world(config).navmap
        lengths, n_train = self.episodes(config), self.train_episodes(config)
        split = {e: "train" if e < n_train else "test" for e in shard.episodes}
        episodes = (Stills(poses, [{}] * len(poses), {"index": str(e), "split": split[e]})
                    for e in shard.episodes
                    for poses in [navmap.sample_poses(seeded(config, STREAM_VIEWS, e),
                                                      lengths[e])])
        rows = [{"split": split[e], "num_frames": lengths[e]} for e in shard.episodes]
        return stills_shard(config, shard, staging, self.features(config.resolution), "views",
                            episodes, rows, Counter())

    def estimate(self, config: BuildConfig, ex) -> KindEstimate:
        n = len(self.episodes(config))
        return KindEstimate(config.views, n, math.ceil(n / EPISODES_PER_SHARD))
