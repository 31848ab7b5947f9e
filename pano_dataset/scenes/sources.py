"""What imported environments share: their options, source files, dataset names and the
conversion cache beside the source file."""

from __future__ import annotations

import os
import re
from dataclasses import asdict, dataclass
from pathlib import Path

from ..errors import PanoError, first_line
from ..paths import cache_dir

MESH_SUFFIXES = (".obj", ".glb", ".gltf", ".ply")
MAP_SUFFIXES = (".yaml", ".yml")
UP_AXES = ("z", "y")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,95}$")


@dataclass(frozen=True)
class ImportOptions:
    """How a file becomes a scene (the scene hash covers what each option changes)."""

    up_axis: str = "z"
    """The mesh's up axis: ``z``, or ``y`` (Habitat / Matterport GLB)."""
    scale: float = 1.0
    """Metres per mesh unit."""
    floor: int | None = None
    """The storey of a multi-storey mesh, 0 = lowest; None: the lowest (or ``floor_range``)."""
    floor_range: tuple[float, float] | None = None
    """(lo, hi) metres within which the floor surface lies, instead of ``floor``."""
    wall_height: float = 2.5
    """Metres of the walls a ROS map is extruded into."""

    def __post_init__(self) -> None:
        if self.up_axis not in UP_AXES:
            raise PanoError(f"--up-axis must be one of {', '.join(UP_AXES)}, "
                            f"got {self.up_axis!r}")
        for name in ("scale", "wall_height"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not 0 < value < 1e4:
                raise PanoError(f"--{name.replace('_', '-')} must be a positive number, "
                                f"got {value!r}")
        if self.floor is not None and self.floor < 0:
            raise PanoError(f"--floor must be a storey index >= 0 or LO:HI, got {self.floor}")
        if self.floor_range is not None and not self.floor_range[0] < self.floor_range[1]:
            raise PanoError(f"--floor LO:HI needs LO < HI, got {self.floor_range}")

    def to_dict(self) -> dict:
        return asdict(self)


def parse_floor(text: str | None) -> tuple[int | None, tuple[float, float] | None]:
    """``--floor``: ``N`` (storey index) or ``LO:HI`` (height range of the floor, metres)."""
    if text is None:
        return None, None
    try:
        if ":" in text:
            lo, hi = (float(v) for v in text.split(":"))
            return None, (lo, hi)
        return int(text), None
    except ValueError:
        raise PanoError(f"--floor must be a storey index (0 = lowest) or a height range LO:HI "
                        f"in metres, got {text!r}") from None


def is_path(env: str) -> bool:
    """True when ``--env`` names a file to import rather than a built-in environment."""
    return Path(env).suffix.lower() in MESH_SUFFIXES + MAP_SUFFIXES or os.sep in env


def dataset_name(path: Path) -> str:
    """The file's sanitized stem (``TEEsavR23oF.basis.glb`` -> ``TEEsavR23oF``)."""
    stem = path.name[:-len(path.suffix)] if path.suffix else path.name
    stem = re.sub(r"\.basis$", "", stem)
    name = re.sub(r"[^A-Za-z0-9_.-]+", "-", stem).strip("-._")[:96]
    return name or "scene"


def check_name(name: str) -> str:
    if not _NAME.match(name):
        raise PanoError(f"invalid --name {name!r}: use letters, digits, '-', '_' or '.', "
                        "starting with a letter or digit")
    return name


def cache_folder(path: Path, key: str) -> Path:
    """Where conversions of ``path`` go: ``.pano-cache/<stem>-<key>/`` beside it, or under
    pano's cache folder where the scene's folder is not writable."""
    name = f"{dataset_name(path)}-{key[:16]}"
    beside = path.parent / ".pano-cache"
    try:
        beside.mkdir(exist_ok=True)
        if os.access(beside, os.W_OK):
            return beside / name
    except OSError:
        pass
    return cache_dir() / "imports" / name


def debug() -> bool:
    """True under ``PANO_DEBUG=1`` (``pano-dataset --debug`` sets it): an exception caught in
    reading a user's file is then raised with its traceback, not turned into a one-line error
    or a fallback."""
    return os.environ.get("PANO_DEBUG", "") not in ("", "0")


def caught(exc: Exception) -> str:
    """One line describing an exception a library raised on a user's file (its type and the
    first line of its message); under ``debug()`` the exception is raised again instead."""
    if debug():
        raise exc
    return f"{type(exc).__name__}: {first_line(exc)}" if str(exc).strip() else type(exc).__name__


def check_file(path: Path) -> None:
    """Refuse a path that is not a readable file."""
    if not path.is_file():
        raise PanoError(f"{path}: no such file")
    if not os.access(path, os.R_OK):
        raise PanoError(f"{path}: not readable")
