"""``pano-dataset build``: goal panoramas and expert trajectories as LeRobot datasets.

Each kind is split into shards (``shards.py``: ranges of goals, each with its own data file
and raw logs). The executor's workers plan every goal, then render and write each shard and
its record; the main process only submits work and, once a kind's shards are all in, writes
its ``meta/``, pano's files and the manifest (last) and renames the staging folder
(``.<env>-<kind>.partial``) to the root. The shard layout depends on the config alone, so the
result does not depend on the number of workers. A root exists only when finished; an
interrupted build leaves the staging folder, from whose finished shards the next run of the
same command resumes (``staging.py``).
"""

from __future__ import annotations

import collections
import io
import itertools
import math
import shutil
import time
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import FORMAT_VERSION, PLANNER, BuildConfig, generator_info
from .errors import PanoError
from .executor import Executor, LocalExecutor
from .jobs import panorama_shard, plan_goal, scene_and_map, starts_rng, trajectory_shard, world
from .manifest import read_manifest, write_episodes, write_manifest, write_scene
from .shards import Shard, goal_ranges, layout
from .staging import finish, locked, open_staging

PROBE_GOALS = 8  # goals whose first trajectories are planned to estimate frames/trajectory
PROBE_STARTS = 6  # trajectories planned (not rendered) per probed goal
PROBE_FRAMES = 48  # frames rendered along them to estimate bytes per frame
EPISODE_OVERHEAD = 13_000  # bytes of LeRobot metadata per episode (per-episode stats)
FRAME_OVERHEAD = 80  # bytes per frame for the small columns
ROOT_OVERHEAD = 60_000  # bytes per root: info, stats, tasks, pano/ files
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


