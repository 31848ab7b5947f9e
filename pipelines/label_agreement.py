"""How far the expert's own actions are a function of where the robot stands: the agreement
of each frame's action with that of the nearest frame of another trajectory to the same goal.

    python pipelines/label_agreement.py ~/.cache/huggingface/lerobot/pano/house1-trajectories
                                        [--seed 0] [--yaw-metres 0.573]

The policy is scored on the expert's actions, so where two trajectories pass the same pose on
the way to the same goal and the expert acts differently, no view of that pose can be right
for both: the agreement of near-identical poses bounds the accuracy a policy can reach on
these labels. Frames of a held-out fifth of the training goals' trajectories (the paper's
split, seeded) are matched to the nearest frame, to the same goal, of the other four fifths by
pose — position in metres and heading as a point on a circle of ``--yaw-metres`` (0.573 m:
10° counts as 0.1 m, one turn as one step forward) — and the table gives the agreement by the
match's distance, beside always-forward and a 1-nearest-neighbour classifier on the pose.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

BINS = [(0.0, 0.02), (0.02, 0.05), (0.05, 0.1), (0.1, 0.2), (0.2, 0.5), (0.5, np.inf)]


def nearest_agreement(root: Path, seed: int, yaw_metres: float) -> dict:
    """Per held-out frame (row ``query``): its match (row ``match``), their pose distance and
    whether their actions agree; and the held-out frames' always-forward accuracy."""
    import pyarrow.parquet as pq
    from scipy.spatial import cKDTree

    from pano_dataset.read.arrays import column, vectors

    state = vectors(root, "observation.state")
    action = vectors(root, "action").argmax(1)
    goal, episode = column(root, "goal.index"), column(root, "episode_index")
    table = pq.read_table(root / "pano" / "episodes.parquet").to_pydict()
    split = dict(zip(table["episode_index"], table["split"], strict=True))
    moving = action < 3  # the last frame of each episode is stop, a goal checker's business
    train_goal = np.array([split[int(e)] == "train" for e in episode])
    episodes = np.unique(episode[train_goal])
    held = np.random.default_rng(seed).permutation(episodes)[: len(episodes) // 5]
    query = np.isin(episode, held) & moving & train_goal
    reference = ~np.isin(episode, held) & moving & train_goal
    pose = np.stack([state[:, 0], state[:, 1], yaw_metres * np.cos(state[:, 2]),
                     yaw_metres * np.sin(state[:, 2])], 1)
    rows, matches, distance = [], [], []
    for g in np.unique(goal[query]):
        ref, q = np.flatnonzero(reference & (goal == g)), np.flatnonzero(query & (goal == g))
        if len(ref):
            d, i = cKDTree(pose[ref]).query(pose[q], k=1)
            rows.append(q)
            matches.append(ref[i])
            distance.append(d)
    if not rows:
        raise SystemExit(f"{root}: no goal has trajectories both held out and kept (one "
                         "trajectory per goal?): nothing to compare")
    rows, matches = np.concatenate(rows), np.concatenate(matches)
    return {"query": rows, "match": matches, "distance": np.concatenate(distance),
            "agree": action[rows] == action[matches], "pose": pose,
            "forward": float((action[query] == 0).mean())}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path, help="a <env>-trajectories dataset root")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--yaw-metres", type=float, default=0.1 / np.deg2rad(10))
    args = ap.parse_args(argv)
    r = nearest_agreement(args.root, args.seed, args.yaw_metres)
    d, agree = r["distance"], r["agree"]
    print(f"{args.root.name}: {len(d):,} held-out frames; always forward {r['forward']:.3f}, "
          f"1-NN on the pose {agree.mean():.3f}\n")
    print("| nearest frame's pose distance | share of frames | same action |\n|---|---|---|")
    for lo, hi in BINS:
        m = (d >= lo) & (d < hi)
        label = f"{lo:g}–{hi:g}" if np.isfinite(hi) else f"≥ {lo:g}"
        print(f"| {label} | {m.mean():.3f} | {agree[m].mean() if m.any() else float('nan'):.3f} |")


if __name__ == "__main__":
    main()
