"""The work a build hands to its executor: plan a goal's trajectories; render and write a
shard (its data file, its raw logs, then its record).

Every job depends only on the config and its goal or shard (each goal draws from its own
seeded generator), never on which worker runs it or how many there are. A worker keeps the
scene, map and simulator of the current config between jobs.
"""

from __future__ import annotations

import functools
import json
import os
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import PLANNER, VIEW_TEST_FRACTION, BuildConfig
from ..errors import PanoError
from ..expert.trajectories import Trajectory, expert_trajectories
from ..format.features import (
    ACTION_NAMES,
    FRAME_NS,
    PAIR_KINDS,
    frame,
    pair_values,
    panorama_values,
    png_bytes,
    trajectory_frame,
)
from ..expert.goals import Goal, sample_goals, split_counts
from ..sim.navmap import NavMap
from ..expert.pairs import pair_episodes, sample_pairs
from ..sim.pose import Pose2D
from ..format.rawlog import RawLogWriter
from ..scenes import open_env
from .shards import Shard, episode_shards, panorama_shards, plan_path, summary, write_record
from ..sim.simulator import Action, Simulator, panorama_poses
from ..sizes import file_sha256
from ..format.writer import DataFile

# seed streams: np.random.default_rng([seed, stream, ...])
_STREAM_GOALS, _STREAM_STARTS, _STREAM_VIEWS, _STREAM_PAIRS = 1, 2, 3, 4
_world: dict = {}


def starts_rng(config: BuildConfig, goal_index: int) -> np.random.Generator:
    """The generator of goal ``goal_index``'s trajectory starts."""
    return np.random.default_rng([config.seed, _STREAM_STARTS, goal_index])


def views_rng(config: BuildConfig, episode: int) -> np.random.Generator:
    """The generator of autoencoder episode ``episode``'s view poses."""
    return np.random.default_rng([config.seed, _STREAM_VIEWS, episode])


def pairs_rng(config: BuildConfig, goal_index: int) -> np.random.Generator:
    """The generator of goal ``goal_index``'s pairs."""
    return np.random.default_rng([config.seed, _STREAM_PAIRS, goal_index])


def goal_set(config: BuildConfig, navmap: NavMap) -> list[Goal]:
    """The environment's goal set: the same for every kind built from this config."""
    return sample_goals(navmap, config.goals, np.random.default_rng([config.seed, _STREAM_GOALS]))


def scene_and_map(config: BuildConfig):
    """The config's scene and navigation map (cached per process); a robot that fits nowhere,
    or an imported file changed since the config was made, is refused here."""
    scene, navmap = _scene_and_map(config.scene_args(), config.robot)
    if scene.sha256 != config.scene_sha256:
        raise PanoError(f"{config.source or config.env}: the scene changed (its hash is not the "
                        "build's); run the command again")
    return scene, navmap


@functools.lru_cache(maxsize=2)
def _scene_and_map(args: tuple, robot):
    scene = open_env(*args)
    navmap = NavMap.from_scene(scene, robot)
    navmap.require_room(scene.source["path"] if scene.source else args[0], robot)
    return scene, navmap