def estimate(config: BuildConfig, ex: Executor) -> Estimate:
    """Frames and bytes per kind, from the first trajectories of a few goals spread over the
    goal set (planned in parallel) and frames rendered along them."""
    picks = sorted({round(k * (config.goals - 1) / (PROBE_GOALS - 1))
                    for k in range(PROBE_GOALS)})
    probes = [f.result() for f in [ex.submit(_probe_goal, config, g) for g in picks]]
    lengths = [n for ls, _ in probes for n in ls]
    poses = [p for _, ps in probes for p in ps]
    per_frame, raw_frame, raw_file = ex.submit(_probe_bytes, config,
                                               poses[:PROBE_FRAMES]).result()
    per_traj = float(np.mean(lengths)) if lengths else 1.0
    frames = {"panoramas": 8 * config.goals}
    episodes = {"panoramas": config.goals}
    if config.kind == "trajectories":
        frames["trajectories"] = int(round(per_traj * config.episodes))
        episodes["trajectories"] = config.episodes
    size = {k: int(frames[k] * per_frame + episodes[k] * EPISODE_OVERHEAD + ROOT_OVERHEAD)
            for k in frames}
    if config.raw:
        files = {"panoramas": len(goal_ranges("panoramas", config.goals)),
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


def _kind_rows(records: dict[int, dict]) -> tuple[list, list, dict, collections.Counter]:
    """Episode records, episode rows, file digests and rejections of finished shards, in
    shard order."""
    episodes, rows, files, rejections = [], [], {}, collections.Counter()
    for n in sorted(records):
        r = records[n]
        episodes += r["episodes"]
        rows += r["rows"]
        files.update(r["files"])
        rejections.update(r["rejections"])
    return episodes, rows, files, rejections


def _assemble(config: BuildConfig, plan: KindPlan, staging: Path, records: dict[int, dict],
              seconds: float, panoramas: dict | None) -> KindResult:
    """Write a kind's metadata and pano's files from its shards' records, then the manifest
    (last), and make the staging folder the root."""
    from .writer import write_meta

    kind, root = plan.kind, plan.root
    episodes, rows, files, rejections = _kind_rows(records)
    n_train = sum(r["split"] == "train" for r in rows)
    assert all(r["split"] == "train" for r in rows[:n_train]), "train episodes must come first"
    write_meta(staging, config.repo_id(kind), kind, config.resolution, episodes, n_train)
    scene, navmap = scene_and_map(config.env, config.robot)
    write_episodes(staging, rows)
    write_scene(staging, scene, navmap)
    frames = sum(e["length"] for e in episodes)
    manifest = {
        "dataset_version": FORMAT_VERSION, "kind": kind, "env": config.env,
        "repo_id": config.repo_id(kind), "generator": generator_info(),
        "config": config.content(kind), "config_sha256": config.config_sha256(kind),
        "scene_sha256": config.scene_sha256, "seed": config.seed, "command": config.command,
        "counts": {"goals": config.goals, "episodes": len(rows), "frames": frames,
                   "train_episodes": n_train, "test_episodes": len(rows) - n_train,
                   "rejected": sum(rejections.values()), "rejections": dict(rejections)},
        "raw_logs": {"written": config.raw, "files": sum(rel.startswith("raw/")
                                                         for rel in files)},
        "shards": len(records),
    }
    if panoramas is not None:
        manifest["panoramas"] = panoramas
    write_manifest(staging, manifest, files)
    finish(staging, root)
    end_errors = [r["end_error"] for r in rows if "end_error" in r]
    return KindResult(kind, root, "built", len(rows), frames, dict(rejections), end_errors,
                      dir_size(root), seconds)


def _wait(futures: dict, bar, frames_of) -> dict[int, dict]:
    """The records of submitted shards, in shard order, as they finish."""
    records = {}
    for n in sorted(futures):
        records[n] = _result(futures[n])
        bar.update(frames_of(records[n]))
    return records


def _record_frames(record: dict) -> int:
    return sum(e["length"] for e in record["episodes"])


def _run(config: BuildConfig, plans: list[KindPlan], ex: Executor, log) -> list[KindResult]:
    """Submit every unfinished shard, then write each kind as its shards come in."""
    from tqdm import tqdm

    t0 = time.time()
    todo = {p.kind: p for p in plans if p.action != "up to date"}
    staged = {k: open_staging(p.root, config.config_sha256(k)) for k, p in todo.items()}
    for k, (_, records) in staged.items():
        if records:
            log(f"{config.repo_id(k)}: resuming from {len(records)} finished shard(s)")
    futures: dict[str, dict] = {k: {} for k in todo}
    if "panoramas" in todo:  # small renders, queued first: the writer of meta/ starts early
        staging, done = staged["panoramas"]
        for shard in layout("panoramas", config.goals, [1] * config.goals, [8] * config.goals):
            if shard.number not in done:
                futures["panoramas"][shard.number] = ex.submit(panorama_shard, config, shard,
                                                               staging)
    trajectory_frames = 0
    if "trajectories" in todo:
        staging, done = staged["trajectories"]
        ranges = goal_ranges("trajectories", config.goals)
        planning = {g: ex.submit(plan_goal, config, g) for n, r in enumerate(ranges)
                    if n not in done for g in r}
        episode, index = 0, 0
        bar = tqdm(total=config.goals, desc=f"{config.env}-trajectories planning", unit="goal",
                   dynamic_ncols=True)
        for n, r in enumerate(ranges):
            if n in done:
                record = done[n]
                bar.update(len(r))
            else:
                goal_plans = [_result(planning.pop(g)) for g in r]
                shard = Shard("trajectories", n, r, episode, index)
                futures["trajectories"][n] = ex.submit(trajectory_shard, config, shard,
                                                       goal_plans, staging)
                record = {"episodes": [{"length": len(t.actions)} for p in goal_plans
                                       for t in p.trajectories]}
                bar.update(len(r))
            episode += len(record["episodes"])
            index += _record_frames(record)
        bar.close()
        trajectory_frames = index
    results, panoramas = [], None
    for p in plans:
        if p.action == "up to date":
            results.append(KindResult(p.kind, p.root, "up to date"))
        else:
            staging, done = staged[p.kind]
            total = 8 * config.goals if p.kind == "panoramas" else trajectory_frames
            with tqdm(total=total, desc=f"{config.env}-{p.kind}", unit="frame", unit_scale=True,
                      dynamic_ncols=True) as bar:
                bar.update(sum(_record_frames(r) for r in done.values()))
                records = {**done, **_wait(futures[p.kind], bar, _record_frames)}
            results.append(_assemble(config, p, staging, records, time.time() - t0,
                                     panoramas))
        if p.kind == "panoramas":
            panoramas = panoramas_reference(p.root)
    return results


def _result(future):
    try:
        return future.result()
    except BrokenProcessPool:
        raise PanoError("a worker process died (killed, or out of memory?); the finished "
                        "shards are kept: run the same command again to resume") from None


def panoramas_reference(root: Path) -> dict:
    m = read_manifest(root) or {}
    return {"repo_id": m.get("repo_id"), "config_sha256": m.get("config_sha256"),
            "content_sha256": m.get("content_sha256")}


def estimate_build(config: BuildConfig) -> Estimate:
    with LocalExecutor(config.workers) as ex:
        return estimate(config, ex)


def _log_estimate(config: BuildConfig, est: Estimate, kinds: list[str], log) -> None:
    parts = [f"{k} {est.frames[k]:,} frames ~{_size(est.bytes[k])}" for k in kinds]
    log(f"estimate: {', '.join(parts)} (about {est.frames_per_trajectory:.0f} frames per "
        f"trajectory); {config.workers} worker(s)")


def build(config: BuildConfig, dry_run: bool = False, log=print) -> list[KindResult]:
    """Build (or reuse, or resume) every kind the config asks for; ``dry_run`` only
    estimates."""
    plans = plan_kinds(config)
    todo = [p for p in plans if p.action != "up to date"]
    if not todo and not dry_run:
        for p in plans:
            log(f"{config.repo_id(p.kind)}: up to date at {p.root}")
        return [KindResult(p.kind, p.root, "up to date") for p in plans]
    scene_and_map(config.env, config.robot)  # a robot that does not fit fails here, at once
    if dry_run:
        est = estimate_build(config)
        _log_estimate(config, est, list(est.frames), log)
        return []
    with locked([p.root for p in todo]), LocalExecutor(config.workers) as ex:
        est = estimate(config, ex)
        _log_estimate(config, est, [p.kind for p in todo], log)
        _check_disk(config, sum(est.bytes[p.kind] for p in todo))
        return _run(config, plans, ex, log)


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
