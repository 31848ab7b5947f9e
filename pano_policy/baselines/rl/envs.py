"""The environments the RL baselines train in: one world per worker process, episodes drawn
from seeds.

Training episodes are ``pano/ImageNav-v0``'s random ones: a free goal anywhere and a start the
expert can drive from, drawn from each worker's seed stream (worker ``k`` of a run with seed
``s`` starts at ``s + k``), as Habitat trains PointNav on goals all over its training scenes.
They are not the evaluation's episodes: an episode file draws from its own seed streams
(``episodes.py``), and the learning curve's held-out episodes from ``HELD_OUT_SEED`` on.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pano_dataset.errors import PanoError
from pano_policy.baselines.rl.observation import PointGoalWrapper

DEFAULT_RESOLUTION = 64
"""Frame size of a run on an environment with no datasets (the default preset's)."""
HELD_OUT_SEED = 1_000_003
"""First seed of the learning curve's held-out episodes (far from any worker's stream)."""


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


def make_env(spec: WorldSpec, reward: str, threads: int = 1) -> PointGoalWrapper:
    """The wrapped env of ``spec`` in this process, torch limited to ``threads``."""
    import torch

    from pano_policy.evaluation.env import ImageNavEnv

    torch.set_num_threads(threads)
    world = spec.open()
    return PointGoalWrapper(ImageNavEnv(world.env, world=world), reward)


def env_factory(spec: WorldSpec, reward: str) -> Callable[[], PointGoalWrapper]:
    """A picklable maker of one worker's env."""
    import functools

    return functools.partial(make_env, spec, reward)


def vec_env(spec: WorldSpec, reward: str, n: int):
    """``n`` envs: worker processes (``SubprocVecEnv``), or this process for one."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    factories = [env_factory(spec, reward)] * n
    return SubprocVecEnv(factories) if n > 1 else DummyVecEnv(factories)
