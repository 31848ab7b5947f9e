"""``pano-policy baseline train``: train an RL baseline, resumably, with checkpoints and a
learning curve.

A run folder (``<out>/pano/<env>-<method>/``) holds::

    run.json                 what the run is (method config, world, seed, workers), its
                             budget (frames asked for, frames done, seconds, frames/s) and
                             the training targets (x, y, yaw) of a method that has them
    checkpoints/<method>_<frames>_steps.zip   sb3 checkpoints; the newest is resumed from
    model.zip                the model at the end of the budget (what ``--agent`` loads)
    curve.json, curve.png    held-out success rate against frames

The same command continues a stopped run from its newest checkpoint with the frame count kept;
a larger ``--steps`` continues a finished one.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from pano_dataset.atomic import atomic_write, atomic_write_text
from pano_dataset.build.config import check_count, default_workers
from pano_dataset.errors import PanoError
from pano_policy.baselines.rl.envs import HELD_OUT_SEED, WorldSpec, make_env, vec_env
from pano_policy.baselines.rl.methods import Method, method
from pano_policy.evaluation.env import COLLISIONS

RUN, MODEL, CURVE, CHECKPOINTS = "run.json", "model.zip", "curve.json", "checkpoints"
MIN_RESOLUTION = 16
"""Smallest frame the networks take (SimpleCNN's first 8×8 stride-4 layer needs some room)."""
PAPER_FRAMES = 20_000_000
"""The paper's training budget per environment for the RL methods."""


def run_folder(out: Path, env: str, method_name: str) -> Path:
    """Where a run of ``method_name`` on ``env`` lives under a models root."""
    return Path(out) / "pano" / f"{env}-{method_name}"


@dataclass(frozen=True)
class TrainRequest:
    """One ``pano-policy baseline train`` call."""

    method: str
    """A registered method (``methods.METHODS``)."""
    world: WorldSpec
    """The world trained in."""
    out: Path
    """Models root; the run goes to ``run_folder(out, env, method)``."""
    steps: int = 1_000_000
    """Budget in frames (env steps over all workers)."""
    seed: int = 0
    """Seed of the model and of the workers' episode streams."""
    envs: int = field(default_factory=default_workers)
    """Worker processes stepping envs (every core by default)."""
    checkpoint_every: int = 50_000
    """Frames between checkpoints."""
    eval_every: int = 50_000
    """Frames between the learning curve's points."""
    eval_episodes: int = 10
    """Held-out episodes per curve point."""
    eval_max_steps: int | None = None
    """Step limit of the held-out episodes (None: the episodes' own, ``default_step_limit``
    of the map, as the evaluation's)."""
    torch_threads: int = field(default_factory=default_workers)
    """Torch threads of the learner process: every core (``pipelines/bench_rl.py`` measures
    the choice: the env workers wait while the learner updates)."""
    collisions: str = "block"
    """What a collision does in training episodes (``env.COLLISIONS``): ``block`` the move and
    go on (Habitat's rule, which the paper's baselines were trained under), or ``end`` the
    episode (the evaluation's rule, which the learning curve always uses)."""
    progress: bool = True
    """Show a progress bar."""

    def __post_init__(self) -> None:
        method(self.method)
        check_count("steps", self.steps, 1, "at least one frame")
        check_count("envs", self.envs, 1, "at least one env")
        check_count("seed", self.seed, 0, "a seed")
        if self.collisions not in COLLISIONS:
            raise PanoError(f"--collisions {self.collisions!r}; choose one of "
                            f"{', '.join(COLLISIONS)}")
        for name in ("checkpoint_every", "eval_every", "eval_episodes", "torch_threads"):
            check_count(name.replace("_", "-"), getattr(self, name), 1, "at least one")
        if self.eval_max_steps is not None:
            check_count("eval-max-steps", self.eval_max_steps, 1, "at least one step")
        if self.world.resolution is not None:
            check_count("resolution", self.world.resolution, MIN_RESOLUTION, "pixels a side")


def quiet(model) -> None:
    """Give ``model`` a logger that writes nothing: sb3's default makes a ``/tmp/SB3-<time>``
    folder on every ``learn``; the run's record is ``run.json`` and the curve."""
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(folder=None, output_formats=[]))


