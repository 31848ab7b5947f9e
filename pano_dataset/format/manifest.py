"""pano's own files inside a dataset root (``pano/``): manifest, episode table, scene.

LeRobot's ``meta/`` and ``data/`` stay LeRobot's alone. The manifest holds a sha256 per file
(integrity) and a content sha256 (reproducibility): lerobot's writer puts a folder-dependent
fingerprint into parquet metadata and ``stats.json`` key order varies, so identical data does
not give identical bytes; the content hash is taken over decoded values instead.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: reading a manifest needs neither
    from ..scenes.spec import Scene
    from ..sim.navmap import NavMap

from ..atomic import atomic_write_text
from ..hashing import file_sha256, parquet_values_sha256

MANIFEST = "pano/manifest.json"
EPISODES = "pano/episodes.parquet"


def file_hashes(root: Path, known: dict[str, dict] | None = None,
                skip: tuple[str, ...] = ()) -> dict[str, str]:
    """sha256 of every file in the root but the manifest itself and paths starting with one of
    ``skip``, by relative path (taken from ``known`` where a writer already reported it)."""
    known = known or {}
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if p.is_file() and rel != MANIFEST and not rel.startswith(skip):
            out[rel] = known[rel]["sha256"] if rel in known else file_sha256(p)
    return out


def _canonical(value):
    """JSON values with floats rounded to 9 significant digits (summation-order noise)."""
    if isinstance(value, dict):
        return {k: _canonical(value[k]) for k in sorted(value)}
    if isinstance(value, list):
        return [_canonical(v) for v in value]
    if isinstance(value, float):
        return float(f"{value:.9g}")
    return value


def content_sha256(root: Path, known: dict[str, dict] | None = None) -> str:
    """Hash of what the dataset says: LeRobot metadata values, raw logs (byte-deterministic),
    frame values and pano's tables. ``known``: digests already taken of some files
    (``{"sha256", "values_sha256"}`` by relative path, as the workers that wrote them report)."""
    known = known or {}
    h = hashlib.sha256()
    for rel in ("meta/info.json", "meta/stats.json"):
        h.update(json.dumps(_canonical(json.loads((root / rel).read_text())),
                            sort_keys=True).encode())
    for path in sorted(root.glob("raw/*.mcap")):
        rel = path.relative_to(root).as_posix()
        h.update(path.name.encode())
        h.update((known[rel]["sha256"] if rel in known else file_sha256(path)).encode())
    files = sorted(root.glob("data/**/*.parquet")) + sorted(root.glob("meta/**/*.parquet"))
    files.append(root / EPISODES)
    for path in files:
        rel = path.relative_to(root).as_posix()
        h.update((known[rel]["values_sha256"] if rel in known
                  else parquet_values_sha256(path)).encode())
    return h.hexdigest()


def write_episodes(root: Path, rows: list[dict]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist([{"episode_index": k, **r} for k, r in enumerate(rows)])
    (root / "pano").mkdir(parents=True, exist_ok=True)
    pq.write_table(table, root / EPISODES)


def write_scene(root: Path, scene: Scene, navmap: NavMap) -> None:
    """The scene spec and the 1 cm occupancy map (ROS map_server PNG + YAML)."""
    import cv2

    folder = root / "pano" / "scene"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "scene.json").write_text(json.dumps(scene.to_dict(), sort_keys=True))
    img = np.where(navmap.blocked, 0, 254).astype(np.uint8)[::-1]  # row 0 = top (max y)
    cv2.imwrite(str(folder / "navmap.png"), img)
    (folder / "navmap.yaml").write_text(
        "image: navmap.png\n"
        f"resolution: {navmap.resolution}\n"
        f"origin: [{navmap.origin[0]:.4f}, {navmap.origin[1]:.4f}, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n"
        "# 0: an obstacle in the robot's height band, or no floor; 254: open floor\n")


def write_manifest(root: Path, manifest: dict, known: dict[str, dict] | None = None,
                   skip: tuple[str, ...] = ()) -> None:
    """The manifest, with every file's sha256 (but those of ``skip``: a build's bookkeeping,
    removed before the root is published) and the content hash, written last."""
    manifest = {**manifest, "files": file_hashes(root, known, skip),
                "content_sha256": content_sha256(root, known)}
    atomic_write_text(root / MANIFEST, json.dumps(manifest, indent=2, sort_keys=True))


def read_manifest(root: Path) -> dict | None:
    path = root / MANIFEST
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError:
        return None