def world(config: BuildConfig) -> tuple:
    """(scene, navmap, simulator, goals) of this config in this process, built once."""
    key = (config.scene_args(), config.scene_sha256, config.robot, config.resolution,
           config.renderer, config.seed, config.goals)
    if _world.get("key") != key:
        if "sim" in _world:
            _world["sim"].close()
        scene, navmap = scene_and_map(config)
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
    seconds: float = 0.0  # the worker time planning took

    @property
    def frames(self) -> int:
        return sum(len(t.actions) for t in self.trajectories)

    def save(self, path: Path) -> None:
        """As an ``.npz`` of plain arrays (no pickle), written as ``.partial`` then renamed."""
        ts = self.trajectories
        arrays = {
            "poses": np.array([(p.x, p.y, p.yaw) for t in ts for p in t.poses], np.float64),
            "actions": np.array([int(a) for t in ts for a in t.actions], np.int8),
            "lengths": np.array([len(t.actions) for t in ts], np.int64),
            "ends": np.array([(t.end.x, t.end.y, t.end.yaw) for t in ts],
                             np.float64).reshape(-1, 3),
            "scalars": np.array([[t.geodesic, t.plan_length, t.retries] for t in ts],
                                np.float64).reshape(-1, 3),
            "plans": np.concatenate([t.plan for t in ts]) if ts else np.zeros((0, 2)),
            "plan_lengths": np.array([len(t.plan) for t in ts], np.int64),
            "rejections": np.array(json.dumps(dict(self.rejections))),
            "seconds": np.array(self.seconds, np.float64),
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".partial")
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: Path, goal: Goal) -> GoalPlan:
        with np.load(path, allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
        cuts = np.cumsum(a["lengths"])[:-1]
        plan_cuts = np.cumsum(a["plan_lengths"])[:-1]
        trajectories = [
            Trajectory(goal, [Pose2D.from_array(p) for p in poses],
                       [Action(int(x)) for x in actions], Pose2D.from_array(end),
                       float(geodesic), float(plan_length), int(retries), plan)
            for poses, actions, end, (geodesic, plan_length, retries), plan in zip(
                np.split(a["poses"], cuts), np.split(a["actions"], cuts), a["ends"],
                a["scalars"], np.split(a["plans"], plan_cuts), strict=True)
        ] if len(a["lengths"]) else []
        return cls(goal.index, trajectories, Counter(json.loads(str(a["rejections"]))),
                   float(a["seconds"]))


def plan_goal(config: BuildConfig, g: int, staging: Path | None = None) -> GoalPlan | int:
    """Goal ``g``'s trajectories, planned and executed; with ``staging``, saved there for its
    shard's render job and only their frame count returned (jobs pass files, not big
    arguments: a broken pool cannot then hang on a full pipe)."""
    _, navmap, sim, goals = world(config)
    t0 = time.perf_counter()  # the world is built once per worker: not counted
    rejections: Counter = Counter()
    trajectories = expert_trajectories(sim, navmap, goals[g], config.episodes_per_goal()[g],
                                       starts_rng(config, g), rejections,
                                       factor=PLANNER["factor"])
    plan = GoalPlan(g, trajectories, rejections, time.perf_counter() - t0)
    if staging is None:
        return plan
    plan.save(plan_path(staging, g))
    return plan.frames


def raw_metadata(config: BuildConfig) -> dict[str, dict[str, str]]:
    """MCAP metadata every raw log of this build carries."""
    from .. import __version__

    return {"pano": {"env": config.env, "seed": str(config.seed), "generator": __version__,
                     "scene_sha256": config.scene_sha256, "resolution": str(config.resolution),
                     "robot": json.dumps(config.robot.to_dict(), sort_keys=True)}}


def open_raw_log(config: BuildConfig, path: Path, rename_on_close: bool = True
                 ) -> RawLogWriter:
    """A raw log with this build's metadata and, once, its map (no simulator needed)."""
    _, navmap = scene_and_map(config)
    log = RawLogWriter(path, raw_metadata(config), config.resolution, config.robot.fov_deg,
                       config.robot.camera_height, rename_on_close)
    log.write_map(0, navmap.blocked, navmap.origin, navmap.resolution)
    return log


def _write_shard(config: BuildConfig, shard: Shard, staging: Path, episodes, rows: list[dict],
                 rejections: Counter, raw_files: list[Path], log: RawLogWriter | None,
                 t0: float) -> dict:
    """Write a shard's episodes (``episodes`` yields each one's frames and PNGs) into its data
    file and close the shard's raw log if it has one; then give the data file and the raw logs
    (``raw_files``, written as ``<name>.partial``) their names, and write the record, which
    marks the shard finished. Until then every file of the shard ends in ``.partial``.
    ``t0``: ``time.perf_counter()`` when the shard's work began (moved back by the time its
    goals' planning took), for its worker seconds. Returns the record's summary (the main
    process reads the rest from the file)."""
    data = DataFile(staging, shard.number, shard.kind, config.resolution, shard.first_episode,
                    shard.first_index)
    try:
        records = [data.add_episode(frames, pngs) for frames, pngs in episodes]
        if log is not None:
            log.close()
    except BaseException:
        data.abort()
        if log is not None:
            log.abort()
        raise
    files = {data.rel: data.close()}
    for path in raw_files:
        os.replace(path.with_name(path.name + ".partial"), path)
        files[path.relative_to(staging).as_posix()] = {"size": path.stat().st_size,
                                                       "sha256": file_sha256(path)}
    record = {"shard": shard.to_dict(), "episodes": records, "rows": rows, "files": files,
              "rejections": dict(rejections), "seconds": time.perf_counter() - t0}
    write_record(staging, shard, record)
    for g in shard.goals if shard.kind == "trajectories" else ():
        plan_path(staging, g).unlink(missing_ok=True)  # rendered: the record has all of it
    return summary(record)


def _render(sim: Simulator, poses) -> tuple[list, list[bytes]]:
    views = [sim.render(pose) for pose in poses]
    return views, [png_bytes(v.rgb) for v in views]


@dataclass(frozen=True)
class _Stills:
    """One episode of still views: where they are taken, each frame's own values, and what
    its raw log records (a metadata record, and per frame the goal and the pair label)."""

    poses: list[Pose2D]
    values: list[dict]
    metadata: dict[str, str]
    goal: Pose2D | None = None
    pairs: list[dict] | None = None


def _stills_shard(config: BuildConfig, shard: Shard, staging: Path, name: str, episodes,
                  rows: list[dict], rejections: Counter) -> dict:
    """Render and write a shard of still-view episodes (``episodes`` yields ``_Stills``); with
    raw logs, one MCAP file ``raw/<name>-<first episode>.mcap`` for the shard (log time =
    global frame index / FPS)."""
    _, _, sim, _ = world(config)
    t0 = time.perf_counter()
    log = (open_raw_log(config, staging / "raw" / f"{name}-{shard.first_episode:06d}.mcap",
                        rename_on_close=False) if config.raw else None)

    def frames():
        index = shard.first_index
        for e, ep in zip(shard.episodes, episodes, strict=True):
            views, pngs = _render(sim, ep.poses)
            if log is not None:
                log.add_metadata(f"episode-{e:06d}", ep.metadata)
                for k, (pose, view) in enumerate(zip(ep.poses, views, strict=True)):
                    log.write_frame((index + k) * FRAME_NS, pose, view.rgb, view.depth,
                                    goal=ep.goal, png=pngs[k],
                                    pair=ep.pairs[k] if ep.pairs else None)
            index += len(views)
            yield [frame(view.rgb, view.depth, pose, **values)
                   for pose, view, values in zip(ep.poses, views, ep.values, strict=True)], pngs

    return _write_shard(config, shard, staging, frames(), rows, rejections,
                        [log.path] if log else [], log, t0)


def panorama_shard(config: BuildConfig, shard: Shard, staging: Path) -> dict:
    """The panoramas of a shard's goals: 8 frames each, view 0 at the goal's heading."""
    goals = world(config)[3]
    episodes = (_Stills(panorama_poses(goals[g].pose),
                        [panorama_values(g, v) for v in range(8)],
                        {"index": str(g), "goal_index": str(g), "split": goals[g].split},
                        goal=goals[g].pose) for g in shard.goals)
    rows = [{"goal_index": g, "split": goals[g].split, "goal_x": goals[g].pose.x,
             "goal_y": goals[g].pose.y, "goal_yaw": goals[g].pose.yaw, "num_frames": 8}
            for g in shard.goals]
    return _stills_shard(config, shard, staging, "panoramas", episodes, rows, Counter())


def view_split(config: BuildConfig) -> int:
    """Train episodes of the autoencoder views: the first 90 % (views are iid)."""
    return split_counts(len(config.view_episodes()), VIEW_TEST_FRACTION)[0]


def view_shard(config: BuildConfig, shard: Shard, staging: Path) -> dict:
    """Autoencoder views: each episode's views at free poses with uniform headings, drawn
    from the episode's own generator."""
    navmap = world(config)[1]
    lengths, n_train = config.view_episodes(), view_split(config)
    split = {e: "train" if e < n_train else "test" for e in shard.episodes}
    episodes = (_Stills(poses, [{}] * len(poses), {"index": str(e), "split": split[e]})
                for e in shard.episodes
                for poses in [navmap.sample_poses(views_rng(config, e), lengths[e])])
    rows = [{"split": split[e], "num_frames": lengths[e]} for e in shard.episodes]
    return _stills_shard(config, shard, staging, "views", episodes, rows, Counter())


def pair_shard(config: BuildConfig, shard: Shard, staging: Path) -> dict:
    """Goal pairs: each of the shard's goals' pairs drawn from the goal's own generator (in
    every shard that holds some of them), cut into episodes by ``pair_episodes``."""
    _, navmap, _, goals = world(config)
    layout, per_goal = pair_episodes(config), config.per_goal(config.pairs)
    rejections: Counter = Counter()
    drawn = {}
    for g in shard.goals:
        counted: Counter = Counter()
        drawn[g] = sample_pairs(navmap, goals[g].pose, per_goal[g], pairs_rng(config, g),
                                counted)
        if any(layout[e][:2] == (g, 0) for e in shard.episodes):  # count a goal once
            rejections.update(counted)
    episodes, rows = [], []
    for e in shard.episodes:
        g, a, b = layout[e]
        goal, pairs = goals[g], drawn[g][a:b]
        kinds = Counter(p.kind for p in pairs)
        episodes.append(_Stills(
            [p.pose for p in pairs],
            [pair_values(p.label, p.kind, g, goal.pose) for p in pairs],
            {"index": str(e), "goal_index": str(g), "split": goal.split}, goal=goal.pose,
            pairs=[{"label": p.label, "kind": PAIR_KINDS[p.kind], "goal_index": g}
                   for p in pairs]))
        rows.append({"goal_index": g, "split": goal.split, "goal_x": goal.pose.x,
                     "goal_y": goal.pose.y, "goal_yaw": goal.pose.yaw, "num_frames": b - a,
                     **{f"{name}s": kinds[k] for k, name in enumerate(PAIR_KINDS)}})
    return _stills_shard(config, shard, staging, "pairs", episodes, rows, rejections)


def fixed_shards(config: BuildConfig, kind: str) -> list[Shard]:
    """The shards of a kind whose episode lengths the config fixes (all but trajectories)."""
    if kind == "panoramas":
        return panorama_shards(config.goals)
    if kind == "autoencoder":
        return episode_shards(kind, config.view_episodes())
    layout = pair_episodes(config)
    return episode_shards(kind, [b - a for _, a, b in layout], [g for g, _, _ in layout])


SHARD_JOBS = {"panoramas": panorama_shard, "autoencoder": view_shard, "goal_pairs": pair_shard}


def trajectory_shard(config: BuildConfig, shard: Shard, staging: Path) -> dict:
    """Render and write a shard's planned trajectories (``plan_goal`` saved them; the view
    before each action, and the action); with raw logs, one MCAP file per episode."""
    _, _, sim, goals = world(config)
    plans = [GoalPlan.load(plan_path(staging, g), goals[g]) for g in shard.goals]
    t0 = time.perf_counter() - sum(p.seconds for p in plans)
    trajectories = [t for p in plans for t in p.trajectories]

    def episodes():
        for k, t in enumerate(trajectories):
            views, pngs = _render(sim, t.poses)
            if config.raw:
                index = shard.first_episode + k
                path = staging / "raw" / f"episode-{index:06d}.mcap"
                with open_raw_log(config, path, rename_on_close=False) as log:
                    log.add_metadata("episode", {"index": str(index),
                                                 "goal_index": str(t.goal.index),
                                                 "split": t.goal.split})
                    log.write_plan(0, t.plan)
                    for i, (pose, a, view) in enumerate(zip(t.poses, t.actions, views,
                                                            strict=True)):
                        log.write_frame(i * FRAME_NS, pose, view.rgb, view.depth,
                                        ACTION_NAMES[int(a)], t.goal.pose, png=pngs[i])
            yield [trajectory_frame(view.rgb, view.depth, pose, int(a), t.goal.index,
                                    t.goal.pose)
                   for pose, a, view in zip(t.poses, t.actions, views, strict=True)], pngs

    rejections = sum((p.rejections for p in plans), Counter())
    raw_files = [staging / "raw" / f"episode-{shard.first_episode + k:06d}.mcap"
                 for k in range(len(trajectories))] if config.raw else []
    return _write_shard(config, shard, staging, episodes(),
                        [trajectory_row(t) for t in trajectories], rejections, raw_files, None, t0)


def trajectory_row(t: Trajectory) -> dict:
    """A trajectory's row of ``pano/episodes.parquet``."""
    g = t.goal
    return {"goal_index": g.index, "split": g.split,
            "start_x": t.start.x, "start_y": t.start.y, "start_yaw": t.start.yaw,
            "goal_x": g.pose.x, "goal_y": g.pose.y, "goal_yaw": g.pose.yaw,
            "end_x": t.end.x, "end_y": t.end.y, "end_yaw": t.end.yaw,
            "end_error": t.end_error, "geodesic_length": t.geodesic,
            "path_length": t.path_length, "plan_length": t.plan_length,
            "num_frames": len(t.actions), "retries": t.retries}
