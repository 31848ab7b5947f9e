"""Today's LeRobot: depth as its native depth map read back as exact millimetres, stats as its
own ``compute_episode_stats`` makes them, goal pairs' ``next.reward``, versions, and the
numpy-enabled pybullet the setup builds."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from helpers import frames_table, manifest

from pano_dataset.cli import main
from pano_dataset.format.features import DEPTH, PAIR_KIND, REWARD, RGB, STATE, decode_depth
from pano_dataset.format.writer import episode_stats, lerobot_features


def test_pybullet_renders_into_numpy_arrays():
    import pybullet

    assert pybullet.isNumpyEnabled() == 1  # else 30-50 % slower renders (docs/stack-notes.md)


def test_depth_is_lerobots_native_depth_map_read_back_in_exact_millimetres(tiny_build):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tiny_build["trajectories"]
    info = json.loads((root / "meta" / "info.json").read_text())["features"][DEPTH]
    assert info["dtype"] == "image" and info["shape"] == [32, 32, 1]
    assert info["info"] == {"is_depth_map": True, "depth_unit": "mm"}
    stored = [decode_depth(b) for b in frames_table(root, [DEPTH])[DEPTH].combine_chunks()
              .field("bytes").to_pylist()]
    assert stored[0].dtype == np.uint16 and max(d.max() for d in stored) > 1000
    mm = LeRobotDataset("pano/house2-trajectories", root=root, depth_output_unit="mm")
    m = LeRobotDataset("pano/house2-trajectories", root=root, depth_output_unit="m")
    assert mm.meta.depth_keys == [DEPTH]
    for i in (0, 7, len(stored) - 1):
        assert mm[i][DEPTH].dtype == torch.float32 and mm[i][DEPTH].shape == (1, 32, 32)
        assert torch.equal(mm[i][DEPTH][0], torch.from_numpy(stored[i].astype(np.float32)))
        assert torch.allclose(m[i][DEPTH][0] * 1000, mm[i][DEPTH][0], atol=1e-3)
    # a history of rgb and depth, as a policy asks for it
    hist = LeRobotDataset("pano/house2-trajectories", root=root,
                          delta_timestamps={RGB: [-0.2, -0.1, 0.0], DEPTH: [-0.2, -0.1, 0.0]})
    item = hist[5]
    assert item[DEPTH].shape == (3, 1, 32, 32) and item[RGB].shape == (3, 3, 32, 32)
    assert torch.equal(item[DEPTH][2, 0], torch.from_numpy(stored[5].astype(np.float32)))


def _lerobot_stats(tmp_path, columns, features):
    """lerobot 0.6's own compute_episode_stats of the same frames: images through the files
    its writer would leave (PNG for RGB, TIFF for depth)."""
    from lerobot.datasets.compute_stats import compute_episode_stats
    from lerobot.datasets.image_writer import write_image

    data = {}
    for key, values in columns.items():
        if features[key]["dtype"] != "image":
            data[key] = values
            continue
        paths = []
        for k, img in enumerate(values):
            path = tmp_path / key / f"frame-{k:06d}.{'tiff' if key == DEPTH else 'png'}"
            path.parent.mkdir(parents=True, exist_ok=True)
            write_image(img[..., 0] if key == DEPTH else img, path)
            paths.append(str(path))
        data[key] = paths
    return compute_episode_stats(data, features)


def test_stats_are_lerobots_own(tiny_build, tmp_path):
    """Every stat of an episode's frames, RGB std and depth in mm included, as lerobot's own
    compute_episode_stats gives them; pano counts values and sums them exactly, lerobot's
    float32 sums drift a little."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tiny_build["trajectories"]
    ds = LeRobotDataset("pano/house2-trajectories", root=root)
    features = lerobot_features({k: v for k, v in ds.meta.features.items()
                                 if k not in ("timestamp", "frame_index", "episode_index",
                                              "index", "task_index")})
    path = sorted((root / "data").rglob("*.parquet"))[0]
    t = pq.read_table(path).slice(0, ds.meta.episodes["length"][0])
    import cv2

    columns = {
        RGB: np.stack([cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
                       for b in t[RGB].combine_chunks().field("bytes").to_pylist()]),
        DEPTH: np.stack([decode_depth(b)[..., None]
                         for b in t[DEPTH].combine_chunks().field("bytes").to_pylist()]),
        STATE: np.stack(t[STATE].to_numpy(zero_copy_only=False)).astype(np.float32),
    }
    feats = {k: features[k] for k in columns}
    ours, theirs = episode_stats(columns, feats), _lerobot_stats(tmp_path, columns, feats)
    for key in columns:
        assert ours[key].keys() == theirs[key].keys(), key
        for stat in theirs[key]:
            # lerobot sums float32 pixels row by row (numpy's axis-0 mean over ~100K pixels),
            # which drifts by up to ~1e-3 of a std; pano's sums are exact (checked below)
            np.testing.assert_allclose(ours[key][stat], theirs[key][stat], rtol=5e-3,
                                       atol=1e-6, err_msg=f"{key} {stat}")
    from lerobot.datasets.compute_stats import auto_downsample_height_width, sample_indices

    for key, scale in ((RGB, 255.0), (DEPTH, 1.0)):
        picks = sample_indices(len(columns[key]))
        px = np.concatenate([auto_downsample_height_width(columns[key][k].transpose(2, 0, 1))
                             .reshape(columns[key].shape[-1], -1) for k in picks], axis=1)
        exact = px.astype(np.float64) / scale
        np.testing.assert_allclose(ours[key]["mean"].ravel(), exact.mean(axis=1), rtol=1e-6)
        np.testing.assert_allclose(ours[key]["std"].ravel(), exact.std(axis=1), rtol=1e-5)
    assert 0.05 < float(np.min(ours[RGB]["std"])) < 0.5  # per-channel std of [0, 1] pixels
    assert float(ours[DEPTH]["mean"].ravel()[0]) > 300  # millimetres, not divided by 255
    stats = ds.meta.stats  # what the loader gives a policy's normaliser
    assert float(np.asarray(stats[DEPTH]["std"]).ravel()[0]) > 100
    assert 0.05 < float(np.min(np.asarray(stats[RGB]["std"]))) < 0.5


