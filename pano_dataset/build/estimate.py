"""What a build will write, before it writes anything: frames and bytes per kind, from a
quick probe (``--dry-run`` prints it; the build checks the free disk against it)."""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import PanoError
from ..format.features import RGB, frame, png_bytes, view_features
from ..format.writer import DataFile
from ..sizes import human_size
from .config import BuildConfig
from .executor import Executor
from .kinds import DatasetKind, KindEstimate
from .world import STREAM_PROBE, seeded, world

PROBE_FRAMES = 48  # frames rendered (at random poses, and along planned work) for bytes/frame
EPISODE_OVERHEAD = 13_000  # bytes of LeRobot metadata per episode (per-episode stats)
ROOT_OVERHEAD = 60_000  # bytes per root: info, stats, tasks, pano/ files
RAW_FRAME_OVERHEAD = 600  # bytes per frame of the small raw-log messages (pose, tf, goal...)
RAW_FILE_OVERHEAD = 4_000  # bytes per raw log file: schemas, calibration, summary


@dataclass
class Estimate:
    frames: dict[str, int]
    bytes: dict[str, int]
    notes: dict[str, str]


def probe_bytes(config: BuildConfig, poses: list | None) -> tuple[float, float, float]:
    """Bytes per frame of views at ``poses`` (None: at random free poses) written by the
    dataset's own writer, bytes per frame in the raw logs (the same PNG, depth in zstd
    chunks), and bytes per raw log file (its map)."""
    import zstandard

    w = world(config)
    if poses is None:
        poses = w.navmap.sample_poses(seeded(config, STREAM_PROBE), PROBE_FRAMES)
    poses = poses[:PROBE_FRAMES]
    views = [(pose, w.sim.render(pose)) for pose in poses]
    pngs = [png_bytes(v.rgb) for _, v in views]
    with tempfile.TemporaryDirectory() as tmp:
        data = DataFile(Path(tmp), 0, view_features(config.resolution), 0, 0)
        data.add_episode([frame(v.rgb, v.depth, p) for p, v in views], {RGB: pngs})
        stored = data.close()["size"]
    zstd = zstandard.ZstdCompressor()
    raw = sum(len(b) for b in pngs) + sum(len(zstd.compress(v.depth.tobytes())) for _, v in views)
    grid = len(zstd.compress(np.where(w.navmap.blocked[::5, ::5], 100, 0).astype(np.uint8)))
    n = len(views)
    return stored / n, raw / n + RAW_FRAME_OVERHEAD, grid + RAW_FILE_OVERHEAD


def estimate(config: BuildConfig, ex: Executor, kinds: list[DatasetKind]) -> Estimate:
    """Frames and bytes of ``kinds``: each kind's own estimate (trajectories plan a few goals,
    in parallel), bytes per frame from views written by the dataset's own writer."""
    still = ex.submit(probe_bytes, config, None)
    ests: dict[str, KindEstimate] = {k.name: k.estimate(config, ex) for k in kinds}
    probes = {name: ex.submit(probe_bytes, config, e.probe_poses)
              for name, e in ests.items() if e.probe_poses}
    still = still.result()
    size = {}
    for name, e in ests.items():
        per_frame, raw_frame, raw_file = probes[name].result() if name in probes else still
        size[name] = int(e.frames * per_frame + e.episodes * EPISODE_OVERHEAD + ROOT_OVERHEAD)
        if config.raw:
            size[name] += int(e.frames * raw_frame + e.raw_files * raw_file)
    return Estimate({n: e.frames for n, e in ests.items()}, size,
                    {n: e.note for n, e in ests.items() if e.note})


def check_disk(root: Path, needed: int, what: str = "the build") -> None:
    """Refuse to start without the free disk ``what`` needs (and a margin) where ``root`` is to
    be written."""
    probe = Path(root)
    while not probe.exists():
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if free < needed * 1.2 + 50e6:
        raise PanoError(f"not enough free disk at {probe}: {what} needs about "
                        f"{human_size(needed)}, {human_size(free)} is free")


def log_estimate(config: BuildConfig, est: Estimate, log) -> None:
    parts = [f"{k} {est.frames[k]:,} frames ~{human_size(est.bytes[k])}"
             + (f" ({est.notes[k]})" if k in est.notes else "") for k in est.frames]
    log(f"estimate: {', '.join(parts)}; {config.workers} worker(s)")
