"""show PATH: what the selection step picks, checked against the built files, and the drawing
step on hand-made selection data."""

import json
import math

import cv2
import numpy as np
import pytest
from helpers import episodes, frames_table, manifest

from pano_dataset.format.features import PAIR_KINDS, decode_depth
from pano_dataset.read.show import draw, select


def _column(table, name):
    values = np.stack(table[name].to_numpy(zero_copy_only=False)).astype(np.float64)
    return values.reshape(len(values), -1)


def _rgb(table):
    return [cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
            for b in table["observation.images.rgb"].combine_chunks().field("bytes").to_pylist()]


def _angle(a):
    """Angles wrapped to (-pi, pi]."""
    return np.angle(np.exp(1j * np.asarray(a)))


@pytest.fixture(scope="module")
def selection(tiny_build):
    envs = select.environments(tiny_build["trajectories"].parent)
    assert list(envs) == ["house2"] and envs["house2"] == {k: tiny_build[k] for k in envs["house2"]}
    assert set(envs["house2"]) == set(tiny_build)
    return select.select("house2", envs["house2"])


def test_trajectories_are_the_stored_poses_with_their_split(tiny_build, selection):
    root = tiny_build["trajectories"]
    t = frames_table(root, ["observation.state", "episode_index", "frame_index"])
    state, ep, fr = (_column(t, "observation.state"), _column(t, "episode_index")[:, 0],
                     _column(t, "frame_index")[:, 0])
    rows = episodes(root).set_index("episode_index")
    tr = selection.trajectories
    assert tr.episodes.tolist() == sorted(rows.index) == sorted(set(ep.astype(int)))
    for e, poses, split, err in zip(tr.episodes, tr.poses, tr.splits, tr.end_errors,
                                    strict=True):
        mine = ep == e
        np.testing.assert_array_equal(poses, state[mine][np.argsort(fr[mine])])
        assert split == rows["split"][e] and err == pytest.approx(rows["end_error"][e])
    # the split agrees with LeRobot's meta/info.json ranges and the manifest's counts
    ranges = json.loads((root / "meta" / "info.json").read_text())["splits"]
    for name, span in ranges.items():
        lo, hi = map(int, span.split(":"))
        assert [s for e, s in zip(tr.episodes, tr.splits, strict=True) if lo <= e < hi] \
            == [name] * (hi - lo)
    counts = manifest(root)["counts"]
    assert tr.splits.count("train") == counts["train_episodes"] > 0
    assert tr.splits.count("test") == counts["test_episodes"] > 0


def test_goals_and_map_points_are_the_stored_ones(tiny_build, selection):
    rows = episodes(tiny_build["panoramas"])
    g = selection.goals
    assert g.index.tolist() == rows["goal_index"].tolist()
    np.testing.assert_allclose(g.xy, rows[["goal_x", "goal_y"]].to_numpy())
    assert g.splits == rows["split"].tolist()
    ae = frames_table(tiny_build["autoencoder"], ["observation.state"])
    np.testing.assert_array_equal(selection.autoencoder, _column(ae, "observation.state"))
    gp = frames_table(tiny_build["goal_pairs"], ["observation.state", "pair.kind"])
    np.testing.assert_array_equal(selection.pair_views.poses, _column(gp, "observation.state"))
    assert selection.pair_views.kinds.tolist() == _column(gp, "pair.kind")[:, 0].tolist()
    assert selection.navmap.free.any() and not selection.navmap.free.all()


def test_panoramas_are_the_first_goals_in_view_order_45_degrees_apart(tiny_build, selection):
    root = tiny_build["panoramas"]
    rows = episodes(root)
    first = [e for s in ("train", "test") for e in rows["episode_index"][rows["split"] == s][:3]]
    assert [p.goal for p in selection.panoramas] == first
    t = frames_table(root, ["observation.images.rgb", "observation.state", "episode_index",
                            "view.index"])
    ep, view = _column(t, "episode_index")[:, 0], _column(t, "view.index")[:, 0]
    yaw, images = _column(t, "observation.state")[:, 2], _rgb(t)
    for p in selection.panoramas:
        assert p.split == rows.set_index("episode_index")["split"][p.goal]
        assert p.views.tolist() == list(range(8))
        np.testing.assert_allclose(_angle(np.diff(p.headings)), math.pi / 4, atol=1e-5)
        for v in range(8):
            (k,) = np.flatnonzero((ep == p.goal) & (view == v))
            assert p.headings[v] == pytest.approx(yaw[k])
            np.testing.assert_array_equal(p.images[v], images[k])


