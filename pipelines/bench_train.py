"""Benchmark: training throughput of each model beside the raw cost of its network, and the
embedding cache's encoding rate beside the encoder's raw forward rate.

    python pipelines/bench_train.py --env house1 [--data DIR] [--models DIR] [--batches 40]
                                    [--preset default]

Needs the datasets and a trained ``<env>-pano_autoencoder`` under ``--models`` (the policy's
and goal checker's batches are its cached embeddings). In one process, with torch's thread
settings as training has them (printed):

1. per model: samples/s of ``--batches`` training steps fed by the training's own batches
   (memory-mapped reads, gathering, tensors: what ``pano-policy train`` does), beside the
   same network's forward + backward + Adam step on one batch of the same size held in
   memory; the difference is the data loading and bookkeeping share;
2. the embedding cache written for the whole bundle (trajectories, panoramas, goal pairs:
   PNG decode + encode + float16 store, into a fresh cache folder) in frames/s, beside the
   encoder's forward on in-memory frames of the same batch size.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch


def _steps(model, opt, batches) -> float:
    """Samples/s of one training step per batch."""
    n, t0 = 0, time.perf_counter()
    for batch in batches:
        loss, _ = model(batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        n += len(next(iter(batch.values())))
    return n / (time.perf_counter() - t0)


def train_rates(task, batches: int) -> tuple[float, float]:
    """(pipeline samples/s, raw samples/s) of one task's model."""
    import itertools

    model = task.build()
    model.train()
    opt = torch.optim.Adam(task.params(model), lr=1e-3)
    rng = np.random.default_rng(0)
    warm = list(itertools.islice(task.train_batches(rng, 0, 1), 3))
    _steps(model, opt, warm)  # first touches: page cache, allocator
    pipeline = _steps(model, opt, itertools.islice(task.train_batches(rng, 0, 1), batches))
    raw = _steps(model, opt, [warm[0]] * batches)
    return pipeline, raw


def encode_rates(task) -> tuple[float, float, int]:
    """(cache frames/s over the bundle, raw encoder frames/s, frames)."""
    from pano_dataset.read.arrays import ROW_BATCH
    from pano_policy.training import cache
    from pano_policy.training.data import find_sources

    encoder = task.autoencoder.encoder.eval()
    sources = find_sources(task.request.data, task.request.env,
                           ["trajectories", "panoramas", "goal_pairs"])
    r = task.resolution
    x = torch.rand(ROW_BATCH, 4, r, r)
    with torch.no_grad():
        encoder(x)
        t0 = time.perf_counter()
        for _ in range(10):
            encoder(x)
        raw = 10 * ROW_BATCH / (time.perf_counter() - t0)
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["PANO_CACHE_DIR"] = tmp
        frames, t0 = 0, time.perf_counter()
        for s in sources.values():
            cache.embeddings(s, encoder, "bench-" + task.autoencoder_sha256, progress=False)
            frames += s.frames
        rate = frames / (time.perf_counter() - t0)
    return rate, raw, frames


def main() -> None:
    from pano_dataset.build.config import lerobot_home
    from pano_policy.training.run import TASKS, Request, models_home

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="house1")
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--models", type=Path, default=None)
    ap.add_argument("--batches", type=int, default=40)
    ap.add_argument("--preset", default="default", help="the training preset (batch sizes)")
    args = ap.parse_args()
    data = args.data or lerobot_home() / "pano"
    models = args.models or models_home()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, "
          f"{os.cpu_count()} cores")
    print("| model | batch | training samples/s | raw network samples/s | loading + "
          "bookkeeping |\n|---|---|---|---|---|")
    tasks = {}
    for name in ("autoencoder", "nav", "goal_checker"):
        task = TASKS[name](Request(model=name, env=args.env, data=data, out=models,
                                   preset=args.preset, progress=False))
        tasks[name] = task
        pipeline, raw = train_rates(task, args.batches)
        print(f"| {task.type_name} | {task.schedule.batch_size} | {pipeline:,.0f} | {raw:,.0f} "
              f"| {1 - pipeline / raw:.0%} |", flush=True)
    rate, raw, frames = encode_rates(tasks["nav"])
    print(f"\nembedding cache, whole bundle ({frames:,} frames): {rate:,.0f} frames/s; raw "
          f"encoder forward {raw:,.0f} frames/s ({rate / raw:.0%} of it)")


if __name__ == "__main__":
    main()
