"""Environments: the built-in procedural stand-ins for the paper's scans, by name, and
imported ones (mesh scans, ROS maps), by path."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from ..errors import PanoError
from .imported import MeshScene
from .procedural import GENERATOR_VERSION, FloorPlanSpec, generate
from .sources import MAP_SUFFIXES, MESH_SUFFIXES, ImportOptions, check_name, dataset_name, is_path
from .spec import Box, Door, Room, Scene

SceneLike = Scene | MeshScene  # what the simulator and the navigation map take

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
        raise PanoError(f"unknown env {name!r}; known envs: {', '.join(BUILTIN)} "
                        f"(or a file: {', '.join(MESH_SUFFIXES + MAP_SUFFIXES[:1])})")
    return generate(spec)


def env_name(env: str, name: str | None = None) -> str:
    """The dataset name of ``--env``: a built-in's name, ``--name``, or the file's stem."""
    if name is not None:
        return check_name(name)
    return dataset_name(Path(env)) if is_path(env) else env


@lru_cache(maxsize=4)
def open_env(env: str, options: ImportOptions | None = None, name: str | None = None
             ) -> SceneLike:
    """The scene of ``--env``: a built-in by name, or a mesh scan / ROS map by path (its
    import options apply; options given for a built-in are refused)."""
    if not is_path(env):
        if options is not None and options != ImportOptions():
            raise PanoError(f"import options (--up-axis, --scale, --floor, --wall-height) "
                            f"apply to imported files only, not to the built-in {env!r}")
        return load_scene(env)
    path = Path(env)
    options = options or ImportOptions()
    suffix = path.suffix.lower()
    if suffix in MESH_SUFFIXES:
        from .imported import load_mesh

        return load_mesh(path, options, env_name(env, name))
    if suffix in MAP_SUFFIXES:
        from .rosmap import load_rosmap

        return load_rosmap(path, options, env_name(env, name))
    raise PanoError(f"{path}: unknown file type {suffix or '(none)'}; an env is a built-in name "
                    f"({', '.join(BUILTIN)}) or a {', '.join(MESH_SUFFIXES + MAP_SUFFIXES)} file")


__all__ = ["BUILTIN", "GENERATOR_VERSION", "Box", "Door", "FloorPlanSpec", "ImportOptions",
           "MeshScene", "Room", "Scene", "SceneLike", "env_name", "env_names", "load_scene",
           "open_env"]
