"""Benchmark: what a build costs beyond rendering, per frame and end to end.

    python pipelines/bench_build.py [--env house1] [--goals 4] [--resolutions 64 128 256]
                                    [--workers 1 N] [--kind trajectories|all] [--views V]
                                    [--pairs P]

1. The per-frame split (each stage timed alone on the same trajectories): plan (Dijkstra
   fields, tracebacks, discretization), collide (executing the actions with collision
   checks), render, PNG, parquet (arrow table, per-episode stats, file write) and MCAP (the
   raw logs) — on one worker, and on W workers at once (each timing its share of the goals:
   the per-frame costs under full load).
2. Goal-pair sampling (positives, hard negatives with their line-of-sight checks, easy
   negatives) in ms per pair, beside the render cost per frame.
3. End to end against the raw cost: a real ``build`` (``--kind``: panoramas + trajectories by
   default, or every kind with ``--views`` autoencoder views and ``--pairs`` pairs per class;
   raw logs on) of ``--goals`` goals x 10 trajectories with W workers, then render-only of
   exactly the poses it stored (read back from the datasets) with the same W workers. The
   ratio end-to-end / render-only frames/s is the target (>= 50 % at 128² in house1).
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from pano_dataset.build.config import BuildConfig, default_workers
from pano_dataset.build.executor import LocalExecutor
from pano_dataset.build.jobs import open_raw_log
from pano_dataset.build.kinds import get_kind, kinds_for
from pano_dataset.build.kinds.trajectories import plan_goal, trajectory_frame
from pano_dataset.build.run import build
from pano_dataset.build.world import world
from pano_dataset.expert.trajectories import execute
from pano_dataset.format.features import FRAME_NS, RGB, STATE, png_bytes
from pano_dataset.format.writer import DataFile
from pano_dataset.scenes import BUILTIN, load_scene
from pano_dataset.sim.actions import ACTION_NAMES
from pano_dataset.sim.pose import Pose2D

TRAJECTORIES_PER_GOAL = 10  # the workload: ten starts share each goal's Dijkstra field


def config_for(env: str, goals: int, resolution: int, workers: int = 1, out=None,
               kind: str = "trajectories", views: int = 200, pairs: int | None = None
               ) -> BuildConfig:
    return BuildConfig(env=env, scene_sha256=load_scene(env).sha256, kind=kind, goals=goals,
                       episodes=goals * TRAJECTORIES_PER_GOAL, views=views, pairs=pairs or goals,
                       resolution=resolution, workers=workers, out=out)


STAGES = ("render", "plan", "collide", "png", "parquet", "mcap")


def split(env: str, goals: int, resolution: int, mine: range) -> dict:
    """Seconds per stage for the goals ``mine`` of a ``goals``-goal config, in this process,
    and the frame count."""
    config = config_for(env, goals, resolution)
    sim = world(config).sim
    t = dict.fromkeys(STAGES, 0.0)
    trajectories = []
    for g in mine:
        t0 = time.perf_counter()
        trajectories += plan_goal(config, g).trajectories
        t["plan"] += time.perf_counter() - t0
    for tr in trajectories:  # collision-checked execution alone (planning did it once too)
        t0 = time.perf_counter()
        execute(sim, tr.start, tr.actions)
        t["collide"] += time.perf_counter() - t0
    t["plan"] -= t["collide"]
    with tempfile.TemporaryDirectory() as tmp:
        data = DataFile(Path(tmp), 0, get_kind("trajectories").features(resolution), 0, 0)
        for k, tr in enumerate(trajectories):
            t0 = time.perf_counter()
            views = [sim.render(p) for p in tr.poses]
            t1 = time.perf_counter()
            pngs = [png_bytes(v.rgb) for v in views]
            t2 = time.perf_counter()
            frames = [trajectory_frame(v.rgb, v.depth, p, int(a), tr.goal.index, tr.goal.pose)
                      for p, a, v in zip(tr.poses, tr.actions, views, strict=True)]
            data.add_episode(frames, {RGB: pngs})
            t3 = time.perf_counter()
            with open_raw_log(config, Path(tmp) / f"episode-{k:06d}.mcap") as log:
                log.write_plan(0, tr.plan)
                for i, (p, a, v) in enumerate(zip(tr.poses, tr.actions, views, strict=True)):
                    log.write_frame(i * FRAME_NS, p, v.rgb, v.depth, ACTION_NAMES[int(a)],
                                    tr.goal.pose, png=pngs[i])
            t4 = time.perf_counter()
            t["render"] += t1 - t0
            t["png"] += t2 - t1
            t["parquet"] += t3 - t2
            t["mcap"] += t4 - t3
        t0 = time.perf_counter()
        data.close()
        t["parquet"] += time.perf_counter() - t0
    return {"frames": sum(len(tr.poses) for tr in trajectories), **t}


def _render_poses(config: BuildConfig, poses: np.ndarray) -> int:
    sim = world(config).sim
    for x, y, yaw in poses:
        sim.render(Pose2D(float(x), float(y), float(yaw)))
    return len(poses)


def _stored_poses(config: BuildConfig) -> np.ndarray:
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = [pq.read_table(p, columns=[STATE]) for kind in kinds_for(config)
              for p in sorted((config.root(kind.name) / "data").rglob("*.parquet"))]
    return np.stack(pa.concat_tables(tables)[STATE].to_numpy(zero_copy_only=False))


def pair_sampling(env: str, goals: int, resolution: int, pairs: int) -> tuple[float, float]:
    """(ms per pair sampled, ms per frame rendered) for ``pairs`` pairs per class shared among
    ``goals`` goals, in this process."""
    from collections import Counter

    from pano_dataset.build.shards import share
    from pano_dataset.build.world import STREAM_PAIRS, seeded
    from pano_dataset.expert.pairs import sample_pairs

    config = config_for(env, goals, resolution, pairs=pairs)
    w = world(config)
    t0 = time.perf_counter()
    drawn = [p for g, n in enumerate(share(pairs, goals))
             for p in sample_pairs(w.navmap, w.goals[g].pose, n, seeded(config, STREAM_PAIRS, g),
                                   Counter())]
    t1 = time.perf_counter()
    for p in drawn[:200]:
        w.sim.render(p.pose)
    t2 = time.perf_counter()
    return 1000 * (t1 - t0) / len(drawn), 1000 * (t2 - t1) / min(200, len(drawn))


def end_to_end(config: BuildConfig) -> dict:
    """Frames/s of a real build and of rendering the same poses, with the same workers."""
    with tempfile.TemporaryDirectory() as tmp:
        config = dataclasses.replace(config, out=Path(tmp))
        t0 = time.perf_counter()
        build(config, log=lambda *_: None)
        t_build = time.perf_counter() - t0
        poses = _stored_poses(config)
    workers = config.workers
    chunks = np.array_split(poses, 8 * workers)
    with LocalExecutor(workers) as ex:
        t0 = time.perf_counter()
        # world() set-up (scene, map, simulator) counts in both, as in the build
        rendered = sum(f.result() for f in [ex.submit(_render_poses, config, c) for c in chunks])
        t_render = time.perf_counter() - t0
    return {"frames": rendered, "build_fps": rendered / t_build,
            "render_fps": rendered / t_render}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="house1", choices=list(BUILTIN))
    parser.add_argument("--goals", type=int, default=4, help="goals (x10 trajectories)")
    parser.add_argument("--resolutions", type=int, nargs="+", default=[64, 128, 256])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, default_workers()])
    parser.add_argument("--kind", default="trajectories", choices=["trajectories", "all"])
    parser.add_argument("--views", type=int, default=1000, help="with --kind all")
    parser.add_argument("--pairs", type=int, default=500, help="with --kind all: per class")
    parser.add_argument("--skip-split", action="store_true")
    args = parser.parse_args()
    import lerobot.datasets.lerobot_dataset  # noqa: F401  (imported before any timing)

    print(f"{args.env}, {args.goals} goals x {TRAJECTORIES_PER_GOAL} trajectories, "
          f"{default_workers()} cores\n")
    if not args.skip_split:
        print("per-frame split, ms per frame (per worker: each worker's own time)\n")
        print("| res | workers | frames | render | plan | collide | PNG | parquet | MCAP | "
              "total | render / total |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for res in args.resolutions:
            for w in args.workers:
                shares = [range(k, args.goals, w) for k in range(w)]
                with LocalExecutor(w) as ex:  # simulators live in workers only, as in a build
                    parts = [f.result() for f in [ex.submit(split, args.env, args.goals, res,
                                                            share) for share in shares]]
                frames = sum(p["frames"] for p in parts)
                ms = {k: 1000 * sum(p[k] for p in parts) / frames for k in STAGES}
                total = sum(ms.values())
                print(f"| {res}² | {w} | {frames} | {ms['render']:.2f} | {ms['plan']:.2f} | "
                      f"{ms['collide']:.3f} | {ms['png']:.2f} | {ms['parquet']:.2f} | "
                      f"{ms['mcap']:.2f} | {total:.2f} | {100 * ms['render'] / total:.0f} % |",
                      flush=True)
        print()
    print("goal-pair sampling vs rendering, one process\n")
    print("| res | pairs | sampling ms/pair | render ms/frame | sampling / render |")
    print("|---|---|---|---|---|")
    for res in args.resolutions:
        with LocalExecutor(1) as ex:
            sample, render = ex.submit(pair_sampling, args.env, args.goals, res,
                                       args.pairs).result()
        print(f"| {res}² | {2 * args.pairs} | {sample:.3f} | {render:.2f} | "
              f"{100 * sample / render:.1f} % |", flush=True)
    print()
    print(f"end to end (real build of {args.kind}, raw logs on) vs render-only of the same "
          "poses\n")
    print("| res | workers | frames | build frames/s | render-only frames/s | ratio |")
    print("|---|---|---|---|---|---|")
    for res in args.resolutions:
        for w in args.workers:
            r = end_to_end(config_for(args.env, args.goals, res, w, kind=args.kind,
                                      views=args.views, pairs=args.pairs))
            print(f"| {res}² | {w} | {r['frames']} | {r['build_fps']:.0f} | "
                  f"{r['render_fps']:.0f} | {100 * r['build_fps'] / r['render_fps']:.0f} % |",
                  flush=True)


if __name__ == "__main__":
    main()
