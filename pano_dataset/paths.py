"""Where pano keeps derived files that can always be rebuilt (scene meshes, textures)."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    """``$PANO_CACHE_DIR``, else ``$XDG_CACHE_HOME/pano``, else ``~/.cache/pano``."""
    env = os.environ.get("PANO_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pano"
