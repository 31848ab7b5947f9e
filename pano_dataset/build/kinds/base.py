"""A dataset kind: one object that says everything a build, its card and its summary need to
know about one kind of root (``<env>-<kind>``), and the registry that holds them.

A new kind is one module with a ``DatasetKind`` subclass decorated with ``@register_kind``
(as LeRobot registers policy configs); ``run.py`` and ``estimate.py`` loop over the registry
and never branch on a kind's name.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

from ...errors import PanoError
from ...format.features import view_features
from ...hashing import json_sha256
from ..config import BuildConfig
from ..shards import Shard

if TYPE_CHECKING:
    from ...expert.feasibility import DrySample
    from ...sim.navmap import NavMap
    from ..executor import Executor


@dataclass(frozen=True)
class KindEstimate:
    """What ``--dry-run`` and the disk check need of a kind, before any rendering."""

    frames: int
    episodes: int
    raw_files: int  # MCAP files in raw/
    probe_poses: list | None = None  # poses typical of its frames (None: random free poses)
    note: str = ""  # said beside the estimate, e.g. frames per trajectory


class DatasetKind:
    """One kind of dataset root. Subclasses set the class attributes and implement ``layout``
    (or ``plan_shards``), ``write_shard`` and ``estimate``; the rest has defaults."""

    name: ClassVar[str]
    """The root's suffix (``<env>-<name>``) and ``--kind`` value."""
    version: ClassVar[str]
    """SemVer of the kind's data (major: a record changes meaning; minor: fields or files
    added; patch: the same data re-serialized); part of the config hash."""
    needs: ClassVar[tuple[str, ...]] = ()
    """Kinds this one refers to: built first, and recorded by content hash in its manifest."""
    uses_goals: ClassVar[bool] = True
    """Whether its data depends on the shared goal set (``--goals``)."""
    progress: ClassVar[str] = "frames"
    """What its progress bar counts: ``episodes`` or ``frames``."""
    summary: ClassVar[str]
    """The dataset card's first paragraph: what the root holds and what it is for."""
    split: ClassVar[str]
    """The dataset card's line on how train and test are split."""
    meanings: ClassVar[dict[str, str]] = {}
    """Card lines of the features it adds beyond those of ``format.features.MEANINGS``."""
    changelog: ClassVar[dict[str, str]] = {}
    """What each version changed, newest first (the card prints it)."""

    # ------------------------------------------------------------------ what the data is
    def features(self, resolution: int) -> dict:
        """LeRobot feature spec of a frame (default: the view and its pose)."""
        return view_features(resolution)

    def content(self, config: BuildConfig) -> dict:
        """The config fields and constants its data depends on, beyond the scene's
        (``BuildConfig.scene_content``) and the goal set's."""
        return {}

    def validate(self, config: BuildConfig) -> None:
        """Refuse (``PanoError``) config values this kind cannot build; called before any
        work."""

    def total(self, config: BuildConfig) -> int:
        """What its progress bar counts to (``progress``)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ how it is built
    def layout(self, config: BuildConfig) -> list[Shard]:
        """Its shards, when the config fixes them up front."""
        raise NotImplementedError

    def plan_shards(self, config: BuildConfig, ex: Executor, staging: Path,
                    done: dict[int, dict], window: int) -> Iterator[Shard]:
        """The shards still to render, in order, pulled one at a time as the executor has room
        (``done``: finished shards, by number). Default: those of ``layout``. A kind whose
        layout depends on work (trajectories: frame counts come from planning) overrides this
        and submits that work here, at most ``window`` shards ahead."""
        return (s for s in self.layout(config) if s.number not in done)

    def write_shard(self, config: BuildConfig, shard: Shard, staging: Path) -> dict:
        """Render and write one shard (in a worker); returns ``shards.summary`` of its
        record."""
        raise NotImplementedError

    def estimate(self, config: BuildConfig, ex: Executor) -> KindEstimate:
        """Frames, episodes and raw files it will write (planning some work if need be)."""
        raise NotImplementedError

    def room(self, config: BuildConfig, navmap: NavMap, sample: DrySample) -> str | None:
        """Why the map cannot host this kind (None: it can), judged on a dry sample of the
        build's goals and poses before any work (default: any free space will do)."""
        return None

    # ------------------------------------------------------------------ what is said of it
    def counts(self, config: BuildConfig, rows: list[dict]) -> dict:
        """The kind's own entries of the manifest's ``counts`` (from its episode rows)."""
        return {}

    def count_lines(self, counts: dict) -> list[str]:
        """The kind's own rows of the card's counts table (Markdown)."""
        return []

    def summary_lines(self, counts: dict, rows: list[dict]) -> list[str]:
        """What the end-of-build summary says of it beyond episodes, frames and size."""
        return []


