"""A dataset kind is one registered object: a toy kind, defined here and nowhere else, builds,
loads with the stock loader, verifies and gets its card, with no other module edited."""

from collections import Counter

import numpy as np
import pytest
from helpers import frames_table, manifest

from pano_dataset.build.config import BuildConfig, preset_values
from pano_dataset.build.jobs import Stills, stills_shard
from pano_dataset.build.kinds import KINDS, DatasetKind, KindEstimate, get_kind, register_kind
from pano_dataset.build.kinds.base import goal_row
from pano_dataset.build.run import build
from pano_dataset.build.shards import Shard
from pano_dataset.build.world import world
from pano_dataset.format.features import GOAL_INDEX, STATE, index_value, vector
from pano_dataset.read.verify import verify_root
from pano_dataset.scenes import load_scene

SIDE = "toy.side"


class GoalSides(DatasetKind):
    """Two views per goal: facing its view-0 heading, and facing away."""

    name = "goal_sides"
    version = "0.1.0"
    needs = ("panoramas",)
    summary = "Two views at each goal of the goal set, back to back."
    split = "by goal, the goal set's"
    meanings = {SIDE: "0 facing the panorama's view 0, 1 facing away"}

    def features(self, resolution):
        return {**super().features(resolution), GOAL_INDEX: vector("int64", ["goal_index"]),
                SIDE: vector("int64", ["side"])}

    def total(self, config):
        return 2 * config.goals

    def layout(self, config):
        goals = range(config.goals)
        return [Shard(self.name, 0, goals, goals, 0)]

    def write_shard(self, config, shard, staging):
        goals = world(config).goals
        episodes = [Stills([goals[g].pose, goals[g].pose.turned(np.pi)],
                           [{GOAL_INDEX: index_value(g), SIDE: index_value(s)} for s in (0, 1)],
                           {"index": str(g), "split": goals[g].split}) for g in shard.goals]
        return stills_shard(config, shard, staging, self.features(config.resolution), "sides",
                            episodes, [goal_row(goals[g], 2) for g in shard.goals], Counter())

    def estimate(self, config, ex):
        return KindEstimate(2 * config.goals, config.goals, 1)


@pytest.fixture
def toy_kind():
    register_kind(GoalSides)
    yield get_kind("goal_sides")
    del KINDS["goal_sides"]


def test_a_toy_kind_registers_builds_loads_and_verifies(tmp_path, toy_kind):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    config = BuildConfig(env="house2", scene_sha256=load_scene("house2").sha256,
                         kind="goal_sides", out=tmp_path, workers=2,
                         **preset_values("tiny", "house2"))
    results = build(config, log=lambda *_: None)
    assert [r.kind for r in results] == ["panoramas", "goal_sides"]  # with what it needs
    root = tmp_path / "house2-goal_sides"
    assert verify_root(root) == []
    m = manifest(root)
    assert m["kind"] == "goal_sides" and m["dataset_version"] == "0.1.0"
    assert m["counts"]["frames"] == 8 and m["counts"]["goals"] == 4
    assert m["panoramas"]["content_sha256"] == manifest(tmp_path / "house2-panoramas")[
        "content_sha256"]
    card = (root / "README.md").read_text()
    assert "Two views at each goal" in card and "0 facing the panorama's view 0" in card
    ds = LeRobotDataset("pano/house2-goal_sides", root=root)
    assert len(ds) == 8 and ds.num_episodes == 4
    # the frames are where the kind put them: the goal's pose, then turned half a turn
    goals = frames_table(tmp_path / "house2-panoramas", [STATE, GOAL_INDEX])
    view0 = {}
    for g, state in zip(goals[GOAL_INDEX].to_pylist(), goals[STATE].to_pylist(), strict=True):
        view0.setdefault(g, state)  # a goal's first frame is its view 0
    ours = frames_table(root, [STATE, GOAL_INDEX, SIDE])
    for state, g, side in zip(*(ours[c].to_pylist() for c in (STATE, GOAL_INDEX, SIDE)),
                              strict=True):
        x, y, yaw = view0[g]
        turn = np.angle(np.exp(1j * (state[2] - yaw)))
        assert np.allclose(state[:2], (x, y)) and np.isclose(abs(turn), np.pi * side,
                                                             atol=1e-5)
    # the same config again: up to date, nothing rebuilt
    assert {r.status for r in build(config, log=lambda *_: None)} == {"up to date"}


def test_registering_a_kind_twice_or_before_what_it_needs_is_refused(toy_kind):
    with pytest.raises(ValueError, match="registered twice"):
        register_kind(GoalSides)

    class Orphan(GoalSides):
        name = "orphan"
        needs = ("nothing_like_it",)

    with pytest.raises(ValueError, match="needs"):
        register_kind(Orphan)
    assert "orphan" not in KINDS
