"""The RL baselines' training throughput beside the raw cost of its parts, in one run.

    python pipelines/bench_rl.py --env house2 [--method ppo|actor-critic|dfp|all]
                                 [--resolution 64] [--frames 2048] [--envs 2]

For each method, trains it (``pano-policy baseline train``'s method, env workers and training
collision rule) for ``--frames`` and reports its frames/s, then, in this process, what one
frame costs in each part of that loop: an env step with its render (the method's wrapped env,
random actions, resets included), the policy's forward pass for a batch of ``--envs``
observations (per frame), and the learning update per frame (PPO and A2C: one update over a
rollout, divided by its frames; DFP: one minibatch, divided by the frames between two), with
the learner's torch threads at 1 and at every core.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from pano_dataset.build.config import default_workers
from pano_policy.baselines.rl.envs import WorldSpec, make_env, vec_env
from pano_policy.baselines.rl.methods import METHODS, Method, method
from pano_policy.baselines.rl.train import TrainRequest, quiet

COLLISIONS = TrainRequest.collisions
"""The training collision rule, as ``baseline train`` uses by default."""


def env_step_cost(spec: WorldSpec, algo: Method, frames: int) -> float:
    """Seconds per wrapped env step (render included), random actions, resets counted."""
    env = make_env(spec, algo.reward, wrapper=algo.wrapper(), collisions=COLLISIONS)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    for _ in range(frames):
        _, _, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
        if terminated or truncated:
            env.reset()
    return (time.perf_counter() - start) / frames


def update_cost(model, envs: int, repeats: int) -> float:
    """Seconds per frame of the learning update, after ``model`` has acted a little: sb3's
    on-policy methods update once over a rollout of ``n_steps × envs`` frames, DFP once per
    ``frames_per_update`` frames."""
    if hasattr(model, "rollout_buffer"):
        model.learn(model.n_steps * envs)  # fills the rollout buffer once
        update, frames, repeats = model.train, model.n_steps * envs, 2
    else:
        model.learn(2 * model.config.batch_size + max(model.config.offsets) * envs)
        update, frames = model._update, model.config.frames_per_update
    update()  # warm-up: the first pass allocates
    start = time.perf_counter()
    for _ in range(repeats):
        update()
    return (time.perf_counter() - start) / repeats / frames


def learner_costs(spec: WorldSpec, algo: Method, envs: int, threads: int, repeats: int
                  ) -> dict[str, float]:
    """Seconds per frame of the policy's forward pass (batch ``envs``) and of the update,
    with ``threads`` torch threads."""
    import torch

    torch.set_num_threads(threads)
    venv = vec_env(spec, algo.reward, envs, wrapper=algo.wrapper(), collisions=COLLISIONS)
    try:
        model = algo.build(venv, 0, "cpu")
        quiet(model)
        update = update_cost(model, envs, repeats // 10)
        obs = {k: np.repeat(v[None], envs, 0) for k, v in
               venv.observation_space.sample().items()}
        state, starts = None, np.ones(envs, bool)
        start = time.perf_counter()
        for _ in range(repeats):
            _, state = model.predict(obs, state, starts, deterministic=False)
            starts = np.zeros(envs, bool)
        forward = (time.perf_counter() - start) / repeats / envs
    finally:
        venv.close()
    return {"forward": forward, "update": update}


def loop_rate(spec: WorldSpec, algo: Method, envs: int, frames: int, threads: int) -> float:
    """Frames/s of ``baseline train`` with ``threads`` learner torch threads (no checkpoints,
    one curve point at the end)."""
    from pano_policy.baselines.rl.train import train

    with tempfile.TemporaryDirectory() as out:
        request = TrainRequest(algo.name, spec, Path(out), steps=frames, envs=envs,
                               torch_threads=threads,
                               checkpoint_every=10**9, eval_every=10**9, eval_episodes=1,
                               progress=False)
        return train(request)["budget"]["frames_per_s_last_session"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="house2")
    parser.add_argument("--method", default="all", help=f"{', '.join(METHODS)} or all")
    parser.add_argument("--resolution", type=int, default=64)
    parser.add_argument("--frames", type=int, default=2048, help="frames of the training run")
    parser.add_argument("--envs", type=int, default=default_workers())
    args = parser.parse_args(argv)
    spec = WorldSpec(args.env, resolution=args.resolution, renderer="tiny")
    names = list(METHODS) if args.method == "all" else [method(args.method).name]
    print(f"\n{args.env} at {args.resolution}², {args.envs} env workers, {args.frames} "
          f"training frames, collisions {COLLISIONS} in training\n")
    print("| method | part | ms / frame | frames/s |\n|---|---|---:|---:|")
    for name in names:
        algo = method(name)
        threads_tried = sorted({1, default_workers()})
        rows = [(f"training loop (baseline train), {threads} thread(s)",
                 1 / loop_rate(spec, algo, args.envs, args.frames, threads))
                for threads in threads_tried]
        rows.append(("env step + render (1 process)", env_step_cost(spec, algo, 500)))
        for threads in threads_tried:
            costs = learner_costs(spec, algo, args.envs, threads, 100)
            rows += [(f"policy forward, batch {args.envs}, {threads} thread(s)",
                      costs["forward"]),
                     (f"update per frame, {threads} thread(s)", costs["update"])]
        for part, seconds in rows:
            print(f"| {name} | {part} | {1000 * seconds:.2f} | {1 / seconds:,.0f} |",
                  flush=True)
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
