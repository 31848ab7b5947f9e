"""``<env>-trajectories``: expert trajectories to the goals of the goal set, one frame per
action, for training the navigation policy by imitation."""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...atomic import atomic_write
from ...errors import PanoError
from ...expert.feasibility import lacking_starts
from ...expert.goals import Goal
from ...expert.planner import PLANNER
from ...expert.trajectories import END_TOLERANCE, Trajectory, expert_trajectories
from ...format.features import (
    ACTION,
    FRAME_NS,
    GOAL_INDEX,
    GOAL_POSE,
    POSE_NAMES,
    frame,
    index_value,
    vector,
)
from ...sim.actions import ACTION_NAMES, Action
from ...sim.pose import Pose2D
from ..config import BuildConfig, check_count
from ..jobs import open_raw_log, render, write_shard
from ..shards import PLANS, Shard, chunks, share
from ..world import STREAM_STARTS, seeded, world
from .base import (
    NATIVE_DEPTH,
    PANO_1_1,
    DatasetKind,
    KindEstimate,
    register_kind,
    rejection_text,
)

TRAJECTORIES_PER_SHARD = 10  # ~1,200 frames at 64²: a shard is one data file
PROBE_GOALS = 8  # goals whose first trajectories the estimate plans (frames per trajectory)
PROBE_STARTS = 6  # trajectories planned (not rendered) per probed goal
PROBE_POSES = 3  # poses per probed trajectory whose views are rendered for bytes per frame
_ONE_HOT = np.eye(len(ACTION_NAMES), dtype=np.float32)


def plan_path(staging: Path, goal: int) -> Path:
    """Where goal ``goal``'s plan waits for its shard's render job."""
    return Path(staging) / PLANS / f"goal-{goal:06d}.npz"


def trajectory_frame(rgb: np.ndarray, depth: np.ndarray, pose: Pose2D, action: int,
                     goal_index: int, goal_pose: Pose2D) -> dict:
    """A frame: the view at ``pose`` and the action taken there (one-hot), and its goal."""
    return frame(rgb, depth, pose, **{ACTION: _ONE_HOT[action], GOAL_INDEX: index_value(goal_index),
                                      GOAL_POSE: goal_pose.as_array()})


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
        """As an ``.npz`` of plain arrays (no pickle), whole or absent."""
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
        def write(tmp: str) -> None:
            with open(tmp, "wb") as f:  # a file, not a name: np.savez would append ".npz"
                np.savez(f, **arrays)

        atomic_write(path, write)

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


