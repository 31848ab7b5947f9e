"""Plain data describing a scene: rooms, doors and textured boxes, and its content hash."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..hashing import json_sha256
from .textures import Material

Rect = tuple[float, float, float, float]  # x0, y0, x1, y1 in metres
LOCAL = ("path", "cache")  # where an imported scene's files are: not part of its hash


@dataclass(frozen=True)
class Box:
    """An axis-aligned box: ``lo``/``hi`` corners (m), material index, what it is, the texture
    period in metres (how often the material's tile repeats on its faces) and which faces to
    draw (e.g. ``"+z"`` for a floor slab)."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    material: int
    kind: str  # floor | ceiling | wall | lintel | furniture | picture
    period: float = 1.0
    faces: str = "+x-x+y-y+z-z"  # the faces that can ever be seen; hidden ones are not meshed

    def to_list(self) -> list:
        return [*(round(v, 5) for v in self.lo), *(round(v, 5) for v in self.hi),
                self.material, self.kind, self.period, self.faces]


@dataclass(frozen=True)
class Room:
    """A room or corridor: its floor inside the walls, as a rectangle."""

    name: str
    kind: str  # room | corridor
    interior: Rect

    @property
    def area(self) -> float:
        x0, y0, x1, y1 = self.interior
        return (x1 - x0) * (y1 - y0)


@dataclass(frozen=True)
class Door:
    """An opening in a wall: centre on the wall line, clear width (m), wall axis and the two
    rooms it joins (indices into ``Scene.rooms``). A passage is an opening as wide as the
    corridors it joins, with no lintel."""

    center: tuple[float, float]
    width: float
    axis: str  # "x": the wall runs along x (door crossed along y), "y": the other way
    rooms: tuple[int, int]
    wall_thickness: float
    passage: bool = False


@dataclass
class Occupancy:
    """A scene rasterized for the navigation map: cell ``[i, j]`` covers
    ``x in [ox + j*res, ...)``, ``y in [oy + i*res, ...)``; ``floor`` where the robot is
    supported, ``blocked`` where something is in its height band."""

    origin: tuple[float, float]
    resolution: float
    floor: np.ndarray  # bool (H, W)
    blocked: np.ndarray  # bool (H, W)

    @property
    def solid(self) -> np.ndarray:
        """Where the robot may not be: an obstacle, or no floor."""
        return self.blocked | ~self.floor


@dataclass
class Scene:
    """Everything needed to simulate and render a built-in environment, or an imported ROS
    map (both are boxes)."""

    name: str
    rooms: list[Room]
    doors: list[Door]
    boxes: list[Box]
    materials: list[Material]
    wall_height: float
    bounds: Rect
    generator: str
    extra: dict = field(default_factory=dict)
    source: dict | None = None  # an imported scene's origin: path, format, sha256, options

    @property
    def floor_area(self) -> float:
        """Floor inside the walls (m²): rooms, corridors and door openings; furniture included."""
        return sum(r.area for r in self.rooms) + sum(d.width * d.wall_thickness for d in self.doors)

    @property
    def room_count(self) -> int:
        return sum(1 for r in self.rooms if r.kind == "room")

    @property
    def caption(self) -> str:
        """One line describing the scene (the title of ``pano-dataset show``)."""
        if self.source is not None:
            return f"{self.name}: {self.extra.get('summary', self.source['format'])}"
        return (f"{self.name}: {self.floor_area:.0f} m², {self.room_count} rooms, "
                f"{len(self.doors)} doors (orange: narrow < 1 m)")

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "generator": self.generator,
            "wall_height": self.wall_height,
            "bounds": [round(v, 5) for v in self.bounds],
            "rooms": [[r.name, r.kind, [round(v, 5) for v in r.interior]] for r in self.rooms],
            "doors": [[[round(v, 5) for v in d.center], round(d.width, 5), d.axis, list(d.rooms),
                       d.wall_thickness, d.passage] for d in self.doors],
            "materials": [m.to_dict() for m in self.materials],
            "boxes": [b.to_list() for b in self.boxes],
            "extra": self.extra,
        } | ({"source": {k: v for k, v in self.source.items() if k not in LOCAL}}
             if self.source is not None else {})

    @property
    def sha256(self) -> str:
        """Content hash of the scene description (geometry, texture recipes, generator version;
        an imported scene's source hashes and options, not its path)."""
        return json_sha256(self.to_dict())

    def occupancy(self, z_lo: float, z_hi: float, resolution: float) -> Occupancy:
        """Floors give support, boxes overlapping the band ``z_lo < z < z_hi`` block."""
        x0, y0, x1, y1 = self.bounds
        pad = 0.5
        origin = (x0 - pad, y0 - pad)
        w = int(math.ceil((x1 - x0 + 2 * pad) / resolution))
        h = int(math.ceil((y1 - y0 + 2 * pad) / resolution))
        floor = np.zeros((h, w), bool)
        blocked = np.zeros((h, w), bool)
        for b in self.boxes:
            if b.kind == "floor":
                target = floor
            elif b.lo[2] < z_hi and b.hi[2] > z_lo:
                target = blocked
            else:
                continue
            i0, i1, j0, j1 = _cells_overlapping(b.lo, b.hi, origin, resolution, (h, w))
            target[i0:i1, j0:j1] = True
        return Occupancy(origin, resolution, floor, blocked)

    def boxes_array(self, kinds: tuple[str, ...] | None = None) -> np.ndarray:
        """The boxes' corners as an (N, 6) float array [x0, y0, z0, x1, y1, z1]."""
        rows = [(*b.lo, *b.hi) for b in self.boxes if kinds is None or b.kind in kinds]
        return np.array(rows, dtype=np.float64).reshape(-1, 6)


def _cells_overlapping(lo, hi, origin, res, shape) -> tuple[int, int, int, int]:
    """Index ranges of the cells a box footprint overlaps (touching an edge does not count)."""
    j0 = math.floor((lo[0] - origin[0]) / res + 1e-6)
    j1 = math.ceil((hi[0] - origin[0]) / res - 1e-6)
    i0 = math.floor((lo[1] - origin[1]) / res + 1e-6)
    i1 = math.ceil((hi[1] - origin[1]) / res - 1e-6)
    h, w = shape
    return max(i0, 0), min(i1, h), max(j0, 0), min(j1, w)