def test_goal_pairs_carry_next_reward_for_lerobots_reward_classifier(tiny_build):
    t = frames_table(tiny_build["goal_pairs"], [REWARD, PAIR_KIND])
    reward = np.asarray(t[REWARD].to_pylist(), np.float32).ravel()
    kind = np.asarray(t[PAIR_KIND].to_pylist()).ravel()
    assert set(np.unique(reward)) == {0.0, 1.0}
    np.testing.assert_array_equal(reward, (kind == 0).astype(np.float32))
    assert "label" not in pq.read_schema(sorted((tiny_build["goal_pairs"] / "data")
                                                .rglob("*.parquet"))[0]).names


def test_a_root_of_the_previous_version_is_refused_then_rebuilt(tmp_path, capsys):
    args = ["build", "--env", "house2", "--preset", "tiny", "--kind", "autoencoder",
            "--out", str(tmp_path), "--workers", "1"]
    assert main(args) == 0
    root = tmp_path / "house2-autoencoder"
    path = root / "pano" / "manifest.json"
    old = {**manifest(root), "dataset_version": "1.0.0", "config_sha256": "of-an-older-pano"}
    path.write_text(json.dumps(old))
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds autoencoder version 1.0.0; this pano writes 2.0.0" in err[0]
    assert "--overwrite" in err[0] and manifest(root)["dataset_version"] == "1.0.0"
    assert main([*args, "--overwrite"]) == 0
    assert manifest(root)["dataset_version"] == "2.0.0"
    assert "2.0.0" in (root / "README.md").read_text()


@pytest.mark.parametrize("kind", ["panoramas", "trajectories", "autoencoder", "goal_pairs"])
def test_every_kind_is_version_2_with_its_changelog_in_the_card(tiny_build, kind):
    m = manifest(tiny_build[kind])
    assert m["dataset_version"] == "2.0.0"
    card = (tiny_build[kind] / "README.md").read_text()
    assert "| changes in 2.0.0 | depth is LeRobot's native depth map" in card