def checkpoint_path(folder: Path, method_name: str, frames: int) -> Path:
    return folder / CHECKPOINTS / f"{method_name}_{frames}_steps.zip"


def save(model, path: Path) -> None:
    """``model.save``, whole or absent: a kill mid-save never leaves a checkpoint (or model)
    that looks whole. (The temporary name ends in ``.partial``, so sb3 adds no ``.zip``.)"""
    atomic_write(path, model.save)


def newest_checkpoint(folder: Path) -> tuple[int, Path | None]:
    """The frames and path of the newest checkpoint in a run folder ((0, None): none)."""
    found = [(int(m.group(1)), p) for p in (folder / CHECKPOINTS).glob("*_steps.zip")
             if (m := re.search(r"_(\d+)_steps\.zip$", p.name))]
    return max(found, default=(0, None))


def run_key(request: TrainRequest, algo: Method, world) -> dict:
    """What makes two calls the same run (a resume): everything but the budget (as json
    reads it back)."""
    return json.loads(json.dumps({
        "config": algo.record(), "env": world.env, "scene_sha256": world.scene.sha256,
        "resolution": world.sim.resolution, "robot": world.sim.robot.to_dict(),
        "from_datasets": request.world.from_datasets(), "seed": request.seed,
        "envs": request.envs, "collisions": request.collisions}))


def read_run(folder: Path) -> dict:
    path = folder / RUN
    return json.loads(path.read_text()) if path.is_file() else {}


def write_run(folder: Path, run: dict) -> None:
    atomic_write_text(folder / RUN, json.dumps(run, indent=2))


def check_resume(folder: Path, key: dict) -> dict:
    """The run recorded in ``folder`` (empty if none); refuse one of another run."""
    run = read_run(folder)
    if run and run["key"] != key:
        differ = sorted(k for k in key if run["key"].get(k) != key[k])
        raise PanoError(f"{folder} holds another run (its {', '.join(differ)} differ); give "
                        "another --out, or remove the folder")
    return run


class Curve:
    """The held-out success rate against frames, kept as json and drawn as a PNG."""

    def __init__(self, folder: Path) -> None:
        self.path = folder / CURVE
        self.points = json.loads(self.path.read_text()) if self.path.is_file() else []

    def add(self, frames: int, success: float, episodes: int, step_limit: int | None) -> None:
        """A point; ``step_limit`` None: the episodes' own."""
        self.points = [p for p in self.points if p["frames"] < frames]
        self.points.append({"frames": frames, "success": success, "episodes": episodes,
                            "step_limit": step_limit})
        self.path.write_text(json.dumps(self.points, indent=1))
        self.plot()

    def plot(self) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.2))
        ax.plot([p["frames"] for p in self.points], [p["success"] for p in self.points], "o-")
        ax.set(xlabel="frames", ylabel="success rate (held-out)", ylim=(-0.02, 1.02),
               title=self.path.parent.name)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(self.path.with_suffix(".png"), dpi=100)
        plt.close(fig)


def add_point(curve: Curve, model, env, episodes: int) -> None:
    """A curve point: ``model``'s success on the first ``episodes`` held-out episodes."""
    from pano_policy.baselines.rl.driver import success_rate

    seeds = [HELD_OUT_SEED + k for k in range(episodes)]
    curve.add(model.num_timesteps, success_rate(model, env, seeds), episodes,
              env.unwrapped.step_limit)


