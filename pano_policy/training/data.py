"""The datasets a training reads, as plain arrays: where they are, what their frames hold, and
the decoded frames of the autoencoder views (memory-mapped, decoded once).

Training reads pano's roots through their parquet files (Arrow), not item by item through
``LeRobotDataset``: the stock loader decodes and formats every row again for every epoch
(~150 items/s here), which would be most of a training's time.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from pano_dataset.atomic import partial_path
from pano_dataset.errors import PanoError
from pano_dataset.format.manifest import EPISODES, read_manifest
from pano_dataset.paths import cache_dir
from pano_dataset.read import arrays


@dataclass(frozen=True)
class Source:
    """One finished dataset root pano built, with its manifest."""

    root: Path
    manifest: dict

    @property
    def kind(self) -> str:
        return self.manifest["kind"]

    @property
    def env(self) -> str:
        return self.manifest["env"]

    @property
    def repo_id(self) -> str:
        return self.manifest["repo_id"]

    @property
    def version(self) -> str:
        return self.manifest["dataset_version"]

    @property
    def content_sha256(self) -> str:
        return self.manifest["content_sha256"]

    @property
    def resolution(self) -> int:
        return int(self.manifest["config"]["resolution"])

    @property
    def frames(self) -> int:
        return int(self.manifest["counts"]["frames"])

    @property
    def train_episodes(self) -> int:
        return int(self.manifest["counts"]["train_episodes"])

    def describe(self) -> dict:
        """What a model card and a training record say about the dataset."""
        return {"repo_id": self.repo_id, "kind": self.kind, "version": self.version,
                "content_sha256": self.content_sha256, "frames": self.frames,
                "episodes": int(self.manifest["counts"]["episodes"]),
                "train_episodes": self.train_episodes}

    def episodes(self) -> dict[str, np.ndarray]:
        """pano's per-episode table (``pano/episodes.parquet``), by column."""
        table = pq.read_table(self.root / EPISODES)
        return {name: table[name].to_numpy() for name in table.column_names}

    def column(self, name: str) -> np.ndarray:
        """A scalar or shape-(1,) column over every frame, in index order."""
        return arrays.column(self.root, name)

    def vectors(self, name: str) -> np.ndarray:
        """A vector column over every frame, (N, size), in index order."""
        return arrays.vectors(self.root, name)

    def map_images[T](self, fn: Callable[[np.ndarray, np.ndarray], T]) -> Iterator[T]:
        """``fn(rgb, depth)`` of each decoded batch, in index order, on every core
        (``arrays.map_images``)."""
        return arrays.map_images(self.root, fn)


def built_once(done: Path, build: Callable[[], None]) -> None:
    """``build()`` unless ``done`` exists: a cache written once however many processes train
    (accelerate's): the main process builds it while the others wait, then they find it."""
    from accelerate import PartialState

    with PartialState().main_process_first():
        if not done.is_file():
            build()


def open_source(root: Path, kind: str) -> Source:
    """The finished root at ``root``, which must hold ``kind``; a clear error otherwise."""
    manifest = read_manifest(root)
    if manifest is None or "content_sha256" not in manifest:
        raise PanoError(f"{root}: not a finished pano dataset (no pano/manifest.json); build "
                        f"it with pano-dataset build")
    if manifest.get("kind") != kind:
        raise PanoError(f"{root}: holds {manifest.get('kind')!r}, not {kind!r}")
    return Source(root, manifest)


def find_sources(data: Path, env: str, kinds: list[str]) -> dict[str, Source]:
    """The roots ``<data>/<env>-<kind>`` of each kind, all of one env and resolution."""
    missing = [k for k in kinds if not (data / f"{env}-{k}" / "pano" / "manifest.json").is_file()]
    if missing:
        have = sorted(p.name for p in data.glob(f"{env}-*") if p.is_dir()) if data.is_dir() else []
        raise PanoError(
            f"{data}: no {', '.join(f'{env}-{k}' for k in missing)} dataset (found: "
            f"{', '.join(have) or 'none'}); build it with: pano-dataset build --env {env}"
            + (f" --out {data}" if data.name != "pano" else ""))
    sources = {k: open_source(data / f"{env}-{k}", k) for k in kinds}
    sizes = {s.resolution for s in sources.values()}
    if len(sizes) > 1:
        raise PanoError(f"{data}: the {env} datasets have different resolutions "
                        f"({', '.join(f'{k} {s.resolution}' for k, s in sources.items())})")
    return sources


@dataclass(frozen=True)
class Frames:
    """Decoded frames of a root, memory-mapped: uint8 (N, H, W, 3) and uint16 (N, H, W) mm."""

    rgb: np.ndarray
    depth: np.ndarray


def decoded(source: Source, progress: bool = True) -> Frames:
    """The root's frames decoded once into ``<cache>/frames/<content hash>/`` (written to a
    ``.partial`` folder and renamed when complete), then memory-mapped."""
    folder = cache_dir() / "frames" / source.content_sha256
    built_once(folder / "done.json", lambda: _decode_into(source, folder, progress))
    return Frames(np.load(folder / "rgb.npy", mmap_mode="r"),
                  np.load(folder / "depth.npy", mmap_mode="r"))


def _decode_into(source: Source, folder: Path, progress: bool) -> None:
    from tqdm import tqdm

    tmp = partial_path(folder)
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    n, r = source.frames, source.resolution
    rgb = np.lib.format.open_memmap(tmp / "rgb.npy", "w+", np.uint8, (n, r, r, 3))
    depth = np.lib.format.open_memmap(tmp / "depth.npy", "w+", np.uint16, (n, r, r))
    at = 0
    with tqdm(total=n, desc=f"decode {source.root.name}", unit="frame", disable=not progress,
              leave=False) as bar:
        for colour, mm in source.map_images(lambda colour, mm: (colour, mm)):
            rgb[at:at + len(colour)], depth[at:at + len(colour)] = colour, mm
            at += len(colour)
            bar.update(len(colour))
    if at != n:
        raise PanoError(f"{source.root}: {at} frames in the data files, the manifest says {n}")
    rgb.flush()
    depth.flush()
    del rgb, depth
    (tmp / "done.json").write_text(json.dumps(source.describe()))
    shutil.rmtree(folder, ignore_errors=True)
    tmp.replace(folder)
