"""The environments the RL baselines train in: one world per worker process, episodes drawn
from seeds.

Training episodes are ``pano/ImageNav-v0``'s random ones: a free goal anywhere and a start the
expert can drive from, drawn from each worker's seed stream (worker ``k`` of a run with seed
``s`` starts at ``s + k``), as Habitat trains PointNav on goals all over its training scenes.
They are not the evaluation's episodes: an episode file draws from its own seed streams
(``episodes.py``), and the learning curve's held-out episodes from ``HELD_OUT_SEED`` on.

A method trained on a fixed set of targets (the target-driven actor-critic: 100, as the paper
trained it) draws them once from the run's seed (``draw_targets``: the goals of random
episodes, so each has a drivable start); its training episodes take one of them as the goal
and a fresh random start (``TargetWorld``). Held-out and evaluation episodes keep fresh goals.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pano_dataset.errors import PanoError
from pano_dataset.sim.pose import Pose2D
from pano_policy.baselines.rl.observation import PointGoalWrapper
from pano_policy.evaluation.world import EvalWorld

Targets = tuple[tuple[float, float, float], ...]
"""Training goals as (x, y, yaw) poses; empty: a fresh goal anywhere each episode."""

DEFAULT_RESOLUTION = 64
"""Frame size of a run on an environment with no datasets (the default preset's)."""
HELD_OUT_SEED = 1_000_003
"""First seed of the learning curve's held-out episodes (far from any worker's stream)."""
TARGETS_STREAM = 17
"""Beside the run's seed, what seeds the training targets' draw (not a worker's stream)."""


@dataclass(frozen=True)
class WorldSpec:
    """Which world a run trains in: the datasets' (scene, robot, resolution, as ``pano-policy
    eval`` opens it) where ``<data>/<env>-panoramas`` exists, else the built-in or file
    ``env`` itself at ``resolution``."""

    env: str
    """A built-in environment name or a scene file."""
    data: Path | None = None
    """Folder of the ``<env>-<kind>`` datasets, or None."""
    resolution: int | None = None
    """Frame size; None: the datasets', else ``DEFAULT_RESOLUTION``."""
    renderer: str = "auto"
    """``auto``, ``tiny`` or ``egl``."""

    def from_datasets(self) -> bool:
        from pano_policy.evaluation.world import panoramas_root

        return self.data is not None and panoramas_root(self.data, self.env).is_dir()

    def open(self):
        """The ``EvalWorld``; refuses a ``resolution`` other than the datasets'."""
        from pano_policy.evaluation.world import open_world, world_from_dataset

        if not self.from_datasets():
            return open_world(self.env, resolution=self.resolution or DEFAULT_RESOLUTION,
                              renderer=self.renderer)
        world = world_from_dataset(self.data, self.env, self.renderer)
        if self.resolution not in (None, world.sim.resolution):
            raise PanoError(f"--resolution {self.resolution}: the {self.env} datasets under "
                            f"{self.data} are {world.sim.resolution}²; evaluation runs at theirs")
        return world


def draw_targets(world: EvalWorld, count: int, seed: int) -> Targets:
    """``count`` training goals drawn from ``seed``: the goals of random episodes."""
    rng = np.random.default_rng((seed, TARGETS_STREAM))
    goals = [world.sample_episode(rng).goal for _ in range(count)]
    return tuple((g.x, g.y, g.yaw) for g in goals)


@dataclass
class TargetWorld(EvalWorld):
    """A world whose random episodes go to one of ``targets`` (drawn uniformly) from a random
    start the expert can drive from."""

    targets: Targets = ()

    @classmethod
    def of(cls, world: EvalWorld, targets: Targets) -> TargetWorld:
        return cls(**vars(world), targets=targets)

    def draw_goal(self, rng: np.random.Generator) -> Pose2D:
        """One of the targets, uniformly."""
        return Pose2D(*self.targets[int(rng.integers(len(self.targets)))])


def make_env(spec: WorldSpec, reward: str, threads: int = 1, *,
             wrapper: type[PointGoalWrapper] = PointGoalWrapper, targets: Targets = (),
             collisions: str = "end", step_limit: int | None = None) -> PointGoalWrapper:
    """The env of ``spec`` in this process under ``wrapper``, torch limited to ``threads``; its
    random episodes go to ``targets`` where given; ``collisions`` end episodes or block moves,
    ``step_limit`` caps them (``ImageNavEnv``'s)."""
    import torch

    from pano_policy.evaluation.env import ImageNavEnv

    torch.set_num_threads(threads)
    world = spec.open()
    if targets:
        world = TargetWorld.of(world, targets)
    return wrapper(ImageNavEnv(world.env, world=world, collisions=collisions,
                               step_limit=step_limit), reward)


def env_factory(spec: WorldSpec, reward: str, **kwargs) -> Callable[[], PointGoalWrapper]:
    """A picklable maker of one worker's env (``kwargs``: ``make_env``'s)."""
    import functools

    return functools.partial(make_env, spec, reward, **kwargs)


def vec_env(spec: WorldSpec, reward: str, n: int, **kwargs):
    """``n`` envs: worker processes (``SubprocVecEnv``), or this process for one
    (``kwargs``: ``make_env``'s)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    factories = [env_factory(spec, reward, **kwargs)] * n
    return SubprocVecEnv(factories) if n > 1 else DummyVecEnv(factories)