def callbacks(request: TrainRequest, algo: Method, folder: Path, curve: Curve):
    """Progress bar, checkpoints and the learning curve, as one sb3 callback list."""
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    class Progress(BaseCallback):
        def _on_training_start(self) -> None:
            from tqdm import tqdm

            self.bar = tqdm(total=request.steps, initial=self.num_timesteps, unit="frame",
                            desc=folder.name, disable=not request.progress, file=sys.stderr,
                            mininterval=1.0)

        def _on_step(self) -> bool:
            self.bar.update(self.num_timesteps - self.bar.n)
            if curve.points:
                self.bar.set_postfix(success=f"{curve.points[-1]['success']:.2f}")
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    class HeldOut(BaseCallback):
        def _on_training_start(self) -> None:
            self.env = make_env(request.world, algo.reward, request.torch_threads,
                                wrapper=algo.wrapper(),  # fresh goals, never the targets
                                step_limit=request.eval_max_steps)
            self.next = (self.num_timesteps // request.eval_every) * request.eval_every
            if curve.points and curve.points[-1]["frames"] >= self.next:
                self.next += request.eval_every
            self._on_step()  # a fresh run's first point: the untrained model, at 0 frames

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next:
                add_point(curve, self.model, self.env, request.eval_episodes)
                self.next += request.eval_every
            return True

        def _on_training_end(self) -> None:
            if not curve.points or curve.points[-1]["frames"] < self.num_timesteps:
                add_point(curve, self.model, self.env, request.eval_episodes)

    class Checkpoint(BaseCallback):
        """Every ``checkpoint_every`` frames, the model saved whole (``save``)."""

        def _on_step(self) -> bool:
            if self.n_calls % max(request.checkpoint_every // request.envs, 1) == 0:
                save(self.model, checkpoint_path(folder, algo.name, self.num_timesteps))
            return True

    return CallbackList([Progress(), HeldOut(), Checkpoint()])


def train(request: TrainRequest) -> dict:
    """Train (or resume, or find finished) the request's run; its ``run.json`` record."""
    import torch

    torch.set_num_threads(request.torch_threads)
    algo = method(request.method)
    world = request.world.open()
    folder = run_folder(request.out, world.env, algo.name)
    key = run_key(request, algo, world)
    run = check_resume(folder, key)
    done, checkpoint = newest_checkpoint(folder)
    if done >= request.steps and (folder / MODEL).is_file():
        print(f"{folder}: up to date ({done} frames)", file=sys.stderr)
        return run
    folder.mkdir(parents=True, exist_ok=True)
    write_run(folder, {**run, "key": key})
    targets = algo.targets(world, request.seed)
    envs = vec_env(request.world, algo.reward, request.envs, wrapper=algo.wrapper(),
                   targets=targets, collisions=request.collisions)
    try:
        if checkpoint is None:
            model = algo.build(envs, request.seed, "cpu")
        else:
            model = algo.load(checkpoint, envs, "cpu")
            model.set_random_seed(request.seed + model.num_timesteps)  # new episodes, not again
        quiet(model)
        curve = Curve(folder)
        seconds, frames = run.get("budget", {}).get("seconds", 0.0), model.num_timesteps
        start = time.perf_counter()
        model.learn(request.steps - model.num_timesteps, reset_num_timesteps=False,
                    callback=callbacks(request, algo, folder, curve))
        took = time.perf_counter() - start
    finally:
        envs.close()
    final = checkpoint_path(folder, algo.name, model.num_timesteps)
    save(model, final)
    atomic_write(folder / MODEL, lambda tmp: shutil.copyfile(final, tmp))
    run = {"key": key, "budget": {
        "frames": request.steps, "done": model.num_timesteps, "paper_frames": PAPER_FRAMES,
        "seconds": seconds + took,
        "frames_per_s_last_session": (model.num_timesteps - frames) / took if took else 0.0},
        **({"targets": [list(t) for t in targets]} if targets else {})}
    write_run(folder, run)
    print(f"{folder}: {model.num_timesteps} frames, held-out success "
          f"{curve.points[-1]['success']:.2f}", file=sys.stderr)
    return run
