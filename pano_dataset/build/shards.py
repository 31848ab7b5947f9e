"""Shards: the independent units of a build.

A shard is a contiguous range of goals of one kind: its episodes, its data file
(``data/chunk-CCC/file-FFF.parquet``, number = shard number) and its raw logs. The layout
depends only on the config (never on the number of workers), so any executor can run the
shards in any order and the merged dataset is the same. A shard is finished exactly when its
record ``pano/shards/NNNNN.json`` exists in the staging folder: the worker writes it last,
after the data file and the raw logs have their final names, with what the main process
needs to write the metadata (episode stats, rows, file sizes and hashes).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ..atomic import atomic_write_text

EPISODES_PER_SHARD = 10  # shards of still views: <= 10 x 100 frames, one raw log file
RECORDS = "pano/shards"
PLANS = "pano/plans"  # files a kind passes between its jobs (trajectories: a goal's plans)


@dataclass(frozen=True)
class Shard:
    kind: str
    number: int  # shard number = its data file number
    goals: range  # the goals its episodes belong to (none for autoencoder views)
    episodes: range  # global indices of its episodes
    first_index: int  # global index of its first frame

    @property
    def first_episode(self) -> int:
        return self.episodes.start

    def to_dict(self) -> dict:
        return {"kind": self.kind, "number": self.number,
                "goals": [self.goals.start, self.goals.stop],
                "episodes": [self.episodes.start, self.episodes.stop],
                "first_index": self.first_index}


def share(total: int, parts: int) -> list[int]:
    """``total`` shared among ``parts`` as evenly as possible (the first get one more)."""
    base, extra = divmod(total, parts)
    return [base + (1 if k < extra else 0) for k in range(parts)]


def chunks(total: int, size: int) -> list[range]:
    """``range(total)`` cut into consecutive ranges of ``size`` (the last one shorter)."""
    return [range(a, min(a + size, total)) for a in range(0, total, size)]


def episode_shards(kind: str, lengths: list[int], goals: list[int] | None = None,
                   per_shard: int = EPISODES_PER_SHARD) -> list[Shard]:
    """Shards of ``per_shard`` consecutive episodes of known ``lengths`` (frames); ``goals``:
    each episode's goal, if episodes belong to goals."""
    shards, index = [], 0
    for n, episodes in enumerate(chunks(len(lengths), per_shard)):
        covered = (range(goals[episodes.start], goals[episodes.stop - 1] + 1) if goals
                   else range(0))
        shards.append(Shard(kind, n, covered, episodes, index))
        index += sum(lengths[e] for e in episodes)
    return shards


def record_path(staging: Path, number: int) -> Path:
    return Path(staging) / RECORDS / f"{number:05d}.json"


def write_record(staging: Path, shard: Shard, record: dict) -> None:
    atomic_write_text(record_path(staging, shard.number), json.dumps(record))


def finished_shards(staging: Path) -> dict[int, dict]:
    """Summaries (``files``, ``episodes``, ``frames``) of the finished shards: those whose
    record exists and whose files are all present with their recorded sizes (anything else is
    an unfinished shard, to be redone). Records are read one at a time and not kept."""
    out = {}
    for path in sorted((Path(staging) / RECORDS).glob("*.json")):
        try:
            record = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        files_ok = all((Path(staging) / rel).is_file()
                       and (Path(staging) / rel).stat().st_size == f["size"]
                       for rel, f in record["files"].items())
        if files_ok:
            out[record["shard"]["number"]] = summary(record)
    return out


def summary(record: dict) -> dict:
    """What the main process keeps of a shard: its files, episodes, frames, the worker
    seconds it took (planning included) and the machine that wrote it."""
    return {"files": sorted(record["files"]), "episodes": len(record["episodes"]),
            "frames": sum(e["length"] for e in record["episodes"]),
            "seconds": record["seconds"], "node": record.get("node", "?")}
