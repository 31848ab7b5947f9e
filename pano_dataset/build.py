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
import concurrent.futures
import itertools
import json
import math
import shutil
import time
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import DATASET_VERSIONS, NEEDS, PLANNER, BuildConfig, generator_info
from .errors import PanoError
from .executor import Executor, LocalExecutor
from .features import PAIR_KINDS
from .jobs import (
    SHARD_JOBS,
    fixed_shards,
    plan_goal,
    scene_and_map,
    starts_rng,
    trajectory_shard,
    world,
)
from .manifest import read_manifest, write_episodes, write_manifest, write_scene
from .pairs import pair_episodes
from .shards import EPISODES_PER_SHARD, Shard, finished_shards, goal_ranges, record_path
from .sizes import dir_size, human_size
from .staging import BOOKKEEPING, finish, locked, open_staging

PROBE_GOALS = 8  # goals whose first trajectories are planned to estimate frames/trajectory
PROBE_STARTS = 6  # trajectories planned (not rendered) per probed goal
PROBE_FRAMES = 48  # frames rendered (along them, and at random poses) for bytes per frame
PROBE_STREAM = 99  # seed stream of the random probe poses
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
    counts: dict = field(default_factory=dict)  # the manifest's
    end_errors: list = field(default_factory=list)
    size: int = 0
    seconds: float = 0.0  # worker seconds (kinds share the workers: frames/s is per worker)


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


def _probe_bytes(config: BuildConfig, poses: list | None) -> tuple[float, float, float]:
    """Bytes per frame of views at ``poses`` (None: at random free poses, like the views of
    every kind but trajectories) written by the dataset's own writer, bytes per frame in the
    raw logs (the same PNG, depth in zstd chunks), and bytes per raw log file (its map)."""
    import tempfile

    import zstandard

    from .features import png_bytes, trajectory_frame
    from .writer import DataFile

    _, navmap, sim, _ = world(config)
    if poses is None:
        poses = navmap.sample_poses(np.random.default_rng([config.seed, PROBE_STREAM]),
                                    PROBE_FRAMES)
    views = [(pose, sim.render(pose)) for pose in poses]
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


def estimate(config: BuildConfig, ex: Executor, kinds: list[str]) -> Estimate:
    """Frames and bytes of ``kinds``: trajectories from the first trajectories of a few goals
    spread over the goal set (planned in parallel); bytes per frame from views rendered along
    them and at random poses, written by the dataset's own writer."""
    still = ex.submit(_probe_bytes, config, None)
    per_traj, probe = 1.0, {}
    if "trajectories" in kinds:
        picks = sorted({round(k * (config.goals - 1) / (PROBE_GOALS - 1))
                        for k in range(PROBE_GOALS)})
        probes = [f.result() for f in [ex.submit(_probe_goal, config, g) for g in picks]]
        lengths = [n for ls, _ in probes for n in ls]
        poses = [p for _, ps in probes for p in ps]
        per_traj = float(np.mean(lengths)) if lengths else 1.0
        if poses:
            probe["trajectories"] = ex.submit(_probe_bytes, config,
                                              poses[:PROBE_FRAMES]).result()
    still = still.result()
    n_views, n_pairs = len(config.view_episodes()), len(pair_episodes(config))
    frames = {"panoramas": 8 * config.goals, "trajectories": int(round(per_traj * config.episodes)),
              "autoencoder": config.views, "goal_pairs": 2 * config.pairs}
    episodes = {"panoramas": config.goals, "trajectories": config.episodes,
                "autoencoder": n_views, "goal_pairs": n_pairs}
    raw_files = {"panoramas": len(goal_ranges("panoramas", config.goals)),
                 "trajectories": config.episodes,
                 "autoencoder": math.ceil(n_views / EPISODES_PER_SHARD),
                 "goal_pairs": math.ceil(n_pairs / EPISODES_PER_SHARD)}
    size = {}
    for k in kinds:
        per_frame, raw_frame, raw_file = probe.get(k, still)
        size[k] = int(frames[k] * per_frame + episodes[k] * EPISODE_OVERHEAD + ROOT_OVERHEAD)
        if config.raw:
            size[k] += int(frames[k] * raw_frame + raw_files[k] * raw_file)
    return Estimate({k: frames[k] for k in kinds}, size, per_traj)


def _check_disk(config: BuildConfig, needed: int) -> None:
    probe = config.root("panoramas")
    while not probe.exists():
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if free < needed * 1.2 + 50e6:
        raise PanoError(f"not enough free disk at {probe}: the build needs about "
                        f"{human_size(needed)}, {human_size(free)} is free")


def _counts(config: BuildConfig, kind: str, rows: list[dict], frames: int,
            rejections: collections.Counter) -> dict:
    """The manifest's ``counts`` of a kind: episodes, frames, splits and what is kind's own."""
    n_train = sum(r["split"] == "train" for r in rows)
    counts = {"episodes": len(rows), "frames": frames, "train_episodes": n_train,
              "test_episodes": len(rows) - n_train,
              "train_frames": sum(r["num_frames"] for r in rows[:n_train]),
              "rejected": sum(rejections.values()), "rejections": dict(rejections)}
    if kind != "autoencoder":
        counts["goals"] = config.goals
    if kind == "goal_pairs":
        counts.update({f"{name}s": sum(r[f"{name}s"] for r in rows) for name in PAIR_KINDS})
    return counts


