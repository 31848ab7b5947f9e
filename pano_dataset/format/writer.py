"""The one way pano writes a LeRobot v3.0 dataset: data files straight from arrow, metadata
through lerobot's own code.

lerobot's ``add_frame``/``save_episode`` path (measured on 0.4.4) costs about twice a 128²
render per frame (a temporary image file per frame, a Hugging Face ``datasets`` round trip and
fingerprint per episode, ``embed_images`` one row at a time, stats over float copies of every
sampled pixel), and it writes from one process. Here each shard's worker writes its own
``data/chunk-CCC/file-FFF.parquet`` in lerobot's exact arrow schema
(``get_hf_features_from_features``), one row group per episode as lerobot does (zstd, not
snappy), PNG bytes encoded once (RGB shared with the raw log; depth maps as 16-bit PNG), and
lerobot 0.6's per-episode stats (image and depth-map stats from value counts, summed
exactly). The main process then writes ``meta/`` with ``LeRobotDatasetMetadata`` (info,
tasks, the episodes table, and the stats aggregated by ``aggregate_stats`` episode by episode,
as ``save_episode`` does).
``tests/test_writer.py`` checks that the stock ``LeRobotDataset`` loads these files exactly as
it loads files from lerobot's own writer. See docs/dataset-format.md.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import numpy as np

from ..atomic import partial_path
from .features import FPS, TASK, encode_image, is_depth_map

CHUNK_FILES = 1000  # lerobot's chunks_size: files per data/chunk-CCC folder
# parquet codec of the data files: zstd without dictionaries writes house1's 128² frames 15 %
# smaller and 30 % faster than lerobot's snappy with dictionaries (docs/dataset-format.md)
COMPRESSION = "zstd"


def data_file(number: int) -> str:
    """Root-relative path of data file ``number`` (lerobot's chunk/file layout)."""
    return f"data/chunk-{number // CHUNK_FILES:03d}/file-{number % CHUNK_FILES:03d}.parquet"


def lerobot_features(features: dict) -> dict:
    """The full feature dict lerobot stores: a kind's own and lerobot's default columns."""
    from lerobot.utils.constants import DEFAULT_FEATURES

    return {**features, **DEFAULT_FEATURES}


def _counted_stats(counts: list[np.ndarray], sample_count: int) -> dict:
    """lerobot's ``get_feature_stats`` of (N, C, H, W) unsigned 8/16-bit images over axes
    (0, 2, 3), from the count of each value per channel (``counts[c][v]``): the numbers its
    ``RunningQuantileStats`` gets from the pixels cast to float32 (the same min, max, bin
    edges and histogram; mean and mean of squares exact, then float32 as lerobot keeps them),
    without the float32 copy and histogram of millions of samples that would make up most of a
    frame's writing cost at 128² and above."""
    from lerobot.datasets.compute_stats import RunningQuantileStats, _reshape_stats_by_axis

    levels = np.arange(len(counts[0]), dtype=np.int64)
    present = [np.flatnonzero(c) for c in counts]
    n = int(counts[0].sum())
    rs = RunningQuantileStats()
    rs._count = n
    rs._min = np.array([p[0] for p in present], np.float32)
    rs._max = np.array([p[-1] for p in present], np.float32)
    rs._mean = np.array([int(levels[p] @ c[p]) / n for p, c in zip(present, counts, strict=True)],
                        np.float32)
    rs._mean_of_squares = np.array([int((levels[p] ** 2) @ c[p]) / n
                                    for p, c in zip(present, counts, strict=True)], np.float32)
    rs._bin_edges = [np.linspace(rs._min[i] - 1e-10, rs._max[i] + 1e-10,
                                 rs._num_quantile_bins + 1) for i in range(len(counts))]
    rs._histograms = [np.histogram(levels[p].astype(np.float32), bins=e,
                                   weights=c[p].astype(np.float64))[0]
                      for p, c, e in zip(present, counts, rs._bin_edges, strict=True)]
    stats = rs.get_statistics()
    stats["count"] = np.array([sample_count])
    return _reshape_stats_by_axis(stats, (0, 2, 3), True, (sample_count, len(counts), 1, 1))


def _image_stats(images: np.ndarray, depth_map: bool) -> dict:
    """lerobot's stats of an episode's (N, H, W, C) images: the frames and downsampling
    ``compute_episode_stats`` samples, per channel, RGB normalized to [0, 1] and depth maps in
    their unit."""
    from lerobot.datasets.compute_stats import auto_downsample_height_width, sample_indices

    picks = sample_indices(len(images))
    levels = 65536 if images.dtype == np.uint16 else 256
    counts = [np.zeros(levels, np.int64) for _ in range(images.shape[-1])]
    for k in picks:
        img = auto_downsample_height_width(images[k].transpose(2, 0, 1))
        for c, channel in enumerate(img):
            counts[c] += np.bincount(channel.ravel(), minlength=levels)
    stats = _counted_stats(counts, len(picks))
    scale = 1.0 if depth_map else 255.0
    return {k: v if k == "count" else np.squeeze(v / scale, axis=0) for k, v in stats.items()}


def episode_stats(columns: dict[str, np.ndarray], feats: dict) -> dict:
    """lerobot's per-episode stats of an episode's columns (images as arrays): its own
    ``compute_episode_stats`` for the small columns, value counts for images."""
    from lerobot.datasets.compute_stats import compute_episode_stats

    images = [k for k, ft in feats.items() if ft["dtype"] == "image"]
    stats = compute_episode_stats({k: v for k, v in columns.items() if k not in images},
                                  {k: ft for k, ft in feats.items() if k not in images})
    stats.update({k: _image_stats(columns[k], is_depth_map(feats[k])) for k in images})
    return {k: stats[k] for k in feats if k in stats}  # lerobot's order: the features'


def _to_json(stats: dict) -> dict:
    """Stats as JSON, dtypes kept (lerobot aggregates float32 stats in float32)."""
    return {k: {s: [np.asarray(v).dtype.str, np.asarray(v).tolist()] for s, v in d.items()}
            for k, d in stats.items()}


def _from_json(stats: dict) -> dict:
    return {k: {s: np.asarray(v, dtype) for s, (dtype, v) in d.items()}
            for k, d in stats.items()}


class DataFile:
    """One data file of consecutive episodes, written by whichever process renders them.

    ``add_episode`` returns the episode's record for the metadata (plain JSON); ``close``
    gives the file its final name and returns its sizes and hashes. Until then the file is
    ``<name>.partial``, so an interrupted write never looks finished.
    """

    def __init__(self, root: Path, number: int, features: dict, first_episode: int,
                 first_index: int) -> None:
        import pyarrow.parquet as pq
        from lerobot.datasets.feature_utils import get_hf_features_from_features

        self.root = Path(root)
        self.rel = data_file(number)
        self.number = number
        self.path = self.root / self.rel
        self.partial = partial_path(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.features = lerobot_features(features)
        self.schema = get_hf_features_from_features(self.features).arrow_schema
        self._writer = pq.ParquetWriter(self.partial, schema=self.schema, compression=COMPRESSION,
                                        use_dictionary=False)
        self._values = hashlib.sha256()
        self.episode = first_episode
        self.index = first_index

    def add_episode(self, frames: list[dict], encoded: dict[str, list[bytes]] | None = None
                    ) -> dict:
        """Append one episode (LeRobot frames as ``features.frame`` makes them; ``encoded``:
        images already encoded, by key (the RGB PNGs the raw log shares); the others are
        encoded here)."""
        from ..hashing import hash_table

        n = len(frames)
        encoded = dict(encoded or {})
        for key, ft in self.features.items():
            if ft["dtype"] == "image" and key not in encoded:
                encoded[key] = [encode_image(ft, f[key]) for f in frames]
        columns = {k: np.stack([f[k] for f in frames]) for k in frames[0] if k != "task"}
        columns.update({
            "timestamp": np.arange(n) / FPS,  # float64 for the stats, as lerobot's buffer
            "frame_index": np.arange(n), "episode_index": np.full(n, self.episode),
            "index": np.arange(self.index, self.index + n), "task_index": np.zeros(n, np.int64),
        })
        table = self._table(columns, encoded)
        self._writer.write_table(table)
        hash_table(self._values, table)
        record = {"episode_index": self.episode, "tasks": [TASK], "length": n,
                  "data/chunk_index": self.number // CHUNK_FILES,
                  "data/file_index": self.number % CHUNK_FILES,
                  "dataset_from_index": self.index, "dataset_to_index": self.index + n,
                  "stats": _to_json(episode_stats(columns, self.features))}
        self.episode += 1
        self.index += n
        return record

    def _table(self, columns: dict[str, np.ndarray], encoded: dict[str, list[bytes]]):
        import pyarrow as pa

        arrays = []
        for field in self.schema:
            key, ft = field.name, self.features[field.name]
            if ft["dtype"] == "image":  # lerobot's struct: the file's bytes and its name
                names = [f"frame-{k:06d}.png" for k in range(len(encoded[key]))]
                arrays.append(pa.StructArray.from_arrays(
                    [pa.array(encoded[key], pa.binary()), pa.array(names, pa.string())],
                    names=["bytes", "path"]))
            elif isinstance(field.type, pa.ExtensionType):  # datasets' ArrayND: nested lists
                values = np.ascontiguousarray(columns[key], ft["dtype"])
                storage = pa.array(values.reshape(-1))
                for size in values.shape[:0:-1]:
                    storage = pa.ListArray.from_arrays(
                        pa.array(np.arange(0, len(storage) + 1, size, dtype=np.int32)), storage)
                arrays.append(pa.ExtensionArray.from_storage(field.type, storage))
            elif pa.types.is_fixed_size_list(field.type):
                values = np.ascontiguousarray(columns[key], ft["dtype"])
                arrays.append(pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)),
                                                                values.shape[1]))
            else:
                arrays.append(pa.array(np.asarray(columns[key], ft["dtype"]).reshape(-1)))
        return pa.Table.from_arrays(arrays, schema=self.schema)

    def close(self) -> dict:
        from ..hashing import file_sha256

        self._writer.close()
        # hashed under its .partial name: a kill while hashing leaves nothing that looks done
        entry = {"path": self.rel, "size": self.partial.stat().st_size,
                 "sha256": file_sha256(self.partial), "values_sha256": self._values.hexdigest()}
        os.replace(self.partial, self.path)
        return entry

    def abort(self) -> None:
        self._writer.close()
        self.partial.unlink(missing_ok=True)


