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
import itertools
import json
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
from .shards import Shard, finished_shards, goal_ranges, panorama_shards, record_path
from .sizes import dir_size, human_size
from .staging import BOOKKEEPING, finish, locked, open_staging

PROBE_GOALS = 8  # goals whose first trajectories are planned to estimate frames/trajectory
PROBE_STARTS = 6  # trajectories planned (not rendered) per probed goal
PROBE_FRAMES = 48  # frames rendered along them to estimate bytes per frame
EPISODE_OVERHEAD = 13_000  # bytes of LeRobot metadata per episode (per-episode stats)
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
    """Bytes per frame of views at ``poses`` written by the dataset's own writer, bytes per
    frame in the raw logs (the same PNG, depth in zstd chunks), and bytes per raw log file
    (its map)."""
    import tempfile

    import zstandard

    from .features import png_bytes, trajectory_frame
    from .writer import DataFile

    _, navmap, sim, goals = world(config)
    views = [(pose, sim.render(pose)) for pose in poses or [g.pose for g in goals]]
    pngs = [png_bytes(v.rgb) for _, v in views]
    with tempfile.TemporaryDirectory() as tmp:
        data = DataFile(Path(tmp), 0, "trajectories", config.resolution, 0, 0)
        data.add_episode([trajectory_frame(v.rgb, v.depth, p, 0, 0, p) for p, v in views], pngs)
        stored = data.close()["size"]
    zstd = zstandard.ZstdCompressor()
    raw = sum(len(b) for b in pngs) + sum(len(zstd.compress(v.depth.tobytes())) for _, v in views)
    grid = len(zstd.compress(np.where(navmap.blocked[::5, ::5], 100, 0).astype(np.uint8)))
    n = len(views)
    return stored / n, raw / n + RAW_FRAME_OVERHEAD, grid + RAW_FILE_OVERHEAD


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
                        f"{human_size(needed)}, {human_size(free)} is free")


def _assemble(config: BuildConfig, plan: KindPlan, staging: Path, shards: int,
              seconds: float, panoramas: dict | None) -> KindResult:
    """Write a kind's metadata and pano's files from its shards' records (read back from the
    staging folder one at a time), then the manifest (last), and make the staging folder the
    root."""
    from .writer import write_meta

    kind, root = plan.kind, plan.root
    numbers = sorted(finished_shards(staging))
    if numbers != list(range(shards)):
        raise PanoError(f"{staging}: shards {sorted(set(range(shards)) - set(numbers))} are "
                        "missing; run the same command again")
    rows, files, rejections = [], {}, collections.Counter()
    for n in numbers:
        record = json.loads(record_path(staging, n).read_text())
        rows += record["rows"]
        files.update(record["files"])
        rejections.update(record["rejections"])

    def episodes():
        for n in numbers:
            yield from json.loads(record_path(staging, n).read_text())["episodes"]

    n_train = sum(r["split"] == "train" for r in rows)
    assert all(r["split"] == "train" for r in rows[:n_train]), "train episodes must come first"
    frames = write_meta(staging, config.repo_id(kind), kind, config.resolution, episodes(),
                        n_train)
    scene, navmap = scene_and_map(config)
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
        "raw_logs": {"written": config.raw, "files": sum(rel.startswith("raw/")
                                                         for rel in files)},
        "shards": shards, "scene_source": scene_source(config, scene),
    }
    if panoramas is not None:
        manifest["panoramas"] = panoramas
    write_manifest(staging, manifest, files, skip=BOOKKEEPING)
    finish(staging, root)
    end_errors = [r["end_error"] for r in rows if "end_error" in r]
    return KindResult(kind, root, "built", len(rows), frames, dict(rejections), end_errors,
                      dir_size(root), seconds)


class _Kind:
    """One kind being built: its staging folder, finished shards, shards in flight, bar."""

    def __init__(self, config: BuildConfig, plan: KindPlan, shards: int, log) -> None:
        from tqdm import tqdm

        self.plan, self.shards = plan, shards
        self.staging, done = open_staging(plan.root, config.config_sha256(plan.kind))
        if done:
            log(f"{config.repo_id(plan.kind)}: resuming from {len(done)} finished shard(s)")
        self.done = {n: (d["episodes"], d["frames"]) for n, d in done.items()}
        total = config.goals if plan.kind == "panoramas" else config.episodes
        self.bar = tqdm(total=total, desc=f"{config.env}-{plan.kind}", unit="ep",
                        dynamic_ncols=True, delay=0.5)
        self.bar.update(sum(e for e, _ in self.done.values()))
        self.frames = sum(f for _, f in self.done.values())
        self.inflight: collections.deque = collections.deque()
        self.t0 = time.time()

    def collect(self, block: bool = True, keep: int = 0) -> None:
        """Take in finished shards, oldest first, until ``keep`` are left in flight (waiting
        for them if ``block``, else only those done)."""
        while len(self.inflight) > keep and (block or self.inflight[0][1].done()):
            n, future = self.inflight.popleft()
            d = _result(future)  # the shard's summary
            self.done[n] = d["episodes"], d["frames"]
            self.bar.update(self.done[n][0])
            self.frames += self.done[n][1]
            elapsed = max(time.time() - self.t0, 1e-9)
            self.bar.set_postfix_str(f"{self.frames / elapsed:.0f} frames/s", refresh=False)

    def assemble(self, config: BuildConfig, panoramas: dict | None) -> KindResult:
        self.collect()
        self.bar.close()
        return _assemble(config, self.plan, self.staging, self.shards, time.time() - self.t0,
                         panoramas)


