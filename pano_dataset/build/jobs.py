"""What every kind's shard job shares: render views, open a raw log, and write a shard (its
data file, its raw logs, then its record, which marks it finished).

Jobs run in the executor's workers and depend only on the config and their shard; they write
their own files and return a small summary (nothing large comes back through the executor).
"""

from __future__ import annotations

import json
import os
import socket
import time
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from .. import __version__
from ..atomic import partial_path
from ..format.features import FRAME_NS, RGB, frame, png_bytes
from ..format.rawlog import RawLogWriter
from ..format.writer import DataFile
from ..hashing import file_sha256
from ..sim.pose import Pose2D
from ..sim.simulator import RGBD, Simulator
from .config import BuildConfig
from .shards import Shard, summary, write_record
from .world import scene_and_map, world


def raw_metadata(config: BuildConfig) -> dict[str, dict[str, str]]:
    """MCAP metadata every raw log of this build carries."""
    return {"pano": {"env": config.env, "seed": str(config.seed), "generator": __version__,
                     "scene_sha256": config.scene_sha256, "resolution": str(config.resolution),
                     "robot": json.dumps(config.robot.to_dict(), sort_keys=True)}}


def open_raw_log(config: BuildConfig, path: Path, rename_on_close: bool = True
                 ) -> RawLogWriter:
    """A raw log with this build's metadata and, once, its map (no simulator needed)."""
    _, navmap = scene_and_map(config)
    log = RawLogWriter(path, raw_metadata(config), config.resolution, config.robot.fov_deg,
                       config.robot.camera_height, rename_on_close)
    log.write_map(0, navmap.blocked, navmap.origin, navmap.resolution)
    return log


def render(sim: Simulator, poses: list[Pose2D]) -> tuple[list[RGBD], list[bytes]]:
    """Views at ``poses`` and their RGB as the PNG bytes the dataset and the raw log store."""
    views = [sim.render(pose) for pose in poses]
    return views, [png_bytes(v.rgb) for v in views]


def write_shard(config: BuildConfig, shard: Shard, staging: Path, features: dict,
                episodes: Iterable, rows: list[dict], rejections: Counter,
                raw_files: list[Path], log: RawLogWriter | None, t0: float) -> dict:
    """Write a shard's episodes (``episodes`` yields each one's frames and PNGs) into its data
    file (of ``features``) and close the shard's raw log if it has one; then give the data file
    and the raw logs (``raw_files``, written as ``<name>.partial``) their names, and write the
    record, which marks the shard finished. Until then every file of the shard ends in
    ``.partial``. ``t0``: ``time.perf_counter()`` when the shard's work began (moved back by
    the time work done for it elsewhere took), for its worker seconds. Returns the record's
    summary (the main process reads the rest from the file)."""
    data = DataFile(staging, shard.number, features, shard.first_episode, shard.first_index)
    try:
        records = [data.add_episode(frames, {RGB: pngs}) for frames, pngs in episodes]
        if log is not None:
            log.close()
    except BaseException:
        data.abort()
        if log is not None:
            log.abort()
        raise
    # every file is hashed under its .partial name first, then all are renamed and the record
    # written: a kill leaves an unlisted file with its final name only in that short last step
    partials = {path: partial_path(path) for path in raw_files}
    files = {path.relative_to(staging).as_posix(): {"size": partial.stat().st_size,
                                                    "sha256": file_sha256(partial)}
             for path, partial in partials.items()}
    files = {data.rel: data.close(), **files}
    for path, partial in partials.items():
        os.replace(partial, path)
    record = {"shard": shard.to_dict(), "episodes": records, "rows": rows, "files": files,
              "rejections": dict(rejections), "seconds": time.perf_counter() - t0,
              "node": socket.gethostname()}
    write_record(staging, shard, record)
    return summary(record)


@dataclass(frozen=True)
class Stills:
    """One episode of still views: where they are taken, each frame's own values, and what
    its raw log records (a metadata record, and per frame the goal and the pair label)."""

    poses: list[Pose2D]
    values: list[dict]
    metadata: dict[str, str]
    goal: Pose2D | None = None
    pairs: list[dict] | None = None


def stills_shard(config: BuildConfig, shard: Shard, staging: Path, features: dict, name: str,
                 episodes: Iterable[Stills], rows: list[dict], rejections: Counter) -> dict:
    """Render and write a shard of still-view episodes; with raw logs, one MCAP file
    ``raw/<name>-<first episode>.mcap`` for the shard (log time = global frame index / FPS)."""
    sim = world(config).sim
    t0 = time.perf_counter()
    log = (open_raw_log(config, staging / "raw" / f"{name}-{shard.first_episode:06d}.mcap",
                        rename_on_close=False) if config.raw else None)

    def frames():
        index = shard.first_index
        for e, ep in zip(shard.episodes, episodes, strict=True):
            views, pngs = render(sim, ep.poses)
            if log is not None:
                log.add_metadata(f"episode-{e:06d}", ep.metadata)
                for k, (pose, view) in enumerate(zip(ep.poses, views, strict=True)):
                    log.write_frame((index + k) * FRAME_NS, pose, view.rgb, view.depth,
                                    goal=ep.goal, png=pngs[k],
                                    pair=ep.pairs[k] if ep.pairs else None)
            index += len(views)
            yield [frame(view.rgb, view.depth, pose, **values)
                   for pose, view, values in zip(ep.poses, views, ep.values, strict=True)], pngs

    return write_shard(config, shard, staging, features, frames(), rows, rejections,
                       [log.path] if log else [], log, t0)
