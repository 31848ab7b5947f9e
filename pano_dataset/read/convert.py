"""``pano-dataset convert``: MCAP raw logs (one file per episode) -> a trajectories dataset.

Works from the logs alone: pano's own logs give back their build's data columns exactly, and a
real robot's recordings with the same topics (docs/raw-logs.md) become a dataset the same way.
"""

from __future__ import annotations

import json
import math
import shutil
import struct
from dataclasses import dataclass
from pathlib import Path

from ..build.kinds import get_kind
from ..build.kinds.trajectories import Trajectories, trajectory_frame
from ..build.staging import locked, staging_dir
from ..errors import PanoError
from ..format.rawlog import TOPICS
from ..sim.actions import ACTION_NAMES
from ..sim.pose import Pose2D

REQUIRED = ("rgb", "depth", "pose", "action")


@dataclass
class Episode:
    path: Path
    index: int
    goal_index: int
    split: str
    env: str
    frames: list[dict]  # empty when read without frames
    goal: Pose2D | None


def _readable(path: Path) -> str:
    """How far a sequential read of a broken file gets: complete messages and frames."""
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    messages, frames = 0, set()
    try:
        with open(path, "rb") as f:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Message):
                    messages += 1
                    frames.add(record.log_time)
    except Exception:  # noqa: BLE001 - the point is to stop where the file breaks
        pass
    return f"{messages} complete messages ({len(frames)} frames) before the break"


def read_episode(path: Path, with_frames: bool = True) -> Episode:
    """One episode from a raw log (``with_frames=False``: its metadata and goal only); a broken
    file or a missing topic is a ``PanoError``."""
    import zstandard
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    from ..format.rawlog import read_frames

    try:
        with open(path, "rb") as f:
            if f.read(8) != b"\x89MCAP0\r\n":
                raise PanoError(f"{path}: not an MCAP file")
            f.seek(0)
            reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
            summary = reader.get_summary()
            if summary is None:
                raise PanoError(f"{path}: unfinished MCAP (no summary section); "
                                f"{_readable(path)}")
            topics = {c.topic for c in summary.channels.values()}
            missing = [TOPICS[k] for k in REQUIRED if TOPICS[k] not in topics]
            if missing:
                raise PanoError(f"{path}: missing required topic(s) {', '.join(missing)}")
            meta = {m.name: m.metadata for m in reader.iter_metadata()}
            goal = None
            for _, _, _, decoded in reader.iter_decoded_messages(topics=[TOPICS["goal"]]):
                q = decoded.pose.orientation
                goal = Pose2D(decoded.pose.position.x, decoded.pose.position.y,
                              2 * math.atan2(q.z, q.w))
        frames = read_frames(path) if with_frames else []
    except PanoError:
        raise
    except (McapError, OSError, ValueError, EOFError, struct.error,
            zstandard.ZstdError) as exc:  # truncated or corrupt
        raise PanoError(f"{path}: truncated or corrupt MCAP ({exc.__class__.__name__}); "
                        f"{_readable(path)}") from None
    incomplete = [f["log_time"] for f in frames if not {"rgb", "depth", "pose", "action"} <= set(f)]
    if incomplete:
        raise PanoError(f"{path}: {len(incomplete)} frame(s) lack an image, depth, pose or "
                        f"action (first at log time {incomplete[0]} ns)")
    episode = meta.get("episode", {})
    pano = meta.get("pano", {})
    return Episode(path, int(episode.get("index", -1)), int(episode.get("goal_index", -1)),
                   episode.get("split", "train"), pano.get("env", path.parent.name), frames,
                   goal or (frames[-1]["pose"] if frames else None))


def convert(raw_dir: Path, out: Path, repo_prefix: str = "pano", name: str | None = None,
            log=print) -> Path:
    """Rebuild ``<env>-trajectories`` under ``out`` from the ``*.mcap`` files of ``raw_dir``."""
    raw_dir = Path(raw_dir)
    if not raw_dir.is_dir():
        raise PanoError(f"{raw_dir}: no such folder")
    paths = sorted(raw_dir.glob("*.mcap"))
    if not paths:
        raise PanoError(f"{raw_dir}: no .mcap files")
    # every file's summary, topics and metadata are checked before anything is written; the
    # frames are then read one episode at a time (a build's logs do not fit in memory)
    episodes = [read_episode(p, with_frames=False) for p in paths]
    episodes.sort(key=lambda e: (e.split != "train", e.index, e.path.name))
    first = read_episode(episodes[0].path)
    shape = first.frames[0]["rgb"].shape
    if shape[0] != shape[1]:
        raise PanoError(f"{first.path}: images must be square, got {shape[1]}x{shape[0]}")
    env = name or episodes[0].env
    kind = Trajectories.name
    repo_id, root = f"{repo_prefix}/{env}-{kind}", Path(out) / f"{env}-{kind}"
    with locked([root]):
        frames = _convert(raw_dir, paths, episodes, first, shape, repo_id, root)
    log(f"{repo_id}: {len(episodes)} episodes, {frames:,} frames "
        f"from {len(paths)} files at {root}")
    return root


def _convert(raw_dir: Path, paths: list[Path], episodes: list[Episode], first: Episode,
             shape: tuple, repo_id: str, root: Path) -> int:
    """Write the dataset into its staging folder (the build's), then rename it to ``root``;
    the caller holds the root's lock. Returns the number of frames."""
    from ..format.writer import write_dataset

    if root.exists():
        raise PanoError(f"{root} exists; remove it or choose another --out")
    staging = staging_dir(root)
    if staging.exists():
        shutil.rmtree(staging)
    staging.parent.mkdir(parents=True, exist_ok=True)
    def frames_of():
        for header in episodes:
            e = first if header.path == first.path else read_episode(header.path)
            if e.frames[0]["rgb"].shape != shape:
                raise PanoError(f"{e.path}: images of {e.frames[0]['rgb'].shape[:2]}, the "
                                f"other files' are {shape[:2]}")
            yield [trajectory_frame(f["rgb"], f["depth"], f["pose"],
                                    ACTION_NAMES.index(f["action"]), e.goal_index, e.goal)
                   for f in e.frames]

    try:
        features = get_kind(Trajectories.name).features(shape[0])
        frames = write_dataset(staging, repo_id, features, frames_of(),
                               sum(e.split == "train" for e in episodes))
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)  # nothing half-written is left behind
        raise
    (staging / "pano").mkdir(exist_ok=True)
    (staging / "pano" / "converted_from.json").write_text(json.dumps(
        {"raw_dir": str(raw_dir.resolve()), "files": [p.name for p in paths]}, indent=2))
    staging.rename(root)
    return frames