def test_pairs_show_the_goal_view_nearest_in_heading(tiny_build, selection):
    t = frames_table(tiny_build["goal_pairs"], ["observation.images.rgb", "observation.state",
                                                "goal.index", "next.reward", "pair.kind",
                                                "episode_index", "frame_index"])
    key = list(zip(_column(t, "episode_index")[:, 0].astype(int),
                   _column(t, "frame_index")[:, 0].astype(int), strict=True))
    state, goal, label, kind = (_column(t, c) for c in ("observation.state", "goal.index",
                                                         "next.reward", "pair.kind"))
    images = _rgb(t)
    p = frames_table(tiny_build["panoramas"], ["observation.images.rgb", "observation.state",
                                               "episode_index", "view.index"])
    p_ep, p_view = _column(p, "episode_index")[:, 0], _column(p, "view.index")[:, 0]
    p_state, p_images = _column(p, "observation.state"), _rgb(p)
    picked = [(q.episode, q.frame) for q in selection.pairs]
    for k in range(len(PAIR_KINDS)):  # the first 4 of each kind, in file order
        assert [c for c in picked if kind[key.index(c), 0] == k] == \
            [c for i, c in enumerate(key) if kind[i, 0] == k][:4]
    for q in selection.pairs:
        i = key.index((q.episode, q.frame))
        assert q.kind == PAIR_KINDS[int(kind[i, 0])] and q.label == label[i, 0]
        assert q.goal == goal[i, 0]
        np.testing.assert_array_equal(q.pose, state[i])
        np.testing.assert_array_equal(q.image, images[i])
        views = np.flatnonzero(p_ep == q.goal)
        nearest = views[np.argmin(np.abs(_angle(p_state[views, 2] - state[i, 2])))]
        assert q.goal_view == p_view[nearest]
        np.testing.assert_array_equal(q.goal_image, p_images[nearest])
        assert q.distance == pytest.approx(math.dist(state[i, :2], p_state[nearest, :2]),
                                           abs=1e-5)
    assert len({q.goal_view for q in selection.pairs}) > 2  # not one view for every pair
    assert {q.label for q in selection.pairs} == {0, 1}


def test_autoencoder_views_are_frames_of_the_root(tiny_build, selection):
    t = frames_table(tiny_build["autoencoder"], ["observation.images.rgb",
                                                 "observation.images.depth",
                                                 "observation.state", "episode_index",
                                                 "frame_index"])
    key = list(zip(_column(t, "episode_index")[:, 0].astype(int),
                   _column(t, "frame_index")[:, 0].astype(int), strict=True))
    state, images = _column(t, "observation.state"), _rgb(t)
    v = selection.views
    assert list(zip(v.episodes.tolist(), v.frames.tolist(), strict=True)) == \
        [(0, f) for f in range(12)]
    for n, (e, f) in enumerate(zip(v.episodes, v.frames, strict=True)):
        i = key.index((e, f))
        np.testing.assert_array_equal(v.poses[n], state[i])
        np.testing.assert_array_equal(v.images[n], images[i])
        depth = decode_depth(t["observation.images.depth"][i].as_py()["bytes"])
        np.testing.assert_array_equal(v.depth[n], depth)


def test_rejections_are_the_manifests(tiny_build, selection):
    expected = {k: manifest(r)["counts"]["rejections"] for k, r in tiny_build.items()
                if manifest(r)["counts"]["rejections"]}
    assert selection.rejections == expected and "goal_pairs" in expected
    assert [row["kind"] for row in selection.info] == sorted(tiny_build)


