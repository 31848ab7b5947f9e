"""pano's own v3.0 writer against lerobot's: the stock loader must see the same dataset."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from pano_dataset.build.kinds import get_kind
from pano_dataset.build.kinds.trajectories import trajectory_frame
from pano_dataset.format.features import GOAL_INDEX, RGB, VIEW_INDEX, frame
from pano_dataset.format.writer import DataFile, write_dataset, write_meta
from pano_dataset.sim.pose import Pose2D

RES = 32
FEATURES = get_kind("trajectories").features(RES)


def _episodes(kind: str, lengths: list[int], res: int = RES) -> list[list[dict]]:
    """Textured-looking random frames (smooth gradients plus noise: PNG has work to do)."""
    rng = np.random.default_rng(7)
    yy, xx = np.mgrid[0:res, 0:res]
    out = []
    for e, n in enumerate(lengths):
        frames = []
        for k in range(n):
            base = (xx * (3 + e) + yy * (2 + k)) % 256
            rgb = np.stack([base, 255 - base, (base * 7) % 256], -1).astype(np.uint8)
            rgb = np.clip(rgb + rng.integers(0, 12, rgb.shape), 0, 255).astype(np.uint8)
            depth = rng.integers(0, 9000, (res, res), dtype=np.uint16)
            pose = Pose2D(float(rng.uniform(-3, 3)), float(rng.uniform(-3, 3)),
                          float(rng.uniform(-3, 3)))
            if kind == "trajectories":
                frames.append(trajectory_frame(rgb, depth, pose, int(rng.integers(4)), e,
                                               Pose2D(1.0, 2.0, 0.5)))
            else:
                frames.append(frame(rgb, depth, pose, **{GOAL_INDEX: np.array([e]),
                                                         VIEW_INDEX: np.array([k])}))
        out.append(frames)
    return out


def _stock(root, repo_id, kind, episodes, n_train, res):
    """The same frames through lerobot's own writer."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset.create(repo_id, fps=10, features=get_kind(kind).features(res), root=root,
                               use_videos=False)
    for frames in episodes:
        for f in frames:
            ds.add_frame(dict(f))
        ds.save_episode()
    ds.finalize()
    info_path = root / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info["splits"] = {"train": f"0:{n_train}", "test": f"{n_train}:{len(episodes)}"}
    info_path.write_text(json.dumps(info, indent=4))