def _assemble(config: BuildConfig, plan: KindPlan, staging: Path, shards: int,
              seconds: float) -> KindResult:
    """Write a kind's metadata and pano's files from its shards' records (read back from the
    staging folder one at a time), the dataset card, then the manifest (last), and make the
    staging folder the root. ``seconds``: the worker time its shards took."""
    from .card import write_card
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
    scene, navmap = scene_and_map(config.env, config.robot)
    write_episodes(staging, rows)
    write_scene(staging, scene, navmap)
    manifest = {
        "dataset_version": DATASET_VERSIONS[kind], "kind": kind, "env": config.env,
        "repo_id": config.repo_id(kind), "generator": generator_info(),
        "config": config.content(kind), "config_sha256": config.config_sha256(kind),
        "scene_sha256": config.scene_sha256, "scene_source": scene.source,
        "seed": config.seed, "command": config.command,
        "counts": _counts(config, kind, rows, frames, rejections),
        "raw_logs": {"written": config.raw, "files": sum(rel.startswith("raw/")
                                                         for rel in files)},
        "shards": shards,
    }
    if "panoramas" in NEEDS[kind]:
        manifest["panoramas"] = panoramas_reference(config.root("panoramas"))
    write_card(staging, manifest)
    write_manifest(staging, manifest, files, skip=BOOKKEEPING)
    finish(staging, root)
    end_errors = [r["end_error"] for r in rows if "end_error" in r]
    return KindResult(kind, root, "built", len(rows), frames, manifest["counts"], end_errors,
                      dir_size(root), seconds)


class _Kind:
    """One kind being built: its staging folder, finished shards, shards waiting to be
    submitted and in flight, its progress bar."""

    def __init__(self, config: BuildConfig, plan: KindPlan, shards: list[Shard] | int,
                 log) -> None:
        from tqdm import tqdm

        self.plan = plan
        self.shards = shards if isinstance(shards, int) else len(shards)
        self.staging, done = open_staging(plan.root, config.config_sha256(plan.kind))
        if done:
            log(f"{config.repo_id(plan.kind)}: resuming from {len(done)} finished shard(s)")
        self.done = done  # shard number -> its summary (episodes, frames, seconds)
        self.pending = collections.deque(
            () if isinstance(shards, int) else (s for s in shards if s.number not in self.done))
        self.submitting = False  # trajectories: shards are still being planned and submitted
        total = {"panoramas": config.goals, "trajectories": config.episodes,
                 "autoencoder": config.views, "goal_pairs": 2 * config.pairs}[plan.kind]
        self.unit = "ep" if plan.kind in ("panoramas", "trajectories") else "frames"
        self.bar = tqdm(total=total, desc=f"{config.env}-{plan.kind}", unit=self.unit,
                        dynamic_ncols=True, delay=0.5)
        self.bar.update(sum(self._progress(d) for d in done.values()))
        self.frames = sum(d["frames"] for d in done.values())
        self.inflight: collections.deque = collections.deque()
        self.t0 = time.time()

    def _progress(self, summary: dict) -> int:
        return summary["episodes" if self.unit == "ep" else "frames"]

    @property
    def complete(self) -> bool:
        return not (self.pending or self.inflight or self.submitting)

    def top_up(self, ex: Executor, config: BuildConfig, window: int) -> None:
        """Submit waiting shards until ``window`` are in flight."""
        while self.pending and len(self.inflight) < window:
            shard = self.pending.popleft()
            self.inflight.append((shard.number, ex.submit(SHARD_JOBS[shard.kind], config,
                                                          shard, self.staging)))

    def collect(self, block: bool = True, keep: int = 0) -> None:
        """Take in finished shards, oldest first, until ``keep`` are left in flight (waiting
        for them if ``block``, else only those done)."""
        while len(self.inflight) > keep and (block or self.inflight[0][1].done()):
            n, future = self.inflight.popleft()
            self.done[n] = d = _result(future)  # the shard's summary
            self.bar.update(self._progress(d))
            self.frames += d["frames"]
            elapsed = max(time.time() - self.t0, 1e-9)
            self.bar.set_postfix_str(f"{self.frames / elapsed:.0f} frames/s", refresh=False)

    def assemble(self, config: BuildConfig) -> KindResult:
        self.bar.close()
        return _assemble(config, self.plan, self.staging, self.shards,
                         sum(d["seconds"] for d in self.done.values()))


