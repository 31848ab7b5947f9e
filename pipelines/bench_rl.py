"""The RL baselines' training throughput beside the raw cost of its parts, in one run.

    python pipelines/bench_rl.py --env house2 [--resolution 64] [--frames 2048] [--envs 2]

Trains PPO (``pano-policy baseline train``'s method and env workers) for ``--frames`` and
reports its frames/s, then, in this process, what one frame costs in each part of that loop:
an env step with its render (the wrapped env, random actions, resets included), the policy's
forward pass for a batch of ``--envs`` observations (per frame), and the PPO update over one
rollout (per frame), with the learner's torch threads at 1 and at every core.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from pano_dataset.build.config import default_workers
from pano_policy.baselines.rl.envs import WorldSpec, make_env, vec_env
from pano_policy.baselines.rl.methods import method


def env_step_cost(spec: WorldSpec, reward: str, frames: int) -> float:
    """Seconds per wrapped env step (render included), random actions, resets counted."""
    env = make_env(spec, reward)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    for _ in range(frames):
        _, _, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
        if terminated or truncated:
            env.reset()
    return (time.perf_counter() - start) / frames


def learner_costs(spec: WorldSpec, envs: int, threads: int, repeats: int) -> dict[str, float]:
    """Seconds per frame of the policy's forward pass (batch ``envs``) and of the PPO update
    on one rollout, with ``threads`` torch threads."""
    import torch

    torch.set_num_threads(threads)
    algo = method("ppo")
    venv = vec_env(spec, algo.reward, envs)
    try:
        model = algo.build(venv, 0, "cpu")
        model.learn(model.n_steps * envs)  # fills the rollout buffer once
        obs = {k: np.repeat(v[None], envs, 0) for k, v in
               venv.observation_space.sample().items()}
        state, starts = None, np.ones(envs, bool)
        start = time.perf_counter()
        for _ in range(repeats):
            _, state = model.predict(obs, state, starts, deterministic=False)
            starts = np.zeros(envs, bool)
        forward = (time.perf_counter() - start) / repeats / envs
        start = time.perf_counter()
        model.train()
        update = (time.perf_counter() - start) / (model.n_steps * envs)
    finally:
        venv.close()
    return {"forward": forward, "update": update}


def loop_rate(spec: WorldSpec, envs: int, frames: int) -> float:
    """Frames/s of ``baseline train`` (no checkpoints, one curve point at the end)."""
    from pano_policy.baselines.rl.train import TrainRequest, train

    with tempfile.TemporaryDirectory() as out:
        request = TrainRequest("ppo", spec, Path(out), steps=frames, envs=envs,
                               checkpoint_every=10**9, eval_every=10**9, eval_episodes=1,
                               progress=False)
        return train(request)["budget"]["frames_per_s_last_session"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="house2")
    parser.add_argument("--resolution", type=int, default=64)
    parser.add_argument("--frames", type=int, default=2048, help="frames of the training run")
    parser.add_argument("--envs", type=int, default=default_workers())
    args = parser.parse_args()
    spec = WorldSpec(args.env, resolution=args.resolution, renderer="tiny")

    rate = loop_rate(spec, args.envs, args.frames)
    step = env_step_cost(spec, "pointnav", 500)
    rows = [("training loop (baseline train)", 1 / rate),
            ("env step + render (1 process)", step)]
    for threads in sorted({1, default_workers()}):
        costs = learner_costs(spec, args.envs, threads, 100)
        rows += [(f"policy forward, batch {args.envs}, {threads} thread(s)", costs["forward"]),
                 (f"PPO update per frame, {threads} thread(s)", costs["update"])]
    print(f"\n{args.env} at {args.resolution}², {args.envs} env workers, "
          f"{args.frames} training frames\n")
    print("| part | ms / frame | frames/s |\n|---|---:|---:|")
    for name, seconds in rows:
        print(f"| {name} | {1000 * seconds:.2f} | {1 / seconds:,.0f} |")


if __name__ == "__main__":
    main()
