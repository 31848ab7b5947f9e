"""``<env>-panoramas``: the goal set, one episode per goal of its panorama's views."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from ...format.features import GOAL_INDEX, VIEW_INDEX, index_value, vector
from ...sim.simulator import PANORAMA_VIEWS, panorama_poses
from ..config import BuildConfig
from ..jobs import Stills, stills_shard
from ..shards import Shard, chunks
from ..world import world
from .base import NATIVE_DEPTH, PANO_1_1, DatasetKind, KindEstimate, goal_row, register_kind

GOALS_PER_SHARD = 125  # 1000 frames: one data file and one raw log file per shard


@register_kind
class Panoramas(DatasetKind):
    name = "panoramas"
    version = "2.0.0"
    changelog = {"2.0.0": NATIVE_DEPTH, "1.1.0": PANO_1_1, "1.0.0": "first release"}
    progress = "episodes"
    summary = (f"The goal set: one episode per goal, {PANORAMA_VIEWS} RGBD views at the goal "
               f"location (view 0 at a random heading, then +{360 // PANORAMA_VIEWS} deg each). "
               "Episode index = goal index; the other kinds of this environment refer to goals "
               "by it.")
    split = "by goal, 80/20 (the paper's): train goals first"

    def features(self, resolution: int) -> dict:
        return {**super().features(resolution), GOAL_INDEX: vector("int64", ["goal_index"]),
                VIEW_INDEX: vector("int64", ["view_index"])}

    def total(self, config: BuildConfig) -> int:
        return config.goals

    def layout(self, config: BuildConfig) -> list[Shard]:
        """``GOALS_PER_SHARD`` goals a shard; their frame offsets are known up front."""
        return [Shard(self.name, n, r, r, PANORAMA_VIEWS * r.start)
                for n, r in enumerate(chunks(config.goals, GOALS_PER_SHARD))]

    def write_shard(self, config: BuildConfig, shard: Shard, staging: Path) -> dict:
        """The panoramas of a shard's goals, view 0 at the goal's heading."""
        goals = world(config).goals
        episodes = (Stills(panorama_poses(goals[g].pose),
                           [{GOAL_INDEX: index_value(g), VIEW_INDEX: index_value(v)}
                            for v in range(PANORAMA_VIEWS)],
                           {"index": str(g), "goal_index": str(g), "split": goals[g].split},
                           goal=goals[g].pose) for g in shard.goals)
        rows = [goal_row(goals[g], PANORAMA_VIEWS) for g in shard.goals]
        return stills_shard(config, shard, staging, self.features(config.resolution),
                            self.name, episodes, rows, Counter())

    def estimate(self, config: BuildConfig, ex) -> KindEstimate:
        return KindEstimate(PANORAMA_VIEWS * config.goals, config.goals,
                            len(chunks(config.goals, GOALS_PER_SHARD)))