def _assert_same_stats(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert a[key].keys() == b[key].keys(), key
        for stat in a[key]:
            # pano counts pixel values and sums them exactly; lerobot 0.6 accumulates float32
            # pixels row by row (numpy's axis-0 mean), which drifts by up to ~1e-3 of a std
            # over the ~100K pixels of an episode's sampled images (test_lerobot06.py checks
            # pano's against exact float64 sums)
            np.testing.assert_allclose(np.asarray(a[key][stat]), np.asarray(b[key][stat]),
                                       rtol=5e-3, atol=0, err_msg=f"{key}/{stat}")


@pytest.mark.parametrize("kind,lengths,res", [
    ("trajectories", [5, 17, 2, 9, 130], RES),  # 130 frames: lerobot samples 100 for stats
    ("panoramas", [8, 8, 8], RES),
    ("trajectories", [3, 4], 320),  # >= 300 px: lerobot downsamples images for their stats
])
def test_stock_loader_sees_the_same_dataset_as_from_lerobots_writer(tmp_path, kind, lengths,
                                                                      res):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    episodes = _episodes(kind, lengths, res)
    n_train = len(lengths) - 1
    _stock(tmp_path / "stock", "t/stock", kind, episodes, n_train, res)
    write_dataset(tmp_path / "pano", "t/pano", get_kind(kind).features(res), iter(episodes),
                  n_train)
    stock = LeRobotDataset("t/stock", root=tmp_path / "stock")
    ours = LeRobotDataset("t/pano", root=tmp_path / "pano")

    info_s = json.loads((tmp_path / "stock/meta/info.json").read_text())
    info_o = json.loads((tmp_path / "pano/meta/info.json").read_text())
    assert info_o == info_s
    assert ours.features == stock.features
    _assert_same_stats(ours.meta.stats, stock.meta.stats)
    assert len(ours) == len(stock) == sum(lengths)
    assert ours.num_episodes == stock.num_episodes
    for k in range(len(stock)):
        a, b = ours[k], stock[k]
        assert a.keys() == b.keys()
        for key in a:
            if isinstance(a[key], torch.Tensor):
                assert a[key].dtype == b[key].dtype, key
                assert torch.equal(a[key], b[key]), (k, key)
            else:
                assert a[key] == b[key], (k, key)

    # the episodes table: every column exactly, but the float stats of images (see above)
    ep_s = pq.read_table(tmp_path / "stock/meta/episodes/chunk-000/file-000.parquet")
    ep_o = pq.read_table(tmp_path / "pano/meta/episodes/chunk-000/file-000.parquet")
    assert ep_o.schema.names == ep_s.schema.names
    assert ep_o.schema.equals(ep_s.schema, check_metadata=False)
    images = tuple(f"stats/{k}/" for k, ft in ours.features.items() if ft["dtype"] == "image")
    for name in ep_s.schema.names:
        if name.startswith(images) and not name.endswith("/count"):
            np.testing.assert_allclose(np.array(ep_o[name].to_pylist()),
                                       np.array(ep_s[name].to_pylist()), rtol=5e-3, err_msg=name)
        else:
            assert ep_o[name].to_pylist() == ep_s[name].to_pylist(), name
    # the data files: same arrow schema and Hugging Face features (lerobot's file adds the
    # fingerprint of its temporary in-memory dataset, which nothing reads)
    data_s = pq.ParquetFile(tmp_path / "stock/data/chunk-000/file-000.parquet")
    data_o = pq.ParquetFile(tmp_path / "pano/data/chunk-000/file-000.parquet")
    assert data_o.schema_arrow.equals(data_s.schema_arrow, check_metadata=False)
    hf_s, hf_o = (json.loads(d.schema_arrow.metadata[b"huggingface"]) for d in (data_s, data_o))
    assert hf_o["info"] == hf_s["info"] and set(hf_s) - set(hf_o) == {"fingerprint"}
    assert data_o.num_row_groups == data_s.num_row_groups == len(lengths)


def test_data_files_of_several_shards_load_as_one_dataset(tmp_path):
    """Two shards' files (numbered, with global episode and frame offsets) + one meta/."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    episodes = _episodes("trajectories", [4, 6, 3])
    first = DataFile(tmp_path, 0, FEATURES, 0, 0)
    records = [first.add_episode(episodes[0]), first.add_episode(episodes[1])]
    first.close()
    second = DataFile(tmp_path, 1, FEATURES, 2, 10)
    records.append(second.add_episode(episodes[2]))
    second.close()
    write_meta(tmp_path, "t/two", FEATURES, records, 2)
    ds = LeRobotDataset("t/two", root=tmp_path)
    assert len(ds) == 13 and ds.num_episodes == 3
    item = ds[11]
    assert item["episode_index"].item() == 2 and item["frame_index"].item() == 1
    assert item["index"].item() == 11
    expected = torch.from_numpy(episodes[2][1][RGB]).permute(2, 0, 1)
    assert torch.equal((item["observation.images.rgb"] * 255).round().to(torch.uint8), expected)
    assert json.loads((tmp_path / "meta/info.json").read_text())["splits"] == {
        "train": "0:2", "test": "2:3"}


def test_an_unclosed_data_file_does_not_look_finished(tmp_path):
    data = DataFile(tmp_path, 0, FEATURES, 0, 0)
    data.add_episode(_episodes("trajectories", [3])[0])
    assert not (tmp_path / data.rel).exists()
    data.abort()
    assert not list(tmp_path.rglob("*.parquet*"))
