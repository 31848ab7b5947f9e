"""Evaluation throughput against its raw cost, in one run.

    python pipelines/bench_eval.py --env house1 --models ~/.cache/pano/models [--episodes 40]

Runs ``pano-policy eval`` (the navigator, no-loc, by default) over a fresh episode set with
each ``--workers`` count, then renders and encodes exactly the frames those episodes saw in
one process (the raw cost of a step: one RGBD render and one encoder pass) and prints actions/s
and episodes/min of the harness beside render + encode frames/s, and the peak RSS.
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

from pano_dataset.build.config import lerobot_home
from pano_dataset.sim.pose import Pose2D
from pano_policy.evaluation.agents import AgentSpec
from pano_policy.evaluation.harness import RECORDS, read_records
from pano_policy.evaluation.run import EvalRequest, evaluate
from pano_policy.evaluation.world import world_from_dataset
from pano_policy.training.run import models_home


def raw_rates(data: Path, env: str, models: Path, records: dict, frames: int,
              threads: int) -> tuple[float, float, float]:
    """Frames/s of the poses the episodes visited, in this process with ``threads`` torch
    threads: render + encode (batch 1), render alone, encode alone."""
    import torch

    from pano_policy.navigator.navigator import model_folders
    from pano_policy.policies.loading import load_model

    torch.set_num_threads(threads)
    world = world_from_dataset(data, env)
    policy = load_model(model_folders(models, env, "loc", None)["policy"], "pano_nav")
    poses = [Pose2D(*p) for r in records.values() for p in r.poses[:-1]][:frames]
    start = time.perf_counter()
    rendered = [world.sim.render(pose) for pose in poses]
    render = time.perf_counter() - start
    start = time.perf_counter()
    with torch.no_grad():
        for frame in rendered:
            policy.encoder.embed(torch.as_tensor(frame.rgb[None]),
                                 torch.as_tensor(frame.depth[None]))
    encode = time.perf_counter() - start
    n = len(poses)
    return n / (render + encode), n / render, n / encode


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="house1")
    p.add_argument("--data", type=Path, default=lerobot_home() / "pano")
    p.add_argument("--models", type=Path, default=models_home())
    p.add_argument("--agent", default="navigator")
    p.add_argument("--variant", default="no-loc")
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--frames", type=int, default=3000, help="frames for the raw rate")
    args = p.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for workers in args.workers:
            out = Path(tmp) / f"w{workers}"
            spec = AgentSpec(args.agent, args.variant if args.agent == "navigator" else None,
                             models=args.models)
            result = evaluate(EvalRequest(args.env, args.data, spec, out, args.episodes,
                                          workers=workers, progress=False))
            t = result["throughput"]
            rows.append((workers, t["steps"], t["seconds"], t["steps_per_s"],
                         t["episodes_per_min"]))
            records = read_records(out / args.env / spec.tag() / RECORDS)
        raw = {t: raw_rates(args.data, args.env, args.models, records, args.frames, t)
               for t in (1, 2)}
    rss = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
              resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024
    print(f"\n{args.env}, {args.agent} {args.variant}, {args.episodes} episodes\n")
    print("| torch threads | render + encode frames/s | render | encode (batch 1) |")
    print("|---|---|---|---|")
    for t, (both, render, encode) in raw.items():
        print(f"| {t} | {both:.0f} | {render:.0f} | {encode:.0f} |")
    best = raw[1][0]
    print("\n| workers | actions | seconds | actions/s | episodes/min | harness per worker / "
          "raw render + encode (1 thread) |")
    print("|---|---|---|---|---|---|")
    for workers, steps, seconds, sps, epm in rows:
        print(f"| {workers} | {steps:,} | {seconds:.1f} | {sps:.0f} | {epm:.1f} | "
              f"{sps / workers / best:.0%} |")
    print(f"\npeak RSS (largest process) {rss:.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