def goals_per_shard(config: BuildConfig) -> int:
    """Whole goals per shard, about ``TRAJECTORIES_PER_SHARD`` trajectories: one goal of ten
    trajectories, or ten goals of one (the default preset's), so the data files stay ~1,200
    frames whatever the goal count."""
    return max(1, TRAJECTORIES_PER_SHARD * config.goals // config.episodes)


def episodes_per_goal(config: BuildConfig) -> list[int]:
    """The trajectories of each goal: ``--episodes`` shared among the goals."""
    return share(config.episodes, config.goals)


def plan_goal(config: BuildConfig, g: int, staging: Path | None = None,
              count: int | None = None) -> GoalPlan | int:
    """Goal ``g``'s trajectories (its first ``count``; None: all of them), planned and
    executed; with ``staging``, saved there for its shard's render job and only their frame
    count returned (jobs pass files, not big arguments: a broken pool cannot then hang on a
    full pipe)."""
    w = world(config)
    t0 = time.perf_counter()  # the world is built once per worker: not counted
    rejections: Counter = Counter()
    n = episodes_per_goal(config)[g] if count is None else count
    trajectories = expert_trajectories(w.sim, w.navmap, w.goals[g], n,
                                       seeded(config, STREAM_STARTS, g), rejections, PLANNER)
    plan = GoalPlan(g, trajectories, rejections, time.perf_counter() - t0)
    if staging is None:
        return plan
    plan.save(plan_path(staging, g))
    return plan.frames


@register_kind
class Trajectories(DatasetKind):
    name = "trajectories"
    version = "2.0.0"
    changelog = {"2.0.0": NATIVE_DEPTH, "1.1.0": PANO_1_1, "1.0.0": "first release"}
    needs = ("panoramas",)
    progress = "episodes"
    summary = ("Expert trajectories to the goals of the goal set: one episode per trajectory, "
               "one frame per action (10 fps of simulated time), each frame the view before "
               "the action and the action (forward 0.1 m, left/right 10 deg, stop). For "
               "training the navigation policy by imitation.")
    split = ("by goal: a trajectory is a test episode exactly when its goal is a test goal, so "
             "no test goal is seen in training")

    def features(self, resolution: int) -> dict:
        return {**super().features(resolution), GOAL_INDEX: vector("int64", ["goal_index"]),
                ACTION: vector("float32", ACTION_NAMES), GOAL_POSE: vector("float32", POSE_NAMES)}

    def content(self, config: BuildConfig) -> dict:
        return {"episodes": config.episodes, "planner": PLANNER.to_dict()}

    def validate(self, config: BuildConfig) -> None:
        check_count("episodes", config.episodes, 1, "trajectories shared among the goals")

    def total(self, config: BuildConfig) -> int:
        return config.episodes

    def plan_shards(self, config: BuildConfig, ex, staging: Path, done: dict[int, dict],
                    window: int) -> Iterator[Shard]:
        """A shard per ``goals_per_shard`` goals. Its first frame index needs the frame counts
        of all earlier goals, so goals are planned in order, ``window`` shards ahead of the one
        yielded (the main process then holds a bounded number of plans whatever the counts)."""
        per_goal = episodes_per_goal(config)
        ranges = chunks(config.goals, goals_per_shard(config))
        planning: dict[int, list] = {}
        episode = index = 0
        for n, goals in enumerate(ranges):
            for m in range(n, min(n + window, len(ranges))):
                if m not in done and m not in planning:
                    planning[m] = [ex.submit(plan_goal, config, g, staging) for g in ranges[m]]
            episodes = sum(per_goal[g] for g in goals)
            if n in done:
                frames = done[n]["frames"]
            else:
                frames = sum(f.result() for f in planning.pop(n))
                yield Shard(self.name, n, goals, range(episode, episode + episodes), index)
            episode += episodes
            index += frames

    def write_shard(self, config: BuildConfig, shard: Shard, staging: Path) -> dict:
        """Render and write a shard's planned trajectories (``plan_goal`` saved them; the view
        before each action, and the action); with raw logs, one MCAP file per episode."""
        w = world(config)
        plans = [GoalPlan.load(plan_path(staging, g), w.goals[g]) for g in shard.goals]
        t0 = time.perf_counter() - sum(p.seconds for p in plans)
        trajectories = [t for p in plans for t in p.trajectories]
        raw_files = [staging / "raw" / f"episode-{shard.first_episode + k:06d}.mcap"
                     for k in range(len(trajectories))] if config.raw else []

        def episodes():
            for k, t in enumerate(trajectories):
                views, pngs = render(w.sim, t.poses)
                if config.raw:
                    with open_raw_log(config, raw_files[k], rename_on_close=False) as log:
                        log.add_metadata("episode", {"index": str(shard.first_episode + k),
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
        summary = write_shard(config, shard, staging, self.features(config.resolution),
                              episodes(), [trajectory_row(t) for t in trajectories], rejections,
                              raw_files, None, t0)
        for g in shard.goals:
            plan_path(staging, g).unlink(missing_ok=True)  # rendered: the record has all of it
        return summary

    def estimate(self, config: BuildConfig, ex) -> KindEstimate:
        """Frames per trajectory from the first trajectories of ``PROBE_GOALS`` goals spread
        over the goal set, planned exactly as the build plans them (in parallel); poses along
        them for the bytes per frame."""
        picks = sorted({round(k * (config.goals - 1) / (PROBE_GOALS - 1))
                        for k in range(PROBE_GOALS)})
        per_goal = episodes_per_goal(config)
        futures = [ex.submit(plan_goal, config, g, None, min(per_goal[g], PROBE_STARTS))
                   for g in picks]
        trajectories = [t for f in futures for t in f.result().trajectories]
        if not trajectories:
            raise PanoError("no expert trajectory could be planned to the probed goals")
        per_trajectory = float(np.mean([len(t.actions) for t in trajectories]))
        poses = [p for t in trajectories
                 for p in t.poses[::max(1, len(t.poses) // PROBE_POSES)][:PROBE_POSES]]
        return KindEstimate(int(round(per_trajectory * config.episodes)), config.episodes,
                            config.episodes, poses,
                            f"about {per_trajectory:.0f} frames per trajectory")

    def room(self, config: BuildConfig, navmap, sample) -> str | None:
        return lacking_starts(sample)

    def summary_lines(self, counts: dict, rows: list[dict]) -> list[str]:
        e = np.array([r["end_error"] for r in rows]) * 100
        return [f"  goals {counts['goals']}; rejected {counts['rejected']} "
                f"({rejection_text(counts)}); end error cm p50 {np.median(e):.1f}, p95 "
                f"{np.percentile(e, 95):.1f}, max {e.max():.1f} (tolerance "
                f"{END_TOLERANCE * 100:.0f})"]
