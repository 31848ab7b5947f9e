"""Benchmark: where a trajectories build spends its time, per frame, on one worker.

    python pipelines/bench_build.py [--envs house1 area2] [--goals 4] [--starts 5] [--resolution 64]

For each env it plans (two Dijkstra fields per goal + tracebacks + discretization), executes
with collision checks, renders and writes with lerobot's writer the same trajectories the
build would make for its first goals, and prints the split render / plan / collide / write in
ms per frame, the planning cost as a share of the rendering cost (target <= 10 %), and the
raw render cost of the same poses for reference.
"""

from __future__ import annotations

import argparse
import itertools
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

from pano_dataset.config import PLANNER, BuildConfig, preset_values
from pano_dataset.expert import END_TOLERANCE, Trajectory, candidates, execute
from pano_dataset.jobs import goal_set, render_trajectory, scene_and_map, starts_rng, world
from pano_dataset.planner import GoalPlanner
from pano_dataset.scenes import BUILTIN, load_scene
from pano_dataset.writer import LeRobotWriter


def bench(env: str, goals: int, starts: int, resolution: int) -> dict:
    values = preset_values("default", env)
    config = BuildConfig(env=env, scene_sha256=load_scene(env).sha256, resolution=resolution,
                         goals=values["goals"], episodes=values["episodes"])
    _, navmap = scene_and_map(env, config.robot)
    _, _, sim, _ = world(config)
    t = {"plan": 0.0, "collide": 0.0, "render": 0.0, "write": 0.0}
    trajectories = []
    for goal in goal_set(config, navmap)[:goals]:
        t0 = time.perf_counter()
        planner = GoalPlanner(navmap, (goal.pose.x, goal.pose.y), PLANNER["factor"])
        stream = candidates(navmap, planner, goal, starts_rng(config, goal.index), config.robot,
                            Counter())
        cands = list(itertools.islice(stream, starts))
        t["plan"] += time.perf_counter() - t0
        for start, _, actions in cands:
            t0 = time.perf_counter()
            poses, collided = execute(sim, start, actions)
            t["collide"] += time.perf_counter() - t0
            if not collided and sim.pose.distance_to(goal.pose) <= END_TOLERANCE:
                trajectories.append((goal, poses, actions))
    episodes = []
    t0 = time.perf_counter()
    for goal, poses, actions in trajectories:
        traj = Trajectory(goal, poses, actions, poses[-1], 0.0, 0.0, 0, np.zeros((0, 2)))
        episodes.append(render_trajectory(config, (0, traj, None)))
    t["render"] = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        writer = LeRobotWriter(Path(tmp) / "root", "bench/trajectories", "trajectories",
                               resolution)
        for ep in episodes:
            writer.add_episode(ep)
        writer.finalize(len(episodes))
        t["write"] = time.perf_counter() - t0
    frames = sum(len(ep) for ep in episodes)
    return {"env": env, "frames": frames, "trajectories": len(episodes), **t}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=["house1", "area2"], choices=list(BUILTIN))
    parser.add_argument("--goals", type=int, default=4)
    parser.add_argument("--starts", type=int, default=5, help="trajectories per goal")
    parser.add_argument("--resolution", type=int, default=64)
    args = parser.parse_args()
    import lerobot.datasets.lerobot_dataset  # noqa: F401  (imported before any timing)

    print(f"one worker, {args.resolution}², {args.goals} goals x {args.starts} trajectories; "
          "ms per frame\n")
    print("| env | frames | frames/traj | render | plan | collide | write | total | "
          "plan / render |")
    print("|---|---|---|---|---|---|---|---|---|")
    for env in args.envs:
        r = bench(env, args.goals, args.starts, args.resolution)
        n = r["frames"]
        ms = {k: 1000 * r[k] / n for k in ("render", "plan", "collide", "write")}
        print(f"| {env} | {n} | {n / r['trajectories']:.0f} | {ms['render']:.2f} | "
              f"{ms['plan']:.2f} | {ms['collide']:.3f} | {ms['write']:.2f} | "
              f"{sum(ms.values()):.2f} | {100 * r['plan'] / r['render']:.1f} % |", flush=True)


if __name__ == "__main__":
    main()
