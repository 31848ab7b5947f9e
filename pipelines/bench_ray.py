"""Benchmark: builds on Ray against the process pool, what Ray costs per task, and what the
paper preset would cost on a cluster.

    python pipelines/bench_ray.py [--env house1] [--preset default] [--workers N]
                                  [--tasks 400] [--projection-goals 4] [--skip-build]

1. The same build (``--preset``, every kind, raw logs on) on the process pool of ``--workers``
   processes and on a local Ray started with as many CPUs: wall frames/s of each, the ratio
   (the target: Ray >= 90 % of the pool), equal content hashes, the driver's assembly time,
   peak RSS of this process and of its largest child.
2. Ray's per-task overhead: ``--tasks`` no-op tasks (a round trip each, ``--workers`` at
   once) beside the mean shard's own worker time in that build.
3. Shards shipped through Ray's object store instead of written to a shared filesystem: a
   mean-size shard's bytes made in a task, fetched by the driver and written to its disk, in
   MB/s, beside the bytes/s the build's workers produce.
4. On paper: the paper preset of the five built-ins (frames and bytes from each one's
   ``--dry-run`` estimate) from the per-frame worker cost of a small 256² build measured here
   (``--projection-goals`` goals x 10 trajectories, 1,000 views, 500 pairs per class): hours
   on 1, 4 and 16 nodes of 16 cores, the write rate the shared filesystem must sustain, and
   the driver's serial assembly.
"""

from __future__ import annotations

import argparse
import collections
import json
import resource
import tempfile
import time
from pathlib import Path

from pano_dataset.build import run as build_run
from pano_dataset.build.config import STARTS_PER_GOAL, BuildConfig, default_workers, preset_values
from pano_dataset.build.estimate import estimate
from pano_dataset.build.executor import LocalExecutor
from pano_dataset.build.kinds import kinds_for
from pano_dataset.scenes import BUILTIN, load_scene
from pano_dataset.sizes import dir_size, human_size

CORES_PER_NODE = 16
NODES = (1, 4, 16)


def config_for(env: str, preset: str, workers: int, out: Path, executor: str = "pool",
               **counts) -> BuildConfig:
    values = {**preset_values(preset, env), **counts}
    return BuildConfig(env=env, scene_sha256=load_scene(env).sha256, workers=workers, out=out,
                       executor=executor, **values)


def timed_build(config: BuildConfig) -> dict:
    """A real build: wall seconds, frames, bytes, shards, worker seconds, the driver's
    assembly seconds and the content hashes."""
    assembly = []
    real = build_run._assemble

    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return real(*args, **kwargs)
        finally:
            assembly.append(time.perf_counter() - t0)

    build_run._assemble = timed
    try:
        t0 = time.perf_counter()
        results = build_run.build(config, log=lambda *_: None)
        wall = time.perf_counter() - t0
    finally:
        build_run._assemble = real
    manifests = [json.loads((r.root / "pano" / "manifest.json").read_text()) for r in results]
    return {"wall": wall, "frames": sum(r.frames for r in results),
            "bytes": sum(dir_size(r.root) for r in results),
            "shards": sum(m["shards"] for m in manifests),
            "worker_seconds": sum(r.seconds for r in results), "assembly": sum(assembly),
            "hashes": {m["kind"]: m["content_sha256"] for m in manifests},
            "nodes": sum((collections.Counter(r.nodes) for r in results), collections.Counter())}


def noop() -> None:
    return None


def shard_bytes(size: int) -> bytes:
    """A shard's worth of incompressible bytes, made in the task (as a shard would be)."""
    import os

    return os.urandom(size)


def ray_overheads(workers: int, tasks: int, shard_size: int) -> dict:
    """Start-up of a local Ray (until its workers ran a task), per-task round trip of a no-op
    task, and driver-side MB/s of shard bytes fetched from
    the object store and written to disk, on a local Ray of ``workers`` CPUs."""
    import logging

    import ray

    t0 = time.perf_counter()
    ray.init(num_cpus=workers, include_dashboard=False, logging_level=logging.WARNING)
    try:
        task = ray.remote(num_cpus=1)(noop)
        ray.get([task.remote() for _ in range(workers * 4)])  # workers started
        startup = time.perf_counter() - t0
        t0 = time.perf_counter()
        pending = []
        for _ in range(tasks):
            pending.append(task.remote())
            if len(pending) >= workers:
                ray.get(pending.pop(0))
        ray.get(pending)
        per_task = (time.perf_counter() - t0) / tasks
        make = ray.remote(num_cpus=1)(shard_bytes)
        ray.get(make.remote(1024))
        with tempfile.TemporaryDirectory() as tmp:
            n = 2 * workers
            t0 = time.perf_counter()
            for k, ref in enumerate([make.remote(shard_size) for _ in range(n)]):
                Path(tmp, f"shard-{k}").write_bytes(ray.get(ref))
            ship = n * shard_size / (time.perf_counter() - t0)
    finally:
        ray.shutdown()
    return {"per_task": per_task, "ship_bytes_per_s": ship, "startup": startup}


