"""``<env>-goal_pairs``: current views at or away from the goals, for the goal checker."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np

from ...errors import PanoError
from ...expert.feasibility import lacking_easy_negatives
from ...expert.pairs import PAIR_KINDS, PAIR_SAMPLING, sample_pairs
from ...format.features import (
    GOAL_INDEX,
    GOAL_POSE,
    PAIR_KIND,
    POSE_NAMES,
    REWARD,
    index_value,
    vector,
)
from ..config import BuildConfig
from ..jobs import Stills, stills_shard
from ..shards import EPISODES_PER_SHARD, Shard, episode_shards, share
from ..world import STREAM_PAIRS, seeded, world
from .base import (
    NATIVE_DEPTH,
    DatasetKind,
    KindEstimate,
    goal_row,
    register_kind,
    rejection_text,
)

FRAMES_PER_EPISODE = 100  # a goal's pairs are cut into episodes of at most this many frames


@register_kind
class GoalPairs(DatasetKind):
    name = "goal_pairs"
    version = "2.0.0"
    needs = ("panoramas",)
    changelog = {"2.0.0": f"{NATIVE_DEPTH}; next.reward (float32, 1.0 at the goal) replaces "
                          "label (int64), so lerobot's reward classifier trains on it",
                 "1.0.0": "first release"}
    summary = ("Current views for the goal checker, each paired with a goal of the goal set "
               "(its panorama: episode goal.index of the panoramas root): positives within "
               f"{PAIR_SAMPLING.positive_radius} m of the goal (any heading); negatives at least "
               f"{PAIR_SAMPLING.negative_min:g} m away, hard ones "
               f"{PAIR_SAMPLING.negative_min:g}-{PAIR_SAMPLING.hard_max:g} m away with the goal "
               "in plain sight and easy ones anywhere else.")
    split = ("by goal, the goal set's: pairs of test goals are test pairs (this replaces the "
             "paper's random 90/10)")

    def features(self, resolution: int) -> dict:
        return {**super().features(resolution), GOAL_INDEX: vector("int64", ["goal_index"]),
                GOAL_POSE: vector("float32", POSE_NAMES), REWARD: vector("float32", ["at_goal"]),
                PAIR_KIND: vector("int64", ["pair_kind"])}

    def content(self, config: BuildConfig) -> dict:
        return {"pairs": config.pairs,
                "sampling": {**PAIR_SAMPLING.to_dict(), "frames_per_episode": FRAMES_PER_EPISODE}}

    def validate(self, config: BuildConfig) -> None:
        if isinstance(config.pairs, bool) or not isinstance(config.pairs, int) or (
                config.pairs < config.goals):
            raise PanoError(f"--pairs must be an integer >= --goals ({config.goals}: every goal "
                            f"gets a positive and a negative), got {config.pairs!r}")

    def total(self, config: BuildConfig) -> int:
        return 2 * config.pairs

    def episodes(self, config: BuildConfig) -> list[tuple[int, int, int]]:
        """Each episode's (goal, first, stop) over its goal's ``2 n`` pairs, goals in order
        (train goals first)."""
        return [(g, a, min(a + FRAMES_PER_EPISODE, 2 * n))
                for g, n in enumerate(share(config.pairs, config.goals))
                for a in range(0, 2 * n, FRAMES_PER_EPISODE)]

    def layout(self, config: BuildConfig) -> list[Shard]:
        layout = self.episodes(config)
        return episode_shards(self.name, [b - a for _, a, b in layout], [g for g, _, _ in layout])

    def write_shard(self, config: BuildConfig, shard: Shard, staging: Path) -> dict:
        """Each of the shard's goals' pairs drawn from the goal's own generator (in every
        shard that holds some of them), cut into episodes by ``episodes``."""
        w = world(config)
        layout, per_goal = self.episodes(config), share(config.pairs, config.goals)
        rejections: Counter = Counter()
        drawn = {}
        for g in shard.goals:
            counted: Counter = Counter()
            drawn[g] = sample_pairs(w.navmap, w.goals[g].pose, per_goal[g],
                                    seeded(config, STREAM_PAIRS, g), counted)
            if any(layout[e][:2] == (g, 0) for e in shard.episodes):  # count a goal once
                rejections.update(counted)
        episodes, rows = [], []
        for e in shard.episodes:
            g, a, b = layout[e]
            goal, pairs = w.goals[g], drawn[g][a:b]
            kinds = Counter(p.kind for p in pairs)
            episodes.append(Stills(
                [p.pose for p in pairs],
                [{REWARD: np.array([p.label], np.float32), PAIR_KIND: index_value(p.kind),
                  GOAL_INDEX: index_value(g), GOAL_POSE: goal.pose.as_array()} for p in pairs],
                {"index": str(e), "goal_index": str(g), "split": goal.split}, goal=goal.pose,
                pairs=[{"label": p.label, "kind": PAIR_KINDS[p.kind], "goal_index": g}
                       for p in pairs]))
            rows.append({**goal_row(goal, b - a),
                         **{f"{name}s": kinds[k] for k, name in enumerate(PAIR_KINDS)}})
        return stills_shard(config, shard, staging, self.features(config.resolution), "pairs",
                            episodes, rows, rejections)

    def estimate(self, config: BuildConfig, ex) -> KindEstimate:
        n = len(self.episodes(config))
        return KindEstimate(2 * config.pairs, n, math.ceil(n / EPISODES_PER_SHARD))

    def room(self, config: BuildConfig, navmap, sample) -> str | None:
        return lacking_easy_negatives(navmap, sample, max(share(config.pairs, config.goals)),
                                      PAIR_SAMPLING)

    def counts(self, config: BuildConfig, rows: list[dict]) -> dict:
        return {f"{name}s": sum(r[f"{name}s"] for r in rows) for name in PAIR_KINDS}

    def count_lines(self, counts: dict) -> list[str]:
        return [f"| {name.replace('_', ' ')}s | {counts[f'{name}s']:,} |" for name in PAIR_KINDS]

    def summary_lines(self, counts: dict, rows: list[dict]) -> list[str]:
        return ["  " + ", ".join(f"{counts[f'{n}s']:,} {n.replace('_', ' ')}s"
                                 for n in PAIR_KINDS)
                + f"; candidates rejected: {rejection_text(counts)}"]
