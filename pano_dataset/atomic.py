"""Files and folders that are whole or absent: written under a ``.partial`` name beside their
final one and renamed only when complete, so a killed job never leaves one that looks finished
(and a resumed one knows what to redo). The one naming rule for pano's datasets, caches,
checkpoints and models."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

PARTIAL = ".partial"
"""The suffix of everything still being written."""


def partial_path(path: Path) -> Path:
    """Where ``path`` (a file or a folder) is written before its rename: ``<name>.partial``."""
    return path.with_name(path.name + PARTIAL)


def is_partial(path: Path) -> bool:
    return path.name.endswith(PARTIAL)


def atomic_write(path: Path, write: Callable[[str], object]) -> None:
    """Write the file ``path`` through ``write(tmp_name)`` and a rename, so it is whole or
    absent. The temporary name is unique (``<name>.<random>.partial``), so two processes
    writing the same file (a shared cache) never mix their bytes; it gets the permissions a
    plain ``open`` gives (``mkstemp`` makes its file owner-only)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=PARTIAL)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_text(path: Path, text: str) -> None:
    """``path.write_text(text)``, whole or absent."""
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))