# the 2.0.0 change every kind shares
NATIVE_DEPTH = ("depth is LeRobot's native depth map observation.images.depth (16-bit PNG in "
                "mm, is_depth_map) instead of the uint16 array observation.depth; stats as "
                "lerobot 0.6 computes them (image std per channel, depth in mm)")
PANO_1_1 = "dataset card, scene_source in the manifest, raw-log metadata naming"

KINDS: dict[str, DatasetKind] = {}  # registration order = build order


def register_kind(cls: type[DatasetKind]) -> type[DatasetKind]:
    """Class decorator: add a kind to ``KINDS`` (once; the kinds it needs come first)."""
    if cls.name in KINDS:
        raise ValueError(f"dataset kind {cls.name!r} is registered twice")
    missing = [n for n in cls.needs if n not in KINDS]
    if missing:
        raise ValueError(f"dataset kind {cls.name!r} needs {missing}: register them first")
    KINDS[cls.name] = cls()
    return cls


def get_kind(name: str) -> DatasetKind:
    """The kind called ``name``; unknown names list the known ones."""
    if name not in KINDS:
        raise PanoError(f"unknown kind {name!r}; choose one of {', '.join(KINDS)} or all")
    return KINDS[name]


def kinds_for(config: BuildConfig) -> list[DatasetKind]:
    """The kinds a build makes (``config.kind``, or all), with those they need, in
    registration order; each one's checks of the config are made here."""
    wanted = set(KINDS) if config.kind == "all" else {config.kind}
    if config.kind != "all":
        get_kind(config.kind)
    stack = list(wanted)
    while stack:
        for need in KINDS[stack.pop()].needs:
            if need not in wanted:
                wanted.add(need)
                stack.append(need)
    kinds = [k for name, k in KINDS.items() if name in wanted]
    for k in kinds:
        k.validate(config)
    return kinds


def config_content(config: BuildConfig, kind: DatasetKind) -> dict:
    """What the data of ``kind`` depends on: the config hash covers exactly this."""
    content = {"kind": kind.name, "dataset_version": kind.version, **config.scene_content()}
    if kind.uses_goals:
        content["goals"] = config.goals
    return {**content, **kind.content(config)}


def config_sha256(config: BuildConfig, kind: DatasetKind) -> str:
    return json_sha256(config_content(config, kind))


def run_shard(name: str, config: BuildConfig, shard: Shard, staging: Path) -> dict:
    """The executor's job for one shard: the kind's ``write_shard`` (looked up by name, so
    only plain values cross to the worker)."""
    return KINDS[name].write_shard(config, shard, staging)


def goal_row(goal, num_frames: int) -> dict:
    """The ``pano/episodes.parquet`` fields of an episode that belongs to one goal."""
    return {"goal_index": goal.index, "split": goal.split, "goal_x": goal.pose.x,
            "goal_y": goal.pose.y, "goal_yaw": goal.pose.yaw, "num_frames": num_frames}


def rejection_text(counts: dict) -> str:
    """``counts["rejections"]`` as one phrase."""
    return ", ".join(f"{k} {v}" for k, v in sorted(counts["rejections"].items())) or "none"

