"""Sizes on disk: a folder's, and sizes as people read them (what build, info and the CLI
print)."""

from __future__ import annotations

from pathlib import Path


def dir_size(root: Path) -> int:
    """Bytes of every file below ``root``."""
    return sum(p.stat().st_size for p in Path(root).rglob("*") if p.is_file())


def human_size(n: float) -> str:
    """``n`` bytes in decimal units: 512 B, 13.4 MB, 1.7 GB."""
    for unit in ("B", "KB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return ""
