"""What an evaluation runs in: the scene, its navigation map, a simulator, the planner, and the
goal set the models were trained on — opened from the environment's panoramas dataset (so the
robot, camera and resolution are the data's) or, for a bare Gymnasium env, from its name."""

from __future__ import annotations

import functools
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pano_dataset.errors import PanoError
from pano_dataset.expert.goals import Goal
from pano_dataset.expert.planner import PLANNER, PlannerParams
from pano_dataset.expert.trajectories import ExpertError, expert_trajectories
from pano_dataset.format.manifest import EPISODES, read_manifest
from pano_dataset.scenes import ImportOptions, SceneLike, env_name, open_env
from pano_dataset.sim.navmap import NavMap
from pano_dataset.sim.pose import Pose2D
from pano_dataset.sim.robot import RobotConfig
from pano_dataset.sim.simulator import Simulator
from pano_policy.evaluation.episodes import (
    MAX_GOAL_DRAWS,
    Episode,
    EpisodeSet,
    GoalSet,
    default_step_limit,
)

PANORAMAS = "panoramas"


@dataclass
class EvalWorld:
    """One environment at one resolution, with the goal set (empty for a bare env)."""

    env: str
    scene: SceneLike
    navmap: NavMap
    sim: Simulator
    goal_set: GoalSet = field(default_factory=lambda: GoalSet([]))
    planner: PlannerParams = PLANNER

    @property
    def source(self) -> str | None:
        return self.scene.source["path"] if self.scene.source else None

    def check_episodes(self, episodes: EpisodeSet) -> None:
        """Refuse episodes made for another environment, scene, robot or resolution."""
        if episodes.env != self.env:
            raise PanoError(f"the episodes are for env {episodes.env!r}, not {self.env!r}")
        if episodes.scene_sha256 != self.scene.sha256:
            raise PanoError(f"the episodes were made on another {self.env} scene (sha256 "
                            f"{episodes.scene_sha256[:12]}, this one {self.scene.sha256[:12]})")
        if episodes.resolution != self.sim.resolution or episodes.robot != self.sim.robot:
            raise PanoError(f"the episodes are for {episodes.resolution}² frames and their own "
                            f"robot; this env renders {self.sim.resolution}² with another")

    def draw_goal(self, rng: np.random.Generator) -> Pose2D:
        """A random episode's goal: anywhere free."""
        (pose,) = self.navmap.sample_poses(rng, 1)
        return pose

    def sample_episode(self, rng: np.random.Generator, step_limit: int | None = None
                       ) -> Episode:
        """A goal (``draw_goal``) and a start the expert can drive from (the episode file's
        rule), drawn from ``rng``."""
        for _ in range(MAX_GOAL_DRAWS):
            pose = self.draw_goal(rng)
            try:
                (traj,) = expert_trajectories(self.sim, self.navmap, Goal(-1, pose, "fresh"), 1,
                                              rng, Counter(), self.planner)
            except ExpertError:
                continue
            return Episode(0, traj.start, pose, step_limit or default_step_limit(self.navmap),
                           traj.geodesic, traj.plan_length, self.goal_set.nearest_train(pose))
        raise PanoError(f"{self.env}: no goal with a drivable start in {MAX_GOAL_DRAWS} draws")


@functools.lru_cache(maxsize=2)
def _scene_and_map(env: str, options: ImportOptions | None, name: str | None,
                   robot: RobotConfig) -> tuple[SceneLike, NavMap]:
    scene = open_env(env, options, name)
    navmap = NavMap.from_scene(scene, robot)
    navmap.require_room(env, robot)
    return scene, navmap


def open_world(env: str, robot: RobotConfig | None = None, resolution: int = 64,
               renderer: str = "auto", options: ImportOptions | None = None,
               name: str | None = None, goal_set: GoalSet | None = None) -> EvalWorld:
    """The world of ``env`` (a built-in name or a file's path) in this process."""
    robot = robot or RobotConfig()
    scene, navmap = _scene_and_map(env, options, name, robot)
    sim = Simulator(scene, robot, resolution=resolution, renderer=renderer)
    return EvalWorld(env_name(env, name), scene, navmap, sim, goal_set or GoalSet([]))


def panoramas_root(data: Path, env: str) -> Path:
    """``<data>/<env>-panoramas``, where ``pano-dataset build`` puts the goal set."""
    return Path(data) / f"{env}-{PANORAMAS}"


def read_goal_set(root: Path) -> tuple[GoalSet, dict]:
    """The goal set of a panoramas dataset and its manifest; a clear error for a missing or
    foreign root."""
    import pyarrow.parquet as pq

    manifest = read_manifest(root)
    if manifest is None or manifest.get("kind") != PANORAMAS:
        raise PanoError(f"{root}: no panoramas dataset (the goal set an evaluation keeps its "
                        f"goals apart from); build it with pano-dataset build --env "
                        f"{root.name.removesuffix('-' + PANORAMAS)}")
    rows = pq.read_table(root / EPISODES).to_pylist()
    goals = [Goal(int(r["goal_index"]), Pose2D(r["goal_x"], r["goal_y"], r["goal_yaw"]),
                  r["split"]) for r in rows]
    return GoalSet(goals, manifest["content_sha256"]), manifest


def world_from_dataset(data: Path, env: str, renderer: str = "auto") -> EvalWorld:
    """The world the datasets of ``env`` under ``data`` were built in: their scene (a built-in
    by name, an imported file by its recorded path and options), robot and resolution, with
    their goal set."""
    root = panoramas_root(data, env)
    goal_set, manifest = read_goal_set(root)
    config, source = manifest["config"], manifest.get("scene_source") or {}
    robot = RobotConfig.from_dict(config["robot"])
    if source.get("format", "builtin") == "builtin":
        path, options, name = env, None, None
    else:
        path, name = source["path"], env
        options = ImportOptions(**{k: tuple(v) if k == "floor_range" and v else v
                                   for k, v in source["options"].items()})
    world = open_world(path, robot, int(config["resolution"]), renderer, options, name,
                       goal_set)
    if world.scene.sha256 != manifest["scene_sha256"]:
        raise PanoError(f"{root}: built on another {env} scene than the one found now (sha256 "
                        f"{manifest['scene_sha256'][:12]} vs {world.scene.sha256[:12]})")
    return world