def _run(config: BuildConfig, plans: list[KindPlan], ex: Executor, log) -> list[KindResult]:
    """Run every unfinished shard and write each kind as soon as its shards are in.

    Panoramas shards (a few) are queued first. Trajectories shards need the frame counts of
    all earlier goals (their global frame indices), so goals are planned in order, a window of
    shards ahead of the renders, and at most that window of shards is in flight: the main
    process holds a bounded amount of plans and futures whatever the episode count.
    """
    results: dict[str, KindResult] = {p.kind: KindResult(p.kind, p.root, "up to date")
                                      for p in plans if p.action == "up to date"}
    todo = {p.kind: p for p in plans if p.action != "up to date"}
    window = 4 * config.workers
    panoramas = todo.get("panoramas")
    if panoramas is not None:
        shards = panorama_shards(config.goals)
        panoramas = _Kind(config, panoramas, len(shards), log)
        panoramas.inflight.extend((s.number, ex.submit(panorama_shard, config, s,
                                                       panoramas.staging))
                                  for s in shards if s.number not in panoramas.done)

    def panoramas_done(block: bool) -> None:
        if panoramas is not None and "panoramas" not in results:
            panoramas.collect(block)
            if not panoramas.inflight:
                results["panoramas"] = panoramas.assemble(config, None)

    if "trajectories" in todo:
        ranges = goal_ranges("trajectories", config.goals)
        traj = _Kind(config, todo["trajectories"], len(ranges), log)
        planning: dict[int, list] = {}
        per_goal = config.episodes_per_goal()
        episode = index = 0
        for n, goals in enumerate(ranges):
            for m in range(n, min(n + window, len(ranges))):  # plan a window ahead
                if m not in traj.done and m not in planning:
                    planning[m] = [ex.submit(plan_goal, config, g, traj.staging)
                                   for g in ranges[m]]
            if n in traj.done:
                episodes, frames = traj.done[n]
            else:
                frames = sum(_result(f) for f in planning.pop(n))
                episodes = sum(per_goal[g] for g in goals)
                shard = Shard("trajectories", n, goals, episode, index)
                traj.inflight.append((n, ex.submit(trajectory_shard, config, shard,
                                                   traj.staging)))
                traj.collect(keep=window)
            episode += episodes
            index += frames
            panoramas_done(block=False)
        panoramas_done(block=True)
        ref = panoramas_reference(config.root("panoramas"))
        results["trajectories"] = traj.assemble(config, ref)
    panoramas_done(block=True)
    return [results[p.kind] for p in plans]


def scene_source(config: BuildConfig, scene) -> dict:
    """Where the scene came from: a built-in's name, or an imported file's path, format,
    hashes, import options and the licence the user gave (``--license``)."""
    if scene.source is None:
        return {"format": "builtin", "name": config.env}
    keep = ("path", "format", "sha256", "files", "options")
    return {**{k: scene.source[k] for k in keep}, "license": config.license}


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
    parts = [f"{k} {est.frames[k]:,} frames ~{human_size(est.bytes[k])}" for k in kinds]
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
    scene_and_map(config)  # a robot that does not fit fails here, at once
    if dry_run:
        est = estimate_build(config)
        _log_estimate(config, est, list(est.frames), log)
        return []
    # every root the build reads or writes: trajectories refer to their panoramas root
    with locked([p.root for p in plans]), LocalExecutor(config.workers) as ex:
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
                f"{human_size(r.size)} in {r.seconds:.0f} s ({fps:.0f} frames/s) at {r.root}")
        lines.append(line)
        if r.kind == "trajectories":
            e = np.array(r.end_errors) * 100
            reasons = ", ".join(f"{k} {v}" for k, v in sorted(r.rejections.items())) or "none"
            lines.append(f"  goals {config.goals}; rejected {sum(r.rejections.values())} "
                         f"({reasons}); end error cm p50 {np.median(e):.1f}, "
                         f"p95 {np.percentile(e, 95):.1f}, max {e.max():.1f}")
    return lines
