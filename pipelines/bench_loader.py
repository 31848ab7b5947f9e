"""Benchmark: the stock ``LeRobotDataset`` reading pano's trajectories, against the raw cost.

    python pipelines/bench_loader.py --root ~/.cache/huggingface/lerobot/pano/house1-trajectories
                                     [--items 300] [--history 5] [--stock-episodes 20]

In one process on one core (torch and OpenCV at one thread), over the same randomly drawn
frame indices (seed 0):

1. the stock loader: ``ds[i]`` without history, and with a ``--history``-frame history on RGB
   and depth (``delta_timestamps``, as a policy asks for it), each timed on a second pass
   over the indices (the first brings the rows into the page cache);
2. the raw cost of the same rows: their PNG bytes read from the Arrow table and decoded
   (RGB and 16-bit depth), history included;
3. the same frames of the first ``--stock-episodes`` episodes written by lerobot's own writer
   (``LeRobotDataset.create`` / ``add_frame`` / ``save_episode``: depth as its uncompressed
   TIFF), read with the same history, beside pano's files of those episodes.

Prints items/s for each and the stock loader's share of the raw decode speed.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def _rate(fn, indices) -> float:
    """Items/s of ``fn`` over ``indices``, timed on a second pass: the first reads the rows
    from disk into the page cache, as a training run's first epoch does."""
    for i in indices:
        fn(i)
    t0 = time.perf_counter()
    for i in indices:
        fn(i)
    return len(indices) / (time.perf_counter() - t0)


def _history(fps: int, n: int) -> list[float]:
    return [round(-k / fps, 6) for k in range(n - 1, -1, -1)]


def stock_rates(repo_id: str, root: Path, indices: list[int], history: int) -> dict[str, float]:
    """Items/s of the stock loader, without and with history on RGB and depth."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from pano_dataset.format.features import DEPTH, FPS, RGB

    plain = LeRobotDataset(repo_id, root=root)
    hist = LeRobotDataset(repo_id, root=root,
                          delta_timestamps={RGB: _history(FPS, history),
                                            DEPTH: _history(FPS, history)})
    return {"no history": _rate(plain.__getitem__, indices),
            f"{history}-frame rgb+depth history": _rate(hist.__getitem__, indices)}


def raw_rate(root: Path, indices: list[int], history: int) -> float:
    """Items/s of reading and decoding the same rows' PNGs straight from the Arrow table."""
    import cv2
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pano_dataset.format.features import DEPTH, RGB, decode_depth

    table = pa.concat_tables(pq.read_table(p, columns=[RGB, DEPTH, "episode_index"])
                             for p in sorted((root / "data").rglob("*.parquet")))
    rgb, depth = table[RGB].combine_chunks().field("bytes"), table[DEPTH].combine_chunks().field(
        "bytes")
    episode = table["episode_index"].to_numpy()

    def item(i: int) -> None:
        rows = [max(j, 0) for j in range(i - history + 1, i + 1)]
        rows = [j if episode[j] == episode[i] else i for j in rows]  # clamp to the episode
        for j in rows:
            cv2.imdecode(np.frombuffer(rgb[j].as_py(), np.uint8), cv2.IMREAD_COLOR)
            decode_depth(depth[j].as_py())

    return _rate(item, indices)


def write_with_lerobot(repo_id: str, root: Path, episodes: int, out: Path) -> tuple[Path, int]:
    """The first ``episodes`` episodes of ``root`` rewritten by lerobot's own writer into
    ``out``; returns it and its frame count."""
    import json

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    src = LeRobotDataset(repo_id, root=root, depth_output_unit="mm")
    features = {k: v for k, v in json.loads((root / "meta" / "info.json").read_text())
                ["features"].items() if k not in ("timestamp", "frame_index", "episode_index",
                                                  "index", "task_index")}
    for ft in features.values():
        ft["shape"] = tuple(ft["shape"])
    ds = LeRobotDataset.create(f"{repo_id}-stock", fps=src.fps, features=features, root=out,
                               use_videos=False)
    stop = int(src.meta.episodes["dataset_to_index"][episodes - 1])
    current = 0
    for i in range(stop):
        item = src[i]
        if int(item["episode_index"]) != current:
            ds.save_episode()
            current = int(item["episode_index"])
        frame = {"task": item["task"]}
        for key, ft in features.items():
            value = item[key].numpy()
            if ft["dtype"] == "image":
                value = value.transpose(1, 2, 0)
                value = (value.astype(np.uint16) if (ft.get("info") or {}).get("is_depth_map")
                         else (value * 255).round().astype(np.uint8))
            else:
                value = value.astype(ft["dtype"]).reshape(ft["shape"])
            frame[key] = value
        ds.add_frame(frame)
    ds.save_episode()
    ds.finalize()
    return out, stop


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, required=True, help="a trajectories root")
    parser.add_argument("--items", type=int, default=300, help="items read per measurement")
    parser.add_argument("--history", type=int, default=5, help="frames of history")
    parser.add_argument("--stock-episodes", type=int, default=20,
                        help="episodes rewritten by lerobot's own writer")
    args = parser.parse_args()

    import cv2
    import torch

    from pano_dataset.format.manifest import read_manifest

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    repo_id = (read_manifest(args.root) or {}).get("repo_id") or f"local/{args.root.name}"
    import json

    frames = json.loads((args.root / "meta" / "info.json").read_text())["total_frames"]
    rng = np.random.default_rng(0)
    indices = rng.integers(0, frames, args.items).tolist()
    print(f"{args.root}: {frames:,} frames; {args.items} random items, one core\n")
    print("| reader | items/s |\n|---|---|")
    rates = stock_rates(repo_id, args.root, indices, args.history)
    for name, rate in rates.items():
        print(f"| stock LeRobotDataset, {name} | {rate:.0f} |")
    raw = raw_rate(args.root, indices, args.history)
    print(f"| raw: Arrow rows + PNG decode, {args.history}-frame history | {raw:.0f} |")
    hist = list(rates.values())[1]
    print(f"\nstock loader with history = {100 * hist / raw:.0f} % of the raw decode speed\n")

    with tempfile.TemporaryDirectory() as tmp:
        stock_root, stock_frames = write_with_lerobot(repo_id, args.root, args.stock_episodes,
                                                      Path(tmp) / "stock")
        few = [i % stock_frames for i in indices]
        ours = stock_rates(repo_id, args.root, few, args.history)
        theirs = stock_rates(f"{repo_id}-stock", stock_root, few, args.history)
    print(f"the first {args.stock_episodes} episodes ({stock_frames:,} frames), "
          f"{args.history}-frame rgb+depth history, stock loader:\n")
    print("| written by | items/s, no history | items/s, with history |\n|---|---|---|")
    for name, r in (("pano (depth PNG-16)", ours), ("lerobot's own writer (depth TIFF)", theirs)):
        print(f"| {name} | {list(r.values())[0]:.0f} | {list(r.values())[1]:.0f} |")


if __name__ == "__main__":
    main()