def _hand_made(full: bool = True) -> select.Selection:
    """A 2-room map, two trajectories and, when ``full``, a panorama, pairs and views whose
    images are one colour each (magenta current views, cyan goal views)."""
    free = np.zeros((20, 30), bool)
    free[2:18, 2:28] = True
    magenta, cyan = np.full((8, 8, 3), (255, 0, 255), np.uint8), np.full((8, 8, 3), (0, 255, 255),
                                                                         np.uint8)
    headings = _angle(0.3 + np.arange(8) * math.pi / 4)
    info = {"root": "/x/demo-goal_pairs", "kind": "goal_pairs", "dataset_version": "1",
            "episodes": 2, "splits": {"train": "0:1", "test": "1:2"}, "frames": 6,
            "resolution": 8, "raw_logs": 0, "size_bytes": 2048, "config_sha256": "abcdef012345ff"}
    poses = [np.array([[0.5, 0.5, 0.0], [1.0, 0.5, 0.0], [1.0, 1.0, 1.57]]),
             np.array([[2.0, 1.0, 0.0], [2.5, 1.5, 0.0]])]
    sel = select.Selection(
        env="demo", navmap=select.NavPicture(free, (0.0, 3.0, 0.0, 2.0)),
        goals=select.Goals(np.array([0, 1]), np.array([[1.0, 1.0], [2.5, 1.5]]),
                           ["train", "test"]),
        trajectories=select.Trajectories(np.array([0, 1]), ["train", "test"], poses,
                                         np.array([0.03, 0.05])),
        autoencoder=None, pair_views=None, panoramas=None, pairs=None, views=None,
        rejections={}, info=[info])
    if full:
        sel.autoencoder = np.array([[0.5, 1.5, 0.0], [2.5, 0.5, 1.0]])
        sel.pair_views = select.PairViews(np.array([[1.0, 1.0, 0.0], [2.0, 0.5, 0.0]]),
                                          np.array([0, 2]))
        sel.panoramas = [select.Panorama(0, "train", np.arange(8), headings,
                                         np.stack([cyan] * 8))]
        sel.pairs = [select.Pair(0, k, name, int(k == 0), np.array([1.0, 1.0, 0.3]), 0.05 + k,
                                 0, 0, magenta, cyan if k else None)
                     for k, name in enumerate(PAIR_KINDS)]
        sel.views = select.Views(np.zeros(3, int), np.arange(3), np.zeros((3, 3)),
                                 np.stack([magenta] * 3), np.full((3, 8, 8), 1500, np.uint16))
        sel.rejections = {"goal_pairs": {"hard_negative: not free": 25, "too near": 1}}
    return sel


def _pixels(path, rgb):
    """How many pixels of the PNG at ``path`` are exactly ``rgb``."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)[..., ::-1]
    return int((image == np.array(rgb, np.uint8)).all(axis=-1).sum())


def test_draw_writes_every_picture_from_plain_data(tmp_path):
    written = draw.draw(_hand_made(), tmp_path / "out")
    assert [p.name for p in written] == ["demo-map.png", "demo-panoramas.png", "demo-pairs.png",
                                         "demo-autoencoder.png", "demo-statistics.png",
                                         "demo-summary.md"]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(p.name for p in written)
    assert _pixels(written[0], draw.FREE) > 1000 and _pixels(written[0], draw.BLOCKED) > 100
    assert _pixels(written[1], (0, 255, 255)) > 8 * 1000  # 8 goal views
    assert _pixels(written[2], (255, 0, 255)) > 3 * 1000  # 3 current views
    assert _pixels(written[2], (0, 255, 255)) > 2 * 1000  # 2 goal views (one missing)
    assert _pixels(written[3], (255, 0, 255)) > 3 * 1000
    summary = written[-1].read_text().splitlines()
    assert summary[0] == "# demo"
    assert "| demo-goal_pairs | goal_pairs | 1 | 2 | 1 / 1 | 6 | 8² | 0 | 2.0 KB | abcdef012345 |" \
        in summary
    at = summary.index("## goal_pairs: rejected candidates")
    assert summary[at + 4:at + 6] == ["| hard_negative: not free | 25 |", "| too near | 1 |"]


def test_draw_leaves_out_the_pictures_of_kinds_not_built(tmp_path):
    written = draw.draw(_hand_made(full=False), tmp_path)
    assert [p.name for p in written] == ["demo-map.png", "demo-statistics.png", "demo-summary.md"]
    assert "rejected candidates" not in written[-1].read_text()
    assert _pixels(written[0], draw.FREE) > 1000
