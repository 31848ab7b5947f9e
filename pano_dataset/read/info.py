"""``pano-dataset info PATH``: what a built root (or a folder of roots) holds, from its files."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import PanoError
from ..format.features import RGB
from ..format.manifest import read_manifest
from ..sizes import dir_size, human_size


def find_roots(path: Path) -> list[Path]:
    """``path`` itself if it is a dataset root (it has ``meta/info.json``), else the roots
    directly inside it, sorted (hidden folders, such as a build's ``.<root>.partial`` staging
    folder, are not roots)."""
    path = Path(path)
    if not path.exists():
        raise PanoError(f"{path}: no such file or folder")
    if (path / "meta" / "info.json").is_file():
        return [path]
    roots = sorted(p for p in path.iterdir()
                   if not p.name.startswith(".") and (p / "meta" / "info.json").is_file()) \
        if path.is_dir() else []
    if not roots:
        raise PanoError(f"{path}: not a dataset root (no meta/info.json) and holds none")
    return roots


def describe(root: Path) -> dict:
    """One root's kind, counts, splits, resolution, size, version and config."""
    try:
        info = json.loads((root / "meta" / "info.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise PanoError(f"{root / 'meta' / 'info.json'}: unreadable ({exc})") from None
    manifest = read_manifest(root) or {}
    image = info.get("features", {}).get(RGB, {})
    return {
        "root": str(root), "repo_id": manifest.get("repo_id"), "kind": manifest.get("kind"),
        "env": manifest.get("env"), "dataset_version": manifest.get("dataset_version"),
        "episodes": info.get("total_episodes"), "frames": info.get("total_frames"),
        "splits": info.get("splits", {}), "fps": info.get("fps"),
        "resolution": (image.get("shape") or [None])[0],
        "size_bytes": dir_size(root),
        "raw_logs": manifest.get("raw_logs", {}).get("files", 0),
        "seed": manifest.get("seed"), "config_sha256": manifest.get("config_sha256"),
        "content_sha256": manifest.get("content_sha256"), "command": manifest.get("command"),
        "config": manifest.get("config"), "pano": bool(manifest),
    }


def _split(splits: dict, name: str) -> int:
    a, _, b = splits.get(name, "0:0").partition(":")
    return int(b or 0) - int(a or 0)


def table(rows: list[dict]) -> str:
    """A Markdown table of ``describe`` rows."""
    lines = ["| root | kind | version | episodes | train / test | frames | res | raw logs "
             "| size | config |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        kind = r["kind"] or "(not built by pano)"
        lines.append(
            f"| {Path(r['root']).name} | {kind} | {r['dataset_version'] or '-'} | "
            f"{r['episodes']:,} | {_split(r['splits'], 'train'):,} / "
            f"{_split(r['splits'], 'test'):,} | {r['frames']:,} | {r['resolution']}² | "
            f"{r['raw_logs']:,} | {human_size(r['size_bytes'])} | "
            f"{(r['config_sha256'] or '-')[:12]} |")
    return "\n".join(lines)
