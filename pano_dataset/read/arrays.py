"""A root's frames as numpy arrays, read straight from its parquet files through Arrow: what
training and the ``lerobot-train`` goal-views step read (item by item, the stock loader
decodes and formats every row again on every pass)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from ..format.features import DEPTH, RGB, decode_depth, decode_rgb

ROW_BATCH = 256  # frames decoded at a time


def data_files(root: Path) -> list[Path]:
    """LeRobot's data files of a root, in index order."""
    files = sorted((Path(root) / "data").rglob("*.parquet"))
    if not files:
        raise FileNotFoundError(f"{root}: no data files (data/**/*.parquet)")
    return files


def vectors(root: Path, name: str) -> np.ndarray:
    """A feature over every frame as (N, size), in index order (a scalar column: size 1)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    parts = [pq.read_table(f, columns=[name])[name] for f in data_files(root)]
    values = pa.chunked_array([c for p in parts for c in p.chunks])
    if not (pa.types.is_list(values.type) or pa.types.is_fixed_size_list(values.type)):
        return values.to_numpy().reshape(len(values), 1)
    return pa.concat_arrays([c.flatten() for c in values.chunks]).to_numpy().reshape(
        len(values), -1)


def column(root: Path, name: str) -> np.ndarray:
    """A scalar or shape-(1,) feature over every frame, (N,), in index order."""
    return vectors(root, name)[:, 0]


def encoded_images(root: Path) -> Iterator[tuple[list[bytes], list[bytes]]]:
    """The frames in index order, ``ROW_BATCH`` at a time, as stored: the RGB and the depth
    PNGs' bytes (``decode_images`` decodes a batch)."""
    import pyarrow.parquet as pq

    for path in data_files(root):
        for batch in pq.ParquetFile(path).iter_batches(batch_size=ROW_BATCH, columns=[RGB, DEPTH]):
            yield batch.column(RGB).field("bytes").to_pylist(), batch.column(DEPTH).field(
                "bytes").to_pylist()


def decode_images(rgb: list[bytes], depth: list[bytes]) -> tuple[np.ndarray, np.ndarray]:
    """A batch of stored frames decoded: uint8 (n, H, W, 3) RGB and uint16 (n, H, W) mm."""
    return np.stack([decode_rgb(b) for b in rgb]), np.stack([decode_depth(b) for b in depth])


def images(root: Path) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The frames in index order, ``ROW_BATCH`` at a time: uint8 (n, H, W, 3) RGB and
    uint16 (n, H, W) depth in mm, decoded from the stored PNGs."""
    for batch in encoded_images(root):
        yield decode_images(*batch)


def map_images[T](root: Path, fn: Callable[[np.ndarray, np.ndarray], T],
                  workers: int | None = None) -> Iterator[T]:
    """``fn(rgb, depth)`` of each decoded batch of ``images(root)``, in index order, computed
    on ``workers`` threads (default: every core), each decoding its own batches: PNG inflate
    and torch both free the GIL, so the threads run on all cores at once. At most two batches
    per thread are in flight."""
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    from ..build.config import default_workers

    workers = workers or default_workers()
    pending: deque = deque()
    with ThreadPoolExecutor(workers, thread_name_prefix="pano-images") as pool:
        for batch in encoded_images(root):
            pending.append(pool.submit(lambda b: fn(*decode_images(*b)), batch))
            if len(pending) >= 2 * workers:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


def panorama_rows(goal: np.ndarray, view: np.ndarray, views: int) -> np.ndarray:
    """(goals, views): the row of goal ``g``'s view ``k`` among frames with these goal and view
    indices; ``ValueError`` naming the first goal that lacks a view."""
    goal, view = goal.astype(np.int64), view.astype(np.int64)
    rows = np.full((goal.max() + 1, views), -1, np.int64)
    rows[goal, view] = np.arange(len(goal))
    missing = np.argwhere(rows < 0)
    if len(missing):
        raise ValueError(f"goal {missing[0][0]} lacks view {missing[0][1]}")
    return rows
