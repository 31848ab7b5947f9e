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
   memory; the difference is the data loading and bookkeeping share; and, for a network
   whose step runs ``pano_policy.policies.layers``, that raw step with torch's own
   convolutions in their place (what the layers save), in alternate rounds;
2. the embedding cache written for the whole bundle (trajectories, panoramas, goal pairs:
   PNG decode + encode + float16 store, into a fresh cache folder) in frames/s, beside the
   encoder's forward on in-memory frames of the same batch size, both as one stream on
   torch's threads and as a stream per core with one thread each (the cache's way); the
   cache's rate is compared with the faster; and the one-stream forward with torch's own
   convolutions, in alternate rounds.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from contextlib import contextmanager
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


def _pano_layers(model) -> list:
    from pano_policy.policies import layers

    return [m for m in model.modules() if type(m).__module__ == layers.__name__]


def _runs_pano_layers(model, opt, batch) -> bool:
    """Whether a training step calls any of pano's layers (the policy and the goal checker
    carry the encoder but train on embeddings)."""
    calls = []
    hooks = [m.register_forward_hook(lambda *_: calls.append(1)) for m in _pano_layers(model)]
    _steps(model, opt, [batch])
    for h in hooks:
        h.remove()
    return bool(calls)


@contextmanager
def torch_layers(model):
    """The model's ``pano_policy.policies.layers`` convolutions run as the torch layers they
    subclass (the same parameters), for the before/after of those layers."""
    ours = [(m, type(m)) for m in _pano_layers(model)]
    for m, cls in ours:
        m.__class__ = cls.__bases__[0]
    try:
        yield
    finally:
        for m, cls in ours:
            m.__class__ = cls


def _in_turn(model, measure, rounds: int) -> tuple[list, list]:
    """``measure()``'s results with pano's layers and with torch's, in alternate rounds so that
    a slow spell of a shared machine falls on both alike."""
    ours, theirs = [], []
    for _ in range(rounds):
        ours.append(measure())
        with torch_layers(model):
            theirs.append(measure())
    return ours, theirs


def train_rates(task, batches: int) -> tuple[float, float, float | None]:
    """(pipeline samples/s, raw samples/s, raw samples/s with torch's own convolutions, None
    where a step runs none of pano's layers) of one task's model."""
    import itertools

    model = task.build()
    model.train()
    opt = torch.optim.Adam(task.params(model), lr=1e-3)
    rng = np.random.default_rng(0)
    warm = list(itertools.islice(task.train_batches(rng, 0, 1), 3))
    _steps(model, opt, warm)  # first touches: page cache, allocator
    pipeline = _steps(model, opt, itertools.islice(task.train_batches(rng, 0, 1), batches))
    if not _runs_pano_layers(model, opt, warm[0]):
        return pipeline, _steps(model, opt, [warm[0]] * batches), None
    per = max(1, batches // 4)  # steps a round, 4 rounds
    ours, theirs = _in_turn(model, lambda: _steps(model, opt, [warm[0]] * per), rounds=4)
    # rounds of equal size: the harmonic mean is the samples over the seconds of all rounds
    return pipeline, statistics.harmonic_mean(ours), statistics.harmonic_mean(theirs)


def raw_encoder_rates(encoder, resolution: int, batches: int = 10) -> tuple[float, float]:
    """The encoder's forward on in-memory frames, ``ROW_BATCH`` a batch, in frames/s: one
    stream on torch's threads, and a stream per core with one thread each (how the cache
    encodes: ``arrays.map_images``)."""
    from concurrent.futures import ThreadPoolExecutor

    from pano_dataset.build.config import default_workers
    from pano_dataset.read.arrays import ROW_BATCH
    from pano_policy.training.cache import one_torch_thread

    x = torch.rand(ROW_BATCH, 4, resolution, resolution)

    @torch.inference_mode()
    def forwards(n: int) -> None:
        for _ in range(n):
            encoder(x)

    forwards(1)
    t0 = time.perf_counter()
    forwards(batches)
    single = batches * ROW_BATCH / (time.perf_counter() - t0)
    cores = default_workers()
    with one_torch_thread(), ThreadPoolExecutor(cores) as pool:
        list(pool.map(forwards, [1] * cores))
        t0 = time.perf_counter()
        list(pool.map(forwards, [batches] * cores))
        streams = cores * batches * ROW_BATCH / (time.perf_counter() - t0)
    return single, streams


def encode_rates(task) -> tuple[float, tuple[float, float], float, int]:
    """(cache frames/s over the bundle, the raw encoder rates, the one-stream raw rate with
    torch's own convolutions, frames); the raw rates are means of three alternate rounds."""
    from pano_policy.training import cache
    from pano_policy.training.data import find_sources

    encoder = task.autoencoder.encoder.eval()
    sources = find_sources(task.request.data, task.request.env,
                           ["trajectories", "panoramas", "goal_pairs"])
    ours, theirs = _in_turn(encoder, lambda: raw_encoder_rates(encoder, task.resolution), 3)
    single, streams = np.mean(ours, axis=0).tolist()
    before = float(np.mean([one_stream for one_stream, _ in theirs]))
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["PANO_CACHE_DIR"] = tmp
        frames, t0 = 0, time.perf_counter()
        for s in sources.values():
            cache.embeddings(s, encoder, "bench-" + task.autoencoder_sha256, progress=False)
            frames += s.frames
        rate = frames / (time.perf_counter() - t0)
    return rate, (single, streams), before, frames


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
          "bookkeeping | raw, torch's own convolutions |\n|---|---|---|---|---|---|")
    tasks = {}
    for name in ("autoencoder", "nav", "goal_checker"):
        task = TASKS[name](Request(model=name, env=args.env, data=data, out=models,
                                   preset=args.preset, progress=False))
        tasks[name] = task
        pipeline, raw, before = train_rates(task, args.batches)
        print(f"| {task.type_name} | {task.schedule.batch_size} | {pipeline:,.0f} | {raw:,.0f} "
              f"| {1 - pipeline / raw:.0%} | {'–' if before is None else f'{before:,.0f}'} |",
              flush=True)
    rate, (single, streams), before, frames = encode_rates(tasks["nav"])
    best = max(single, streams)
    print(f"\nembedding cache, whole bundle ({frames:,} frames): {rate:,.0f} frames/s; raw "
          f"encoder forward {single:,.0f} frames/s (one stream, {torch.get_num_threads()} "
          f"threads), {streams:,.0f} frames/s (a stream per core, 1 thread each): the cache "
          f"runs at {rate / best:.0%} of the faster; one stream with torch's own "
          f"convolutions {before:,.0f} frames/s")

if __name__ == "__main__":
    main()
