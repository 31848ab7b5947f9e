"""Benchmark: navigation-map build and RGBD render throughput for every built-in env.

    python pipelines/bench_render.py [--envs house2 area1] [--frames 200] [--workers N]

Prints, per env: navmap build time and peak memory (traced allocations and process peak
RSS), and RGB+depth frames/s at 64, 128 and 256 pixels on one worker and on all workers.
Each figure is set beside the raw cost of the same render in a bare textured room (one room,
one body) measured in the same run, so the scene's own cost is visible.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import time
import tracemalloc
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from pano_dataset.scenes import BUILTIN, load_scene
from pano_dataset.scenes.spec import Box, Room, Scene
from pano_dataset.scenes.textures import Material
from pano_dataset.sim.navmap import NavMap
from pano_dataset.sim.robot import RobotConfig
from pano_dataset.sim.simulator import Simulator

RESOLUTIONS = (64, 128, 256)
BARE = "bare-room"


def bare_room() -> Scene:
    """A 5 m x 4 m room: floor, four walls, ceiling, one texture — the cheapest real scene."""
    m = [Material("paint", "paint", 0.3, 1)]
    w, d, h, t = 5.0, 4.0, 2.6, 0.06
    boxes = [Box((0, 0, -0.05), (w, d, 0), 0, "floor", 1.5, "+z"),
             Box((0, 0, h), (w, d, h + 0.05), 0, "ceiling", 3.0, "-z"),
             Box((0, 0, 0), (w, t, h), 0, "wall", 1.3, "+y"),
             Box((0, d - t, 0), (w, d, h), 0, "wall", 1.3, "-y"),
             Box((0, 0, 0), (t, d, h), 0, "wall", 1.3, "+x"),
             Box((w - t, 0, 0), (w, d, h), 0, "wall", 1.3, "-x")]
    return Scene(BARE, [Room("room 1", "room", (t, t, w - t, d - t))], [], boxes, m, h,
                 (0.0, 0.0, w, d), "bench")


def _scene(name: str) -> Scene:
    return bare_room() if name == BARE else load_scene(name)


def _poses(name: str, n: int, seed: int):
    scene = _scene(name)
    return NavMap.from_scene(scene).sample_poses(np.random.default_rng(seed), n)


def _render_job(args: tuple[str, int, int, int]) -> tuple[int, float]:
    """Render ``n`` frames at seeded poses; returns (frames, seconds spent rendering)."""
    name, resolution, n, seed = args
    poses = _poses(name, n, seed)
    with Simulator(_scene(name), resolution=resolution, renderer="tiny") as sim:
        sim.render(poses[0])  # warm-up: mesh load and texture upload
        t0 = time.perf_counter()
        for p in poses:
            sim.render(p)
        return n, time.perf_counter() - t0


def render_fps(pool: ProcessPoolExecutor | None, name: str, resolution: int, frames: int,
               workers: int) -> float:
    """Frames per second of rendering alone, over ``workers`` processes in parallel."""
    if pool is None:
        n, secs = _render_job((name, resolution, frames, 0))
        return n / secs
    jobs = [(name, resolution, frames, k) for k in range(workers)]
    results = list(pool.map(_render_job, jobs))
    # every worker renders the same count at once: the slowest one sets the wall time
    return sum(n for n, _ in results) / max(s for _, s in results)


def navmap_cost(name: str) -> tuple[float, float, float]:
    """(seconds, traced peak MiB, free area m²) of building the env's navigation map."""
    scene = _scene(name)
    tracemalloc.start()
    t0 = time.perf_counter()
    navmap = NavMap.from_scene(scene, RobotConfig())
    secs = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return secs, peak / 2**20, navmap.free_area


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=list(BUILTIN), choices=list(BUILTIN))
    parser.add_argument("--frames", type=int, default=200, help="frames per worker at 64 px "
                        "(halved at 128, quartered at 256)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, renderer tiny")
    print("\n## navmap build (1 cm)\n")
    print("| env | cells | build s | traced peak MiB | free m² |")
    print("|---|---|---|---|---|")
    for name in args.envs:
        secs, peak, free = navmap_cost(name)
        x0, y0, x1, y1 = load_scene(name).bounds
        cells = (x1 - x0 + 1) * (y1 - y0 + 1) * 1e4
        print(f"| {name} | {cells / 1e6:.1f}M | {secs:.2f} | {peak:.0f} | {free:.0f} |")
    print(f"\nprocess peak RSS after all maps: "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")

    print(f"\n## render RGB+depth, frames/s (1 worker | {args.workers} workers); "
          f"x = cost relative to the bare room\n")
    header = " | ".join(f"{r}² 1w | {r}² {args.workers}w" for r in RESOLUTIONS)
    print(f"| env | {header} |")
    print("|---|" + "---|" * (2 * len(RESOLUTIONS)))
    with ProcessPoolExecutor(args.workers) as pool:
        table: dict[str, list[float]] = {}
        for name in [BARE, *args.envs]:
            row = []
            for r in RESOLUTIONS:
                frames = max(20, args.frames * 64 // r)
                row += [render_fps(None, name, r, frames, 1),
                        render_fps(pool, name, r, frames, args.workers)]
            table[name] = row
            cells = []
            for k, fps in enumerate(row):
                rel = table[BARE][k] / fps
                cells.append(f"{fps:.0f}" + ("" if name == BARE else f" ({rel:.1f}x)"))
            print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
    if "house2" in table:
        i128 = 2 * RESOLUTIONS.index(128)
        for name in ("area1", "area2"):
            if name in table:
                ratio = table["house2"][i128] / table[name][i128]
                print(f"\n128² one worker: {name} costs {ratio:.2f}x house2 per frame "
                      f"(target <= 2x)")


if __name__ == "__main__":
    main()
