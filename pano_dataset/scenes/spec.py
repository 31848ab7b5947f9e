"""Plain data describing a scene: rooms, doors and textured boxes, and its content hash."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

from .textures import Material

Rect = tuple[float, float, float, float]  # x0, y0, x1, y1 in metres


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
class Scene:
    """Everything needed to simulate and render a built-in (or imported) environment."""

    name: str
    rooms: list[Room]
    doors: list[Door]
    boxes: list[Box]
    materials: list[Material]
    wall_height: float
    bounds: Rect
    generator: str
    extra: dict = field(default_factory=dict)

    @property
    def floor_area(self) -> float:
        """Floor inside the walls (m²): rooms, corridors and door openings; furniture included."""
        return sum(r.area for r in self.rooms) + sum(d.width * d.wall_thickness for d in self.doors)

    @property
    def source(self) -> dict:
        """Where the scene came from and its licence, for manifests and dataset cards (the
        built-ins are pano's own, generated from their names)."""
        return {"type": "built-in", "generator": self.generator, "license": "Apache-2.0"}

    @property
    def room_count(self) -> int:
        return sum(1 for r in self.rooms if r.kind == "room")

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
        }

    @property
    def sha256(self) -> str:
        """Content hash of the scene description (geometry, texture recipes, generator version)."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def boxes_array(self, kinds: tuple[str, ...] | None = None) -> np.ndarray:
        """The boxes' corners as an (N, 6) float array [x0, y0, z0, x1, y1, z1]."""
        rows = [(*b.lo, *b.hi) for b in self.boxes if kinds is None or b.kind in kinds]
        return np.array(rows, dtype=np.float64).reshape(-1, 6)
