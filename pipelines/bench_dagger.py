"""DAgger's visit collection against its raw cost, in one run.

    python pipelines/bench_dagger.py --rollouts DAGGER/round-1/rollouts [--env house1]
        [--count 60] [--workers 1 2]

Takes the first ``--count`` rollouts of a finished DAgger rollout run and times the two steps
of ``pano_policy/training/dagger.collect``:

- **labelling** (``label_visits``: the expert's action at every pose) on each ``--workers``
  count (a pool's start included: spawning, each worker receiving the map), and **render +
  embed** (``embed_poses``, batches of 256, in this process);
- beside the raw costs in this process: the plan per pose alone, and with its geodesic length
  (what each pose cost before labelling skipped it); rendering alone; encoding alone (batches
  of 256).

Prints poses/s and frames/s and the peak RSS.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from contextlib import suppress
from pathlib import Path

import numpy as np

from pano_dataset.build.config import lerobot_home
from pano_dataset.expert.planner import GoalPlanner
from pano_dataset.sim.pose import Pose2D
from pano_policy.evaluation.episodes import EpisodeSet
from pano_policy.evaluation.harness import RECORDS, WorldArgs, read_records
from pano_policy.training import dagger
from pano_policy.training.run import load_autoencoder, models_home


def timed(fn, *args, **kwargs):
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - start


def raw_plans(world, episodes: EpisodeSet, records: dict, geodesic: bool) -> float:
    """Seconds to plan from every policy pose of ``records``, one planner per rollout."""
    start = time.perf_counter()
    for k, record in records.items():
        goal = episodes.episodes[k].goal
        planner = GoalPlanner(world.navmap, (goal.x, goal.y), world.planner)
        for p, code in zip(record.poses[:-1], record.phases, strict=True):
            if code in dagger.POLICY:
                with suppress(ValueError):  # off the free space: labelled NO_LABEL
                    planner.plan([(p[0], p[1])], geodesic=geodesic)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    import torch

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rollouts", type=Path, required=True,
                   help="a DAgger round's rollouts folder (holds <env>/navigator-loc*)")
    p.add_argument("--env", default="house1")
    p.add_argument("--data", type=Path, default=lerobot_home() / "pano")
    p.add_argument("--models", type=Path, default=models_home())
    p.add_argument("--count", type=int, default=60, help="rollouts to time (default 60)")
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = p.parse_args(argv)
    runs = sorted((args.rollouts / args.env).glob("navigator-loc*"))
    files = sorted((args.rollouts / args.env).glob("episodes-train-*.json.gz"))
    if not runs or not files:
        sys.exit(f"bench_dagger: no rollout run under {args.rollouts / args.env}")
    records = read_records(runs[0] / RECORDS)
    records = {k: records[k] for k in sorted(records)[:args.count]}
    episodes = EpisodeSet.load(files[0])
    world = WorldArgs(args.data, args.env).open()
    autoencoder, _ = load_autoencoder(args.models / "pano" / f"{args.env}-pano_autoencoder")
    encoder = autoencoder.encoder.eval()
    timings, labels = {}, []
    for workers in args.workers:
        arrays, timings[workers] = timed(dagger.label_visits, world, episodes, records,
                                         workers)
        labels.append(arrays["labels"])
    poses = arrays["poses"]
    n = len(poses)
    same = all(np.array_equal(labels[0], other) for other in labels[1:])
    _, embed = timed(dagger.embed_poses, world, encoder, poses, False)
    plan = raw_plans(world, episodes, records, geodesic=False)
    plan_geodesic = raw_plans(world, episodes, records, geodesic=True)
    frames, render = timed(lambda: [world.sim.render(Pose2D(*map(float, q))) for q in poses])
    start = time.perf_counter()
    with torch.inference_mode():
        for at in range(0, n, dagger.RENDER_BATCH):
            batch = frames[at:at + dagger.RENDER_BATCH]
            encoder.embed(np.stack([f.rgb for f in batch]), np.stack([f.depth for f in batch]))
    encode = time.perf_counter() - start
    rss = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
              resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024

    print(f"\n{args.env}: {len(records)} rollouts of {runs[0]}, {n:,} policy poses "
          f"(torch threads {torch.get_num_threads()})\n")
    print("| step | seconds | poses/s |")
    print("|---|---|---|")
    for workers, label in timings.items():
        print(f"| label_visits, {workers} process(es) | {label:.1f} | {n / label:.0f} |")
    print(f"| embed_poses (render + embed), 1 process | {embed:.1f} | {n / embed:.0f} |")
    print(f"| raw: plan per pose, 1 process | {plan:.1f} | {n / plan:.0f} |")
    print(f"| raw: plan with its geodesic per pose, 1 process | {plan_geodesic:.1f} | "
          f"{n / plan_geodesic:.0f} |")
    print(f"| raw: render, 1 process | {render:.1f} | {n / render:.0f} |")
    print(f"| raw: encode, batches of {dagger.RENDER_BATCH} | {encode:.1f} | {n / encode:.0f} |")
    print(f"\nlabels the same on every worker count: {same}; peak RSS (largest "
          f"process) {rss:.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
