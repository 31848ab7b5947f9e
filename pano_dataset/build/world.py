"""What every job of a build works in: the scene, its navigation map, a simulator and the goal
set, built once per worker process; and the seed streams every random choice draws from.

Every random choice draws from ``np.random.default_rng([seed, stream, *keys])``: its own
stream (a constant below, one per use) and keys (a goal, an episode), so it depends only on
the config and what it is for, never on which worker runs it or how many there are.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..errors import PanoError
from ..expert.goals import Goal, sample_goals
from ..scenes import SceneLike, open_env
from ..sim.navmap import NavMap
from ..sim.simulator import Simulator
from .config import BuildConfig

# seed streams (keys): the goal set; a goal's trajectory starts (goal); an autoencoder
# episode's views (episode); a goal's pairs (goal); the estimate's probe views; the dry
# sample of the room check
STREAM_GOALS, STREAM_STARTS, STREAM_VIEWS, STREAM_PAIRS, STREAM_PROBE, STREAM_ROOM = (
    1, 2, 3, 4, 99, 98)


def seeded(config: BuildConfig, stream: int, *keys: int) -> np.random.Generator:
    """The generator of one random choice: ``stream`` (a ``STREAM_*``), then its keys."""
    return np.random.default_rng([config.seed, stream, *keys])


@dataclass(frozen=True)
class World:
    """A config's scene, navigation map, simulator and goal set in this process."""

    scene: SceneLike
    navmap: NavMap
    sim: Simulator
    goals: list[Goal]


def scene_and_map(config: BuildConfig) -> tuple[SceneLike, NavMap]:
    """The config's scene and navigation map (cached per process); a robot that fits nowhere,
    or an imported file changed since the config was made, is refused here."""
    scene, navmap = _scene_and_map(config.scene_args(), config.robot)
    if scene.sha256 != config.scene_sha256:
        raise PanoError(f"{config.source or config.env}: the scene changed (its hash is not the "
                        "build's); run the command again")
    return scene, navmap


@functools.lru_cache(maxsize=2)
def _scene_and_map(args: tuple, robot) -> tuple[SceneLike, NavMap]:
    scene = open_env(*args)
    navmap = NavMap.from_scene(scene, robot)
    navmap.require_room(scene.source["path"] if scene.source else args[0], robot)
    return scene, navmap


def goal_set(config: BuildConfig, navmap: NavMap) -> list[Goal]:
    """The environment's goal set: the same for every kind built from this config."""
    return sample_goals(navmap, config.goals, seeded(config, STREAM_GOALS))


_world: dict = {}


def world(config: BuildConfig) -> World:
    """This config's ``World`` in this process, built once (a new config closes the old
    simulator)."""
    key = (config.scene_args(), config.scene_sha256, config.robot, config.resolution,
           config.renderer, config.seed, config.goals)
    if _world.get("key") != key:
        if "world" in _world:
            _world["world"].sim.close()
        scene, navmap = scene_and_map(config)
        sim = Simulator(scene, config.robot, resolution=config.resolution,
                        renderer=config.renderer)
        _world.update(key=key, world=World(scene, navmap, sim, goal_set(config, navmap)))
    return _world["world"]
