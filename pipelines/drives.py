"""How the final approach's drives would go under other clearance tests: at each 360° check
of a finished run, the check's frames are rendered again, matched against the goal panorama's,
and the drive to where a trusted match puts the goal is executed in the simulator whatever
the clearance test says. Then, for each test (the check's points thinned or not, and a margin
over the robot's radius), the drives it allows, how many of those collide and how many end
within 0.25 m of the goal; and, by the check's mean P(at goal), where the drives end.

    python pipelines/drives.py --run RUN_FOLDER [--margins 0.05,0.02,0]

The navigator's own test is the unthinned points with ``approach.DRIVE_MARGIN``
(docs/evaluation.md, "The final approach"). What it measures is the drives' safety at the
run's check poses, not a new run: a drive the test allows changes where the robot goes next.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from pano_dataset.build.config import lerobot_home
from pano_dataset.errors import PanoError
from pano_dataset.sim.actions import Action
from pano_dataset.sim.pose import Pose2D
from pano_dataset.sim.simulator import Simulator, panorama_poses
from pano_policy.evaluation.harness import PHASE_CODES, Record, open_run
from pano_policy.navigator import approach

NEAR = 0.25  # metres: a drive that ends this near the goal put the robot there
MEANS = (0.0, 0.3, 0.5, 0.7, 0.9, 1.01)  # bins of the check's mean P(at goal)


@dataclass(frozen=True)
class Drive:
    """One check's drive to where its trusted match puts the goal, executed in full."""

    mean: float | None
    """The check's mean P(at goal) (None where the run's record lacks it)."""
    clearance: dict[bool, float]
    """Metres from the straight drive to the nearest point the check saw, by ``thinned``."""
    collided: bool
    end: float
    """Metres from the goal where the drive left the robot (or where it collided)."""


def drives(sim: Simulator, record: Record) -> tuple[int, list[Drive]]:
    """The number of ``record``'s checks, and the drives of those whose match is trusted and
    puts the goal at least a step away."""
    robot = sim.robot
    goal = Pose2D(*record.goal)
    goal_points = approach.goal_points(
        np.stack([sim.render(p).depth for p in panorama_poses(goal)]), robot)
    checks, out = 0, []
    runs = itertools.groupby(enumerate(record.phases), key=lambda step: step[1])
    for code, steps in runs:
        if code != PHASE_CODES["check"]:
            continue
        start = Pose2D(*record.poses[next(steps)[0]])
        mean = record.check_means[checks] if checks < len(record.check_means) else None
        checks += 1
        frames = [sim.render(start.turned(robot.turn_step * (k + 1))).depth
                  for k in range(round(2 * math.pi / robot.turn_step))]
        seen = approach.check_points(frames, robot, thin=False)
        points = {True: approach.thinned(seen), False: seen}  # by thinned
        found = approach.match(points[True], goal_points)
        if found is None or not found.trusted:
            continue
        turns, forwards = approach.drive_steps(found, robot)
        if not forwards:
            continue
        clearance = {thin: approach.clearance(p, turns * robot.turn_step,
                                              forwards * robot.forward_step)
                     for thin, p in points.items()}
        sim.reset(start)
        for _ in range(abs(turns)):
            sim.step(Action.LEFT if turns > 0 else Action.RIGHT)
        collided = any(sim.step(Action.FORWARD).collided for _ in range(forwards))
        out.append(Drive(mean, clearance, collided, sim.pose.distance_to(goal)))
    return checks, out


def report(checks: int, found: list[Drive], radius: float, margins: list[float]) -> str:
    """The Markdown tables: per clearance test, and per check mean."""
    lines = [f"{checks} checks; {len(found)} with a trusted match and a drive of at least a "
             f"step ({sum(d.collided for d in found)} of those drives collide when driven "
             f"whatever the clearance)\n",
             "| clearance test | drives allowed | of those, collided | of those, ended within "
             f"{NEAR} m |", "|---|---|---|---|"]
    for thinned, margin in itertools.product((True, False), margins):
        ok = [d for d in found if d.clearance[thinned] > radius + margin]
        lines.append(f"| {'thinned' if thinned else 'unthinned'} points, radius + "
                     f"{margin * 100:g} cm | {len(ok)} | {sum(d.collided for d in ok)} | "
                     f"{sum(d.end <= NEAR for d in ok)} |")
    lines += ["", f"| check mean | drives | ended within {NEAR} m | ended over 0.5 m away |",
              "|---|---|---|---|"]
    for low, high in itertools.pairwise(MEANS):
        some = [d for d in found if d.mean is not None and low <= d.mean < high]
        lines.append(f"| {low:g}–{min(high, 1):g} | {len(some)} | "
                     f"{sum(d.end <= NEAR for d in some)} | {sum(d.end > 0.5 for d in some)} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", type=Path, required=True,
                   help="a finished no-loc run's folder (<eval>/<env>/<agent tag>)")
    p.add_argument("--data", type=Path, default=lerobot_home() / "pano")
    p.add_argument("--margins", default="0.05,0.02,0",
                   help="metres over the robot's radius to report, comma-separated")
    args = p.parse_args(argv)
    try:
        margins = [float(m) for m in args.margins.split(",")]
    except ValueError:
        p.error(f"--margins must be numbers of metres, comma-separated, got {args.margins!r}")
    if any(not math.isfinite(m) or m < 0 for m in margins):
        p.error(f"--margins must be metres >= 0, got {args.margins!r}")
    try:
        records, world = open_run(args.run, args.data)
    except PanoError as exc:
        sys.exit(f"drives: {exc}")
    env = world.env
    checks, found = 0, []
    for record in tqdm(records.values(), desc="checks again", unit="ep"):
        n, some = drives(world.sim, record)
        checks, found = checks + n, found + some
    print(f"{args.run} ({env}, {len(records)} episodes)\n")
    print(report(checks, found, world.sim.robot.radius, margins))
    return 0


if __name__ == "__main__":
    sys.exit(main())
