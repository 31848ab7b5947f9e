"""The autoencoder views and the goal pairs: geometry from the stored poses, splits, layout,
raw logs, and the stock loader."""

import json
from collections import Counter

import numpy as np
import pytest
from helpers import episodes, frames_table, manifest

from pano_dataset.build.config import BuildConfig
from pano_dataset.build.kinds import get_kind
from pano_dataset.build.shards import EPISODES_PER_SHARD
from pano_dataset.expert.pairs import (
    EASY_NEGATIVE,
    HARD_NEGATIVE,
    PAIR_KINDS,
    PAIR_SAMPLING,
    POSITIVE,
    sample_pairs,
)
from pano_dataset.sim.navmap import NavMap
from pano_dataset.sim.pose import Pose2D


def _column(table, name):
    """A column as (frames, width) float64 (lerobot stores shape-(1,) features as scalars)."""
    values = np.stack(table[name].to_numpy(zero_copy_only=False)).astype(np.float64)
    return values.reshape(len(values), -1)


@pytest.fixture(scope="module")
def pairs(tiny_build):
    cols = ["observation.state", "goal.pose", "goal.index", "next.reward", "pair.kind",
            "episode_index"]
    t = frames_table(tiny_build["goal_pairs"], cols)
    return {c: _column(t, c) for c in cols}


def test_pair_labels_hold_on_the_stored_poses(pairs, house2_map, house2_sim):
    d = np.hypot(*(pairs["observation.state"][:, :2] - pairs["goal.pose"][:, :2]).T)
    kind, label = pairs["pair.kind"][:, 0], pairs["next.reward"][:, 0]
    assert (label == (kind == POSITIVE)).all()
    assert (d[kind == POSITIVE] <= PAIR_SAMPLING.positive_radius).all()
    assert (d[kind != POSITIVE] >= PAIR_SAMPLING.negative_min).all()
    hard = kind == HARD_NEGATIVE
    assert (d[hard] <= PAIR_SAMPLING.hard_max).all()
    for (x, y, yaw), (gx, gy, _), k, dist in zip(pairs["observation.state"], pairs["goal.pose"],
                                                 kind, d, strict=True):
        in_sight = house2_map.in_view((x, y), (gx, gy))
        if k == HARD_NEGATIVE:
            assert in_sight
        if k == EASY_NEGATIVE:
            assert not (dist <= PAIR_SAMPLING.hard_max and in_sight)
        assert house2_map.is_free(x, y) and not house2_sim.collides(Pose2D(x, y, yaw))
    counts = Counter(kind)  # --pairs 16: 16 positives, 16 negatives, half of them hard
    assert counts[POSITIVE] == 16 and counts[HARD_NEGATIVE] + counts[EASY_NEGATIVE] == 16


def test_pairs_refer_to_their_goal_and_inherit_its_split(tiny_build, pairs):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    goals = episodes(tiny_build["panoramas"])
    rows = episodes(tiny_build["goal_pairs"])
    for e, g in zip(pairs["episode_index"][:, 0], pairs["goal.index"][:, 0], strict=True):
        assert rows["goal_index"][int(e)] == int(g)
    assert list(rows["split"]) == [goals["split"][g] for g in rows["goal_index"]]
    assert np.allclose(pairs["goal.pose"], goals[["goal_x", "goal_y", "goal_yaw"]].to_numpy()[
        pairs["goal.index"][:, 0].astype(int)], atol=1e-5)
    ds = LeRobotDataset("pano/house2-goal_pairs")
    train = range(*map(int, ds.meta.info.splits["train"].split(":")))
    test_goals = set(goals.index[goals["split"] == "test"])
    for e in range(ds.num_episodes):
        assert (e in train) == (int(rows["goal_index"][e]) not in test_goals)
    item = ds[0]
    assert tuple(item["observation.images.rgb"].shape) == (3, 32, 32)
    assert {"next.reward", "pair.kind", "goal.index", "goal.pose"} <= set(item)
    m = manifest(tiny_build["goal_pairs"])["counts"]
    assert m["positives"] == 16 and m["hard_negatives"] + m["easy_negatives"] == 16


