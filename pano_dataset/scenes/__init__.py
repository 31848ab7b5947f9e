"""Environments: the built-in procedural stand-ins for the paper's scans, by name."""

from __future__ import annotations

from functools import lru_cache

from ..errors import PanoError
from .procedural import GENERATOR_VERSION, FloorPlanSpec, generate
from .spec import Box, Door, Room, Scene

# The paper's environments (Stanford2D3DS area1/area2, Matterport3D house1/2/17): floor area
# inside the walls and room count as the paper lists them. These are procedural stand-ins.
BUILTIN: dict[str, FloorPlanSpec] = {
    s.name: s
    for s in (
        FloorPlanSpec("house2", area=66.0, rooms=6, aspect=1.3),
        FloorPlanSpec("house1", area=89.0, rooms=10, aspect=1.45),
        FloorPlanSpec("house17", area=220.0, rooms=14, aspect=1.6),
        FloorPlanSpec("area2", area=1031.0, rooms=31, aspect=1.8, corridors=2, loop=True),
        FloorPlanSpec("area1", area=786.0, rooms=40, aspect=1.7, corridors=2),
    )
}


def env_names() -> list[str]:
    return list(BUILTIN)


@lru_cache(maxsize=8)
def load_scene(name: str) -> Scene:
    """The built-in scene called ``name``; unknown names list the known ones."""
    spec = BUILTIN.get(name)
    if spec is None:
        raise PanoError(f"unknown env {name!r}; known envs: {', '.join(BUILTIN)}")
    return generate(spec)


__all__ = ["BUILTIN", "GENERATOR_VERSION", "Box", "Door", "FloorPlanSpec", "Room", "Scene",
           "env_names", "load_scene"]