def peak_rss() -> tuple[float, float]:
    """Peak RSS (MB) of this process and of its largest waited-for child."""
    return (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)


def projection(goals: int, workers: int, assembly_per_frame: float, per_task: float) -> None:
    """The paper preset of the five built-ins on 1, 4 and 16 nodes, from a small 256² build's
    per-frame worker cost measured here."""
    with tempfile.TemporaryDirectory() as tmp:
        small = timed_build(config_for("house1", "paper", workers, Path(tmp), goals=goals,
                                       episodes=goals * STARTS_PER_GOAL["paper"], views=1000,
                                       pairs=500))
    cost = small["worker_seconds"] / small["frames"]  # worker seconds per frame at 256²
    shard_s = small["worker_seconds"] / small["shards"]
    print(f"\n256² per-frame worker cost (house1, {small['frames']:,} frames, every kind, raw "
          f"logs): {1000 * cost:.1f} ms; a shard {shard_s:.1f} s of worker time\n")
    frames = size = 0
    with LocalExecutor(workers) as ex:
        for env in BUILTIN:
            config = config_for(env, "paper", workers, Path(tempfile.gettempdir()))
            est = estimate(config, ex, kinds_for(config))
            f, b = sum(est.frames.values()), sum(est.bytes.values())
            print(f"- {env}: {f:,} frames, {human_size(b)}")
            frames, size = frames + f, size + b
    print(f"- five built-ins: {frames:,} frames, {human_size(size)}\n")
    serial = frames * assembly_per_frame
    print("| nodes x 16 cores | render + write (h) | driver assembly (h, serial) | "
          "shared-FS write rate needed | tasks/s the driver hands out |")
    print("|---|---|---|---|---|")
    for nodes in NODES:
        cores = nodes * CORES_PER_NODE
        wall = frames * cost / cores
        print(f"| {nodes} x {CORES_PER_NODE} | {wall / 3600:.2f} | {serial / 3600:.2f} | "
              f"{size / wall / 1e6:.0f} MB/s | {cores / shard_s:.1f} "
              f"(Ray: {1 / per_task:.0f}/s at most) |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="house1", choices=list(BUILTIN))
    parser.add_argument("--preset", default="default", choices=["tiny", "default"])
    parser.add_argument("--workers", type=int, default=default_workers())
    parser.add_argument("--tasks", type=int, default=400)
    parser.add_argument("--projection-goals", type=int, default=4)
    parser.add_argument("--skip-build", action="store_true",
                        help="only the overheads and the projection (assembly from a tiny build)")
    args = parser.parse_args()
    import lerobot.datasets.lerobot_dataset  # noqa: F401  (imported before any timing)

    w = args.workers
    print(f"{args.env}, preset {args.preset}, {w} workers / Ray CPUs\n")
    runs = {}
    for executor in ("pool", "ray"):
        with tempfile.TemporaryDirectory() as tmp:
            preset = "tiny" if args.skip_build else args.preset
            config = config_for(args.env, preset, w, Path(tmp), executor)
            runs[executor] = timed_build(config)
    pool, ray_run = runs["pool"], runs["ray"]
    print("| executor | frames | wall s | frames/s | of the pool | driver assembly s | "
          "per machine |")
    print("|---|---|---|---|---|---|---|")
    for name, r in runs.items():
        fps = r["frames"] / r["wall"]
        print(f"| {name} | {r['frames']:,} | {r['wall']:.1f} | {fps:.0f} | "
              f"{100 * fps / (pool['frames'] / pool['wall']):.1f} % | {r['assembly']:.1f} | "
              + ", ".join(f"{n} {f / r['wall']:.0f} frames/s" for n, f in r["nodes"].items())
              + " |")
    same = pool["hashes"] == ray_run["hashes"]
    print(f"\ncontent hashes equal: {same} ({', '.join(sorted(pool['hashes']))})")
    me, child = peak_rss()
    print(f"peak RSS: this process {me:.0f} MB, largest child {child:.0f} MB")

    shard_s = pool["worker_seconds"] / pool["shards"]
    shard_size = int(pool["bytes"] / pool["shards"])
    over = ray_overheads(w, args.tasks, shard_size)
    print(f"\nRay start-up (init until {w} workers ran a task): {over['startup']:.1f} s")
    print(f"Ray per task (no-op round trip, {w} at once): {1000 * over['per_task']:.2f} ms, "
          f"against {shard_s:.2f} s of worker time in a mean shard "
          f"({100 * over['per_task'] / shard_s:.3f} %)")
    produced = pool["bytes"] / pool["wall"]
    print(f"shipping shards through the object store to the driver's disk: "
          f"{over['ship_bytes_per_s'] / 1e6:.0f} MB/s (mean shard {human_size(shard_size)}), "
          f"against {produced / 1e6:.1f} MB/s the {w} workers produce")
    projection(args.projection_goals, w, pool["assembly"] / pool["frames"], over["per_task"])


if __name__ == "__main__":
    main()