def _run(config: BuildConfig, plans: list[KindPlan], ex: Executor, log) -> list[KindResult]:
    """Run every unfinished shard and write each kind as soon as its shards are in (and the
    kinds it refers to are written).

    Kinds whose shards the config fixes keep a window of shards in flight each, topped up as
    they finish. Trajectories shards need the frame counts of all earlier goals (their global
    frame indices), so goals are planned in order, a window of shards ahead of the renders, and
    at most that window is in flight: the main process holds a bounded amount of plans and
    futures whatever the counts.
    """
    results: dict[str, KindResult] = {p.kind: KindResult(p.kind, p.root, "up to date")
                                      for p in plans if p.action == "up to date"}
    todo = {p.kind: p for p in plans if p.action != "up to date"}
    window = 4 * config.workers
    kinds = {kind: _Kind(config, plan, fixed_shards(config, kind), log)
             for kind, plan in todo.items() if kind != "trajectories"}
    if "trajectories" in todo:
        ranges = goal_ranges("trajectories", config.goals)
        kinds["trajectories"] = traj = _Kind(config, todo["trajectories"], len(ranges), log)
        traj.submitting = True

    def step() -> None:
        """Take in what finished, keep every window full, write every kind that is ready."""
        for k in kinds.values():
            k.collect(block=False)
            k.top_up(ex, config, window)
        for kind, k in kinds.items():
            if kind not in results and k.complete and all(n in results for n in NEEDS[kind]):
                results[kind] = k.assemble(config)

    step()
    if "trajectories" in todo:
        planning: dict[int, list] = {}
        per_goal = config.episodes_per_goal()
        episode = index = 0
        for n, goals in enumerate(ranges):
            for m in range(n, min(n + window, len(ranges))):  # plan a window ahead
                if m not in traj.done and m not in planning:
                    planning[m] = [ex.submit(plan_goal, config, g, traj.staging)
                                   for g in ranges[m]]
            episodes = sum(per_goal[g] for g in goals)
            if n in traj.done:
                frames = traj.done[n]["frames"]
            else:
                frames = sum(_result(f) for f in planning.pop(n))
                shard = Shard("trajectories", n, goals, range(episode, episode + episodes),
                              index)
                traj.inflight.append((n, ex.submit(trajectory_shard, config, shard,
                                                   traj.staging)))
                traj.collect(keep=window)
            episode += episodes
            index += frames
            step()
        traj.submitting = False
    while len(results) < len(plans):
        step()
        futures = [f for k in kinds.values() for _, f in k.inflight]
        if futures:
            concurrent.futures.wait(futures, return_when=concurrent.futures.FIRST_COMPLETED)
    return [results[p.kind] for p in plans]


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


def _log_estimate(config: BuildConfig, est: Estimate, log) -> None:
    parts = [f"{k} {est.frames[k]:,} frames ~{human_size(est.bytes[k])}" for k in est.frames]
    per_traj = (f" (about {est.frames_per_trajectory:.0f} frames per trajectory)"
                if "trajectories" in est.frames else "")
    log(f"estimate: {', '.join(parts)}{per_traj}; {config.workers} worker(s)")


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
        with LocalExecutor(config.workers) as ex:
            _log_estimate(config, estimate(config, ex, [p.kind for p in plans]), log)
        return []
    # every root the build reads or writes: trajectories and pairs refer to their panoramas
    with locked([p.root for p in plans]), LocalExecutor(config.workers) as ex:
        est = estimate(config, ex, [p.kind for p in todo])
        _log_estimate(config, est, log)
        _check_disk(config, sum(est.bytes.values()))
        return _run(config, plans, ex, log)


def summary_lines(config: BuildConfig, results: list[KindResult], seconds: float
                  ) -> list[str]:
    """Per kind: what was written, how big, how fast; then the whole build (``seconds``
    wall)."""
    lines = []
    for r in results:
        if r.status != "built":
            lines.append(f"{config.repo_id(r.kind)}: up to date at {r.root}")
            continue
        fps = r.frames / r.seconds if r.seconds else math.inf
        lines.append(f"{config.repo_id(r.kind)}: {r.episodes:,} episodes, {r.frames:,} frames, "
                     f"{human_size(r.size)}, {fps:.0f} frames/s per worker, at {r.root}")
        c = r.counts
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(c["rejections"].items())) or "none"
        if r.kind == "trajectories":
            e = np.array(r.end_errors) * 100
            lines.append(f"  goals {config.goals}; rejected {c['rejected']} ({reasons}); end "
                         f"error cm p50 {np.median(e):.1f}, p95 {np.percentile(e, 95):.1f}, "
                         f"max {e.max():.1f}")
        elif r.kind == "goal_pairs":
            lines.append("  " + ", ".join(f"{c[f'{n}s']:,} {n.replace('_', ' ')}s"
                                          for n in PAIR_KINDS)
                         + f"; candidates rejected: {reasons}")
    built = [r for r in results if r.status == "built"]
    if built:
        frames = sum(r.frames for r in built)
        lines.append(f"built {len(built)} dataset(s): {frames:,} frames, "
                     f"{human_size(sum(r.size for r in built))} in {seconds:.0f} s "
                     f"({frames / max(seconds, 1e-9):.0f} frames/s, {config.workers} "
                     "worker(s))")
    return lines
