"""Which of a finished evaluation's collisions the camera saw coming: the depth guard's test
(``approach.step_blocked``, what ``pano-policy eval --guard`` turns at) on the frame before
each colliding forward, and on a random sample of the forwards that did not collide.

    python pipelines/collisions.py --run ~/.cache/pano/eval/house2/navigator-no-loc [--sample 2000]

The robot does not move on a colliding forward, so a collided episode's last pose is where it
stood and faced when it drove into something: its frame is rendered again there. High
recall on the first row and a low rate on the second say the guard would help the run's agent
(docs/evaluation.md, "The depth guard").
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from pano_dataset.build.config import lerobot_home
from pano_dataset.errors import PanoError
from pano_dataset.sim.pose import Pose2D
from pano_policy.evaluation.harness import PHASE_CODES, open_run
from pano_policy.navigator.approach import step_blocked

SEED_STREAM = 23  # seed stream of the sample of forwards that did not collide


def forwards(records: dict) -> tuple[list[list[float]], list[list[float]]]:
    """The poses of the colliding forwards (each collided episode's last) and of the policy
    forwards that moved."""
    hit, moved = [], []
    for record in records.values():
        if record.outcome.collided:
            hit.append(record.poses[-1])
        steps = zip(record.poses[:-1], record.poses[1:], record.phases, strict=False)
        moved += [a for a, b, code in steps if code == PHASE_CODES["policy"] and a[:2] != b[:2]]
    return hit, moved


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", type=Path, required=True,
                   help="a finished run's folder (<eval>/<env>/<agent tag>)")
    p.add_argument("--data", type=Path, default=lerobot_home() / "pano")
    p.add_argument("--sample", type=int, default=2000,
                   help="forwards that did not collide to test (default 2,000)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.sample < 1:
        p.error(f"--sample must be at least 1, got {args.sample}")
    try:
        records, world = open_run(args.run, args.data)
    except PanoError as exc:
        sys.exit(f"collisions: {exc}")
    env = world.env
    hit, moved = forwards(records)
    rng = np.random.default_rng([args.seed, SEED_STREAM])
    sample = [moved[k] for k in rng.choice(len(moved), min(args.sample, len(moved)),
                                            replace=False)]
    robot = world.sim.robot

    def turned(poses: list) -> int:
        return sum(step_blocked(world.sim.render(Pose2D(*pose)).depth, robot) for pose in poses)

    print(f"{args.run} ({env}, {len(records)} episodes)\n")
    print("| forwards | tested | the guard would turn at |\n|---|---|---|")
    print(f"| that collided | {len(hit)} | {turned(hit)} |")
    print(f"| that did not (a random sample of {len(moved):,}) | {len(sample)} | "
          f"{turned(sample)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
