"""The work a build hands to its process pool: plan a goal's trajectories, render episodes.

Every job depends only on the config and its goal (each goal draws from its own seeded
generator), never on which worker runs it or how many there are. A worker keeps the scene,
map and simulator of the current config between jobs.
"""

from __future__ import annotations

import functools
import json
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import PLANNER, BuildConfig
from .errors import PanoError
from .expert import Trajectory, expert_trajectories
from .features import ACTION_NAMES, FRAME_NS, frame, trajectory_frame
from .goals import Goal, sample_goals
from .navmap import NavMap
from .rawlog import RawLogWriter
from .scenes import load_scene
from .simulator import Simulator, panorama_poses

_STREAM_GOALS, _STREAM_STARTS = 1, 2  # seed streams: np.random.default_rng([seed, stream, ...])
_world: dict = {}


def starts_rng(config: BuildConfig, goal_index: int) -> np.random.Generator:
    """The generator of goal ``goal_index``'s trajectory starts."""
    return np.random.default_rng([config.seed, _STREAM_STARTS, goal_index])


def goal_set(config: BuildConfig, navmap: NavMap) -> list[Goal]:
    """The environment's goal set: the same for every kind built from this config."""
    return sample_goals(navmap, config.goals, np.random.default_rng([config.seed, _STREAM_GOALS]))


@functools.lru_cache(maxsize=2)
def scene_and_map(env: str, robot):
    """The env's scene and navigation map for this robot (cached per process); a robot that
    fits nowhere is refused here."""
    scene = load_scene(env)
    navmap = NavMap.from_scene(scene, robot)
    if navmap.free_area < 1.0:
        raise PanoError(f"a robot of {robot.base_diameter} m diameter fits in only "
                        f"{navmap.free_area:.2f} m² of {env}: nothing to navigate")
    return scene, navmap


def world(config: BuildConfig) -> tuple:
    """(scene, navmap, simulator, goals) of this config in this process, built once."""
    key = (config.env, config.scene_sha256, config.robot, config.resolution, config.renderer,
           config.seed, config.goals)
    if _world.get("key") != key:
        if "sim" in _world:
            _world["sim"].close()
        scene, navmap = scene_and_map(config.env, config.robot)
        sim = Simulator(scene, config.robot, resolution=config.resolution,
                        renderer=config.renderer)
        _world.update(key=key, scene=scene, navmap=navmap, sim=sim,
                      goals=goal_set(config, navmap))
    return _world["scene"], _world["navmap"], _world["sim"], _world["goals"]


@dataclass(frozen=True)
class GoalPlan:
    """A goal's executed (not yet rendered) trajectories and why candidates were rejected."""

    goal: int
    trajectories: list[Trajectory]
    rejections: Counter


def plan_goal(config: BuildConfig, g: int) -> GoalPlan:
    _, navmap, sim, goals = world(config)
    rejections: Counter = Counter()
    trajectories = expert_trajectories(sim, navmap, goals[g], config.episodes_per_goal()[g],
                                       starts_rng(config, g), rejections,
                                       factor=PLANNER["factor"])
    return GoalPlan(g, trajectories, rejections)


def raw_metadata(config: BuildConfig) -> dict[str, dict[str, str]]:
    """MCAP metadata every raw log of this build carries."""
    from . import __version__

    return {"pano": {"env": config.env, "seed": str(config.seed), "generator": __version__,
                     "scene_sha256": config.scene_sha256, "resolution": str(config.resolution),
                     "robot": json.dumps(config.robot.to_dict(), sort_keys=True)}}


def open_raw_log(config: BuildConfig, path: Path) -> RawLogWriter:
    """A raw log with this build's metadata and, once, its map (no simulator needed)."""
    _, navmap = scene_and_map(config.env, config.robot)
    log = RawLogWriter(path, raw_metadata(config), config.resolution, config.robot.fov_deg,
                       config.robot.camera_height)
    log.write_map(0, navmap.blocked, navmap.origin, navmap.resolution)
    return log


def render_trajectory(config: BuildConfig, job: tuple[int, Trajectory, Path | None]
                      ) -> list[dict]:
    """The LeRobot frames of episode ``index`` (the view before each action, and the action);
    with a raw folder, its MCAP log too."""
    index, t, raw = job
    _, _, sim, _ = world(config)
    views = [sim.render(pose) for pose in t.poses]
    if raw is not None:
        with open_raw_log(config, raw / f"episode-{index:06d}.mcap") as log:
            log.add_metadata("episode", {"index": str(index), "goal_index": str(t.goal.index),
                                         "split": t.goal.split})
            log.write_plan(0, t.plan)
            for k, (pose, a, view) in enumerate(zip(t.poses, t.actions, views, strict=True)):
                log.write_frame(k * FRAME_NS, pose, view.rgb, view.depth,
                                ACTION_NAMES[int(a)], t.goal.pose)
    return [trajectory_frame(view.rgb, view.depth, pose, int(a), t.goal.index, t.goal.pose)
            for pose, a, view in zip(t.poses, t.actions, views, strict=True)]


def render_panorama(config: BuildConfig, g: int) -> list[dict]:
    """The 8 LeRobot frames of goal ``g``'s panorama (view 0 at the goal's heading)."""
    _, _, sim, goals = world(config)
    gi = np.array([g], np.int64)
    views = [(pose, sim.render(pose)) for pose in panorama_poses(goals[g].pose)]
    return [frame(view.rgb, view.depth, pose, **{"goal.index": gi,
                                                 "view.index": np.array([v], np.int64)})
            for v, (pose, view) in enumerate(views)]