def test_autoencoder_views_are_free_and_split_90_10(tiny_build, house2_map, house2_sim):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tiny_build["autoencoder"]
    t = frames_table(root, ["observation.state", "episode_index"])
    poses = _column(t, "observation.state")
    assert len(poses) == 200 and list(np.bincount(t["episode_index"].to_numpy())) == [100, 100]
    for x, y, yaw in poses:
        assert house2_map.is_free(x, y) and not house2_sim.collides(Pose2D(x, y, yaw))
    assert np.histogram(poses[:, 2], bins=4, range=(-np.pi, np.pi))[0].min() > 25  # headings
    ds = LeRobotDataset("pano/house2-autoencoder")
    assert ds.meta.info.splits == {"train": "0:1", "test": "1:2"}
    assert set(ds[0]) >= {"observation.images.rgb", "observation.images.depth",
                          "observation.state"}
    assert "action" not in ds[0]


def test_raw_logs_of_pairs_carry_the_labels(tiny_build, pairs):
    from mcap.reader import make_reader

    labels, frames = [], 0
    for path in sorted((tiny_build["goal_pairs"] / "raw").glob("pairs-*.mcap")):
        with open(path, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            labels += [json.loads(m.data) for _, _, m in
                       reader.iter_messages(topics=["/pair/label"])]
            counts = reader.get_summary().statistics.channel_message_counts
            topics = {c.id: c.topic for c in reader.get_summary().channels.values()}
        n = {topics[c]: k for c, k in counts.items()}["/camera/rgb"]
        assert n <= 1000
        frames += n
    assert frames == len(pairs["next.reward"])
    assert [lb["label"] for lb in labels] == pairs["next.reward"][:, 0].astype(int).tolist()
    assert [lb["goal_index"] for lb in labels] == pairs["goal.index"][:, 0].astype(int).tolist()
    assert [lb["kind"] for lb in labels] == [PAIR_KINDS[int(k)] for k in pairs["pair.kind"][:, 0]]


def test_layout_cuts_goals_into_episodes_and_shards_into_1000_frames():
    config = BuildConfig(env="house2", scene_sha256="x", goals=3, pairs=301, views=1050)
    pairs = get_kind("goal_pairs")
    layout = pairs.episodes(config)  # goals get 101, 100, 100 pairs per class
    assert [(g, a, b) for g, a, b in layout if g == 0] == [(0, 0, 100), (0, 100, 200),
                                                          (0, 200, 202)]
    assert sum(b - a for _, a, b in layout) == 2 * 301
    lengths = [b - a for _, a, b in layout]
    shards = pairs.layout(config)
    index = 0
    for s in shards:
        frames = sum(lengths[e] for e in s.episodes)
        assert frames <= 1000 and len(s.episodes) <= EPISODES_PER_SHARD
        assert s.first_index == index and set(s.goals) == {layout[e][0] for e in s.episodes}
        index += frames
    assert get_kind("autoencoder").episodes(config) == [100] * 10 + [50]


def test_hard_negatives_fall_back_to_easy_ones_and_are_counted(house2_map, monkeypatch):
    goal = house2_map.sample_poses(np.random.default_rng(1), 1)[0]
    rejections = Counter()
    monkeypatch.setattr(NavMap, "in_view", lambda self, a, b: False)
    out = sample_pairs(house2_map, goal, 10, np.random.default_rng(2), rejections)
    kinds = Counter(p.kind for p in out)
    assert kinds == {POSITIVE: 10, EASY_NEGATIVE: 10}
    assert rejections["hard_negative: replaced by an easy one"] == 5
    again = sample_pairs(house2_map, goal, 10, np.random.default_rng(2), Counter())
    assert again == out  # one generator, one result
