"""``pano-dataset build``: goal panoramas and expert trajectories as LeRobot datasets.

A process pool plans each goal's trajectories (one job per goal), then renders episodes; the
main process writes them in goal order with lerobot's own writer, so the result does not
depend on the number of workers. A kind is written into a staging folder beside its root
(``.<env>-<kind>.partial``); pano's files and the manifest come last, and only then is it
renamed to the root. A root therefore exists only when finished: an interrupted build leaves
the staging folder, which the next run removes before building again.
"""

from __future__ import annotations

import collections
import functools
import io
import itertools
import math
import multiprocessing as mp
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import FORMAT_VERSION, PLANNER, BuildConfig, generator_info
from .errors import PanoError
from .features import FRAME_NS
from .jobs import (
    goal_set,
    open_raw_log,
    plan_goal,
    render_panorama,
    render_trajectory,
    scene_and_map,
    starts_rng,
    world,
)
from .manifest import read_manifest, write_episodes, write_manifest, write_scene

PROBE_GOALS = 8  # goals whose first trajectories are planned to estimate frames/trajectory
PROBE_STARTS = 6  # trajectories planned (not rendered) per probed goal
PROBE_FRAMES = 48  # frames rendered along them to estimate bytes per frame
EPISODE_OVERHEAD = 13_000  # bytes of LeRobot metadata per episode (per-episode stats)
FRAME_OVERHEAD = 80  # bytes per frame for the small columns
ROOT_OVERHEAD = 60_000  # bytes per root: info, stats, tasks, pano/ files
PANORAMA_GOALS_PER_LOG = 125  # 1000 frames per panoramas MCAP file
RAW_FRAME_OVERHEAD = 600  # bytes per frame of the small raw-log messages (pose, tf, goal...)
RAW_FILE_OVERHEAD = 4_000  # bytes per raw log file: schemas, calibration, summary


@dataclass
class KindPlan:
    kind: str
    root: Path
    action: str  # build | rebuild | up to date


@dataclass
class Estimate:
    frames: dict[str, int]
    bytes: dict[str, int]
    frames_per_trajectory: float


@dataclass
class KindResult:
    kind: str
    root: Path
    status: str
    episodes: int = 0
    frames: int = 0
    rejections: dict = field(default_factory=dict)
    end_errors: list = field(default_factory=list)
    size: int = 0
    seconds: float = 0.0


def plan_kinds(config: BuildConfig) -> list[KindPlan]:
    """What happens to each root; refuses (before any work) to replace another config's data."""
    plans = []
    for kind in config.kinds():
        root = config.root(kind)
        if not root.exists():
            plans.append(KindPlan(kind, root, "build"))
            continue
        manifest = read_manifest(root)
        if manifest is not None and manifest.get("config_sha256") == config.config_sha256(kind):
            plans.append(KindPlan(kind, root, "up to date"))
        elif config.overwrite:
            plans.append(KindPlan(kind, root, "rebuild"))
        else:
            what = "a dataset built with another config" if manifest else "files pano did not write"
            raise PanoError(f"{root} holds {what}; use --overwrite to replace it "
                            "(or --out / --repo-prefix to build elsewhere)")
    return plans