def write_meta(root: Path, repo_id: str, features: dict, episodes, n_train: int) -> int:
    """``meta/`` for the data files of ``root`` from their episode records (an iterable, in
    episode order), with lerobot's own metadata writer; then the train/test split, which
    lerobot resets: episodes [0, n_train) are train. Returns the number of frames."""
    from lerobot.datasets.compute_stats import aggregate_stats
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.io_utils import write_info, write_stats
    from lerobot.utils.utils import flatten_dict

    root = Path(root)
    tmp = root / ".meta.partial"
    for old in (tmp, root / "meta"):
        if old.exists():
            shutil.rmtree(old)
    meta = LeRobotDatasetMetadata.create(repo_id, fps=FPS, features=features,
                                         root=tmp, use_videos=False)
    meta.save_episode_tasks([TASK])
    stats, count, frames = None, 0, 0
    for record in episodes:
        ep_stats = _from_json(record["stats"])
        row = {k: v for k, v in record.items() if k != "stats"}
        meta._save_episode_metadata({**row, **flatten_dict({"stats": ep_stats})})
        stats = ep_stats if stats is None else aggregate_stats([stats, ep_stats])
        count += 1
        frames += record["length"]
    meta.finalize()
    meta.info.total_episodes, meta.info.total_frames, meta.info.total_tasks = count, frames, 1
    meta.info.splits = {"train": f"0:{n_train}", "test": f"{n_train}:{count}"}
    write_info(meta.info, tmp)
    if stats is not None:
        write_stats(stats, tmp)
    os.replace(tmp / "meta", root / "meta")
    tmp.rmdir()
    return frames


def write_dataset(root: Path, repo_id: str, features: dict, episodes, n_train: int) -> int:
    """A whole dataset in one data file from an iterable of frame lists (for small jobs such
    as ``convert``; builds write one file per shard). Returns the number of frames."""
    data = DataFile(root, 0, features, 0, 0)
    try:
        records = [data.add_episode(frames) for frames in episodes]
    except BaseException:
        data.abort()
        raise
    data.close()
    return write_meta(root, repo_id, features, records, n_train)