def _probe_goal(config: BuildConfig, g: int) -> tuple[list[int], list]:
    """Frame counts of goal ``g``'s first trajectories, drawn exactly as the build draws them,
    planned, discretized and executed (not rendered), and some poses along them."""
    from .expert import candidates, execute
    from .planner import GoalPlanner

    _, navmap, sim, goals = world(config)
    planner = GoalPlanner(navmap, (goals[g].pose.x, goals[g].pose.y), PLANNER["factor"])
    stream = candidates(navmap, planner, goals[g], starts_rng(config, g), config.robot,
                        collections.Counter())
    lengths, poses = [], []
    for start, _, actions in itertools.islice(stream, min(config.episodes_per_goal()[g],
                                                          PROBE_STARTS)):
        lengths.append(len(actions))
        visited = execute(sim, start, actions)[0]
        poses += visited[::max(1, len(visited) // 3)][:3]
    return lengths, poses


def _probe_bytes(config: BuildConfig, poses: list) -> tuple[float, float, float]:
    """Bytes per frame of views at ``poses`` stored the way the dataset stores them, bytes per
    frame in the raw logs, and bytes per raw log file (its map)."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    import zstandard
    from PIL import Image

    _, navmap, sim, goals = world(config)
    png, depth, raw_depth = 0, [], 0
    zstd = zstandard.ZstdCompressor()
    for pose in poses or [g.pose for g in goals]:
        frame = sim.render(pose)
        buf = io.BytesIO()
        Image.fromarray(frame.rgb).save(buf, format="png", compress_level=1)  # as lerobot
        png += buf.tell()
        depth.append(frame.depth[..., None].tolist())
        raw_depth += len(zstd.compress(frame.depth.tobytes()))
    # lerobot stores an (H, W, 1) array as nested lists: store the probe the same way
    table = pa.table({"d": pa.array(depth, type=pa.list_(pa.list_(pa.list_(pa.uint16()))))})
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="snappy", use_dictionary=True)
    n = len(depth)
    grid = len(zstd.compress(np.where(navmap.blocked[::5, ::5], 100, 0).astype(np.uint8)))
    return ((png + buf.tell()) / n + FRAME_OVERHEAD, (png + raw_depth) / n + RAW_FRAME_OVERHEAD,
            grid + RAW_FILE_OVERHEAD)


def estimate(config: BuildConfig, pool) -> Estimate:
    """Frames and bytes per kind, from the first trajectories of a few goals spread over the
    goal set (planned in parallel) and frames rendered along them."""
    picks = sorted({round(k * (config.goals - 1) / (PROBE_GOALS - 1))
                    for k in range(PROBE_GOALS)})
    probes = pool.map(functools.partial(_probe_goal, config), picks)
    lengths = [n for ls, _ in probes for n in ls]
    poses = [p for _, ps in probes for p in ps]
    per_frame, raw_frame, raw_file = pool.apply(_probe_bytes, (config, poses[:PROBE_FRAMES]))
    per_traj = float(np.mean(lengths)) if lengths else 1.0
    frames = {"panoramas": 8 * config.goals}
    episodes = {"panoramas": config.goals}
    if config.kind == "trajectories":
        frames["trajectories"] = int(round(per_traj * config.episodes))
        episodes["trajectories"] = config.episodes
    size = {k: int(frames[k] * per_frame + episodes[k] * EPISODE_OVERHEAD + ROOT_OVERHEAD)
            for k in frames}
    if config.raw:
        files = {"panoramas": math.ceil(config.goals / PANORAMA_GOALS_PER_LOG),
                 "trajectories": config.episodes}
        for k in size:
            size[k] += int(frames[k] * raw_frame + files[k] * raw_file)
    return Estimate(frames, size, per_traj)


def _check_disk(config: BuildConfig, needed: int) -> None:
    probe = config.root("panoramas")
    while not probe.exists():
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if free < needed * 1.2 + 50e6:
        raise PanoError(f"not enough free disk at {probe}: the build needs about "
                        f"{_size(needed)}, {_size(free)} is free")


def _size(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return ""


def dir_size(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())


def ordered_map(pool, fn, items, window: int):
    """``pool`` results of ``fn`` over ``items`` in order, with at most ``window`` in flight (the
    writer is slower than the renderers: unbounded read-ahead would only fill memory)."""
    items = iter(items)
    pending = collections.deque(pool.apply_async(fn, (x,)) for x in itertools.islice(items, window))
    while pending:
        result = pending.popleft().get()
        for x in itertools.islice(items, 1):
            pending.append(pool.apply_async(fn, (x,)))
        yield result


def staging_dir(root: Path) -> Path:
    return root.parent / f".{root.name}.partial"


def _panorama_episodes(config: BuildConfig, pending: list):
    """(frames, row) per goal, from render jobs submitted up front: 8 frames a goal, so at most
    goals x 8 frames wait for the writer (1.8 GB for the paper preset's 700 goals at 256²).
    With raw logs, the main process writes them, 125 goals (1000 frames) a file."""
    from .simulator import panorama_poses

    goals = goal_set(config, scene_and_map(config.env, config.robot)[1])
    raw = staging_dir(config.root("panoramas")) / "raw"
    log = None
    for goal, result in zip(goals, pending, strict=True):
        frames = result.get()
        if config.raw:
            if goal.index % PANORAMA_GOALS_PER_LOG == 0:
                if log is not None:
                    log.close()
                log = open_raw_log(config, raw / f"panoramas-{goal.index:06d}.mcap")
            log.add_metadata(f"goal-{goal.index:06d}", {"index": str(goal.index),
                                                         "split": goal.split})
            for v, (pose, f) in enumerate(zip(panorama_poses(goal.pose), frames, strict=True)):
                log.write_frame((8 * goal.index + v) * FRAME_NS, pose,
                                f["observation.images.rgb"], f["observation.depth"],
                                goal=goal.pose)
        yield frames, {"goal_index": goal.index, "split": goal.split, "goal_x": goal.pose.x,
                       "goal_y": goal.pose.y, "goal_yaw": goal.pose.yaw,
                       "num_frames": len(frames)}
    if log is not None:
        log.close()


def _trajectory_episodes(config: BuildConfig, pool, planned, rejections: collections.Counter):
    """(frames, row) per trajectory: all goals planned first, then rendered in order."""
    from tqdm import tqdm

    trajectories = []
    for gp in tqdm(planned, total=config.goals, desc=f"{config.env}-trajectories planning",
                   unit="goal", dynamic_ncols=True):
        trajectories += gp.trajectories
        rejections.update(gp.rejections)
    raw = staging_dir(config.root("trajectories")) / "raw" if config.raw else None
    render = functools.partial(render_trajectory, config)
    jobs = [(k, t, raw) for k, t in enumerate(trajectories)]
    for t, frames in zip(trajectories, ordered_map(pool, render, jobs, 4 * config.workers),
                         strict=True):
        yield frames, _trajectory_row(t)


def _build_kind(config: BuildConfig, plan: KindPlan, episodes, total: int,
                rejections: collections.Counter, panoramas: dict | None) -> KindResult:
    """Write the (frames, row) episodes of one kind, then pano's files, then rename."""
    from tqdm import tqdm

    from .writer import LeRobotWriter

    t0 = time.time()
    kind, root = plan.kind, plan.root
    staging = staging_dir(root)
    if staging.exists():
        shutil.rmtree(staging)  # left by an interrupted build
    staging.parent.mkdir(parents=True, exist_ok=True)
    writer = LeRobotWriter(staging, config.repo_id(kind), kind, config.resolution)
    rows: list[dict] = []
    frames = 0
    bar = None
    for episode, row in episodes:
        if bar is None:  # after any planning bar of the producer
            bar = tqdm(total=total, desc=f"{config.env}-{kind}", unit="ep", dynamic_ncols=True)
        writer.add_episode(episode)
        frames += len(episode)
        rows.append(row)
        bar.update()
    if bar is not None:
        bar.close()
    n_train = sum(r["split"] == "train" for r in rows)
    assert all(r["split"] == "train" for r in rows[:n_train]), "train episodes must come first"
    writer.finalize(n_train)

    scene, navmap = scene_and_map(config.env, config.robot)
    write_episodes(staging, rows)
    write_scene(staging, scene, navmap)
    manifest = {
        "dataset_version": FORMAT_VERSION, "kind": kind, "env": config.env,
        "repo_id": config.repo_id(kind), "generator": generator_info(),
        "config": config.content(kind), "config_sha256": config.config_sha256(kind),
        "scene_sha256": config.scene_sha256, "seed": config.seed, "command": config.command,
        "counts": {"goals": config.goals, "episodes": len(rows), "frames": frames,
                   "train_episodes": n_train, "test_episodes": len(rows) - n_train,
                   "rejected": sum(rejections.values()), "rejections": dict(rejections)},
        "raw_logs": {"written": config.raw,
                     "files": len(list((staging / "raw").glob("*.mcap")))},
    }
    if panoramas is not None:
        manifest["panoramas"] = panoramas
    write_manifest(staging, manifest)
    if root.exists():
        shutil.rmtree(root)  # --overwrite: the new root replaces it whole
    staging.rename(root)
    end_errors = [r["end_error"] for r in rows if "end_error" in r]
    return KindResult(kind, root, "built", len(rows), frames, dict(rejections), end_errors,
                      dir_size(root), time.time() - t0)


def _trajectory_row(t) -> dict:
    g = t.goal
    return {"goal_index": g.index, "split": g.split,
            "start_x": t.start.x, "start_y": t.start.y, "start_yaw": t.start.yaw,
            "goal_x": g.pose.x, "goal_y": g.pose.y, "goal_yaw": g.pose.yaw,
            "end_x": t.end.x, "end_y": t.end.y, "end_yaw": t.end.yaw,
            "end_error": t.end_error, "geodesic_length": t.geodesic,
            "path_length": t.path_length, "plan_length": t.plan_length,
            "num_frames": len(t.actions), "retries": t.retries}


def panoramas_reference(root: Path) -> dict:
    m = read_manifest(root) or {}
    return {"repo_id": m.get("repo_id"), "config_sha256": m.get("config_sha256"),
            "content_sha256": m.get("content_sha256")}


def _pool(config: BuildConfig):
    return mp.get_context("fork").Pool(config.workers, initializer=_lower_priority)


def _lower_priority() -> None:
    """Workers render ahead of the writer, which is the critical path: let it go first."""
    os.nice(5)


def estimate_build(config: BuildConfig) -> Estimate:
    with _pool(config) as pool:
        return estimate(config, pool)


def _log_estimate(config: BuildConfig, est: Estimate, kinds: list[str], log) -> None:
    parts = [f"{k} {est.frames[k]:,} frames ~{_size(est.bytes[k])}" for k in kinds]
    log(f"estimate: {', '.join(parts)} (about {est.frames_per_trajectory:.0f} frames per "
        f"trajectory); {config.workers} worker(s)")


def build(config: BuildConfig, dry_run: bool = False, log=print) -> list[KindResult]:
    """Build (or reuse) every kind the config asks for; ``dry_run`` only estimates."""
    plans = plan_kinds(config)
    todo = [p for p in plans if p.action != "up to date"]
    if not todo and not dry_run:
        for p in plans:
            log(f"{config.repo_id(p.kind)}: up to date at {p.root}")
        return [KindResult(p.kind, p.root, "up to date") for p in plans]
    scene_and_map(config.env, config.robot)  # a robot that does not fit fails here, at once
    with _pool(config) as pool:
        est = estimate(config, pool)
        if dry_run:
            _log_estimate(config, est, list(est.frames), log)
            return []
        _log_estimate(config, est, [p.kind for p in todo], log)
        _check_disk(config, sum(est.bytes[p.kind] for p in todo))
        # queue the small panorama renders first, then the planning: the workers plan while
        # the writer takes the panoramas
        kinds = {p.kind for p in todo}
        pending = ([pool.apply_async(render_panorama, (config, g)) for g in range(config.goals)]
                   if "panoramas" in kinds else [])
        planned = (pool.imap(functools.partial(plan_goal, config), range(config.goals))
                   if "trajectories" in kinds else None)
        results, panoramas = [], None
        for p in plans:
            if p.action == "up to date":
                results.append(KindResult(p.kind, p.root, "up to date"))
            elif p.kind == "panoramas":
                results.append(_build_kind(config, p, _panorama_episodes(config, pending),
                                           config.goals, collections.Counter(), None))
            else:
                rejections: collections.Counter = collections.Counter()
                results.append(_build_kind(
                    config, p, _trajectory_episodes(config, pool, planned, rejections),
                    config.episodes, rejections, panoramas))
            if p.kind == "panoramas":
                panoramas = panoramas_reference(p.root)
    return results


def summary_lines(config: BuildConfig, results: list[KindResult]) -> list[str]:
    lines = []
    for r in results:
        if r.status != "built":
            lines.append(f"{config.repo_id(r.kind)}: up to date at {r.root}")
            continue
        fps = r.frames / r.seconds if r.seconds else math.inf
        line = (f"{config.repo_id(r.kind)}: {r.episodes} episodes, {r.frames:,} frames, "
                f"{_size(r.size)} in {r.seconds:.0f} s ({fps:.0f} frames/s) at {r.root}")
        lines.append(line)
        if r.kind == "trajectories":
            e = np.array(r.end_errors) * 100
            reasons = ", ".join(f"{k} {v}" for k, v in sorted(r.rejections.items())) or "none"
            lines.append(f"  goals {config.goals}; rejected {sum(r.rejections.values())} "
                         f"({reasons}); end error cm p50 {np.median(e):.1f}, "
                         f"p95 {np.percentile(e, 95):.1f}, max {e.max():.1f}")
    return lines
