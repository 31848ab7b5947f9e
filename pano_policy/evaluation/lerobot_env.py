"""``--env.type=pano``: ``pano/ImageNav-v0`` as a LeRobot env, so that ``lerobot-eval`` runs
any LeRobot policy folder in pano's environments.

lerobot 0.6.1 finds a third-party env type by importing a package the command line names
(``--env.discover_packages_path=pano_policy.evaluation``: the package and each of its direct
submodules, this one among them), which registers ``PanoEnvConfig`` as ``pano``::

    lerobot-eval --env.discover_packages_path=pano_policy.evaluation --env.type=pano \\
        --env.task=house2 --env.resolution=32 --eval.n_episodes=2 --eval.batch_size=1 \\
        --policy.path=<train>/checkpoints/last/pretrained_model --policy.device=cpu

``LeRobotImageNav`` puts pano's observation into the layout lerobot-eval's
``preprocess_observation`` turns into the policy's keys (``lerobot_observation``: the RGB
camera under ``pixels``, the pose as ``agent_pos``, depth and the goal views already as the
loader's floats), takes LeRobot's continuous 4-d action back to a discrete one (argmax) and
reports ``info["is_success"]``. The pose is privileged localization: a policy that reads
``observation.state`` is not a map-free navigator.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from lerobot.configs import DEFAULT_DEPTH_UNIT, FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.envs.utils import freeze_after_episode_end
from lerobot.utils.constants import OBS_IMAGES, OBS_STR

from pano_dataset.errors import PanoError
from pano_dataset.format.features import ACTION, DEPTH, FPS, POSE_NAMES, STATE, TASK
from pano_dataset.sim.actions import Action
from pano_dataset.sim.simulator import PANORAMA_VIEWS
from pano_policy.evaluation import env as pano_env
from pano_policy.evaluation.episodes import default_step_limit
from pano_policy.policies.frames import DEPTH_UNITS, GOAL_DEPTH, GOAL_RGB, MM_PER_M, RGB

ENV_TYPE = "pano"
PIXELS, AGENT_POS = "pixels", "agent_pos"
"""Keys ``preprocess_observation`` maps itself: ``pixels/<cam>`` (uint8 HWC) to
``observation.images.<cam>`` (float CHW in [0, 1]), ``agent_pos`` to ``observation.state``;
any other key ``k`` passes as ``observation.<k>``, cast to float."""
CAMERA = RGB.removeprefix(f"{OBS_IMAGES}.")


def _raw(key: str) -> str:
    """The raw observation key ``preprocess_observation`` passes through as ``key``."""
    return key.removeprefix(f"{OBS_STR}.")


def lerobot_observation(observation: dict, pose: np.ndarray, depth_unit: str) -> dict:
    """pano's observation (and the pose from ``info``) in ``preprocess_observation``'s raw
    layout: RGB uint8 (H, W, 3); depth float32 (1, H, W) and the goal views' float32
    (8, 3, H, W) in [0, 1] and (8, 1, H, W), as lerobot's loader gives a dataset's frames, depth
    in ``depth_unit`` ("mm" or "m")."""
    scale = 1.0 if depth_unit == "mm" else 1.0 / MM_PER_M
    goal_rgb = observation[pano_env.GOAL_RGB].transpose(0, 3, 1, 2).astype(np.float32) / 255.0
    return {PIXELS: {CAMERA: observation[pano_env.RGB]},
            _raw(DEPTH): observation[pano_env.DEPTH][None].astype(np.float32) * scale,
            AGENT_POS: np.asarray(pose, np.float32),
            _raw(GOAL_RGB): goal_rgb,
            _raw(GOAL_DEPTH): observation[pano_env.GOAL_DEPTH][:, None].astype(np.float32) * scale}


class LeRobotImageNav(gym.Wrapper):
    """An ``ImageNavEnv`` as lerobot-eval steps it: LeRobot's observation layout, a 4-d float
    action (argmax), ``info["is_success"]``, ``_max_episode_steps`` and the task text.

    With an episode file, sub-env ``index`` of ``stride`` plays episodes ``index``,
    ``index + stride``, ... at its genuine resets, so that a batch plays distinct episodes."""

    def __init__(self, env: gym.Env, depth_unit: str = DEFAULT_DEPTH_UNIT, index: int = 0,
                 stride: int = 1) -> None:
        """``env``: an ``ImageNavEnv``, as ``gym.make`` wraps it."""
        super().__init__(env)
        self.depth_unit, self._next, self._stride = depth_unit, index, stride
        inner: pano_env.ImageNavEnv = env.unwrapped
        n, depth_max = inner.sim.resolution, float(pano_env.DEPTH_MM_MAX)
        if depth_unit != "mm":
            depth_max /= MM_PER_M
        self.observation_space = spaces.Dict({
            PIXELS: spaces.Dict({CAMERA: inner.observation_space[pano_env.RGB]}),
            _raw(DEPTH): spaces.Box(0.0, depth_max, (1, n, n), np.float32),
            AGENT_POS: spaces.Box(-np.inf, np.inf, (len(POSE_NAMES),), np.float32),
            _raw(GOAL_RGB): spaces.Box(0.0, 1.0, (PANORAMA_VIEWS, 3, n, n), np.float32),
            _raw(GOAL_DEPTH): spaces.Box(0.0, depth_max, (PANORAMA_VIEWS, 1, n, n), np.float32),
        })
        self.action_space = spaces.Box(-np.inf, np.inf, (len(Action),), np.float32)
        self.task_description = TASK  # the policy's task text: the datasets' for every frame
        self.task = inner.world.env
        # lerobot-eval's bound on a rollout's steps; the env cuts each episode at its own
        episodes = inner.episode_set.episodes if inner.episode_set is not None else ()
        self._max_episode_steps = inner.step_limit or max(
            (e.step_limit for e in episodes), default=default_step_limit(inner.world.navmap))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        episode_set = self.env.unwrapped.episode_set
        if episode_set is not None and "episode" not in options:
            options["episode"] = self._next % len(episode_set.episodes)
            self._next += self._stride
        observation, info = self.env.reset(seed=seed, options=options)
        return self._observation(observation, info), self._info(info)

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(int(np.argmax(action)))
        return (self._observation(observation, info), reward, terminated, truncated,
                self._info(info))

    def _observation(self, observation: dict, info: dict) -> dict:
        return lerobot_observation(observation, info["pose"], self.depth_unit)

    @staticmethod
    def _info(info: dict) -> dict:
        return {**info, "is_success": info["success"]}


@EnvConfig.register_subclass(ENV_TYPE)
@dataclass
class PanoEnvConfig(EnvConfig):
    """``--env.type=pano``: image-goal navigation in one pano environment."""

    task: str | None = "house1"
    """The pano environment: a built-in name (house1, house2, house17, area1, area2) or an
    imported scene file's path."""
    fps: int = FPS
    """Actions per second of simulated time (the datasets' fps)."""
    resolution: int = 64
    """Side of the square camera images, in pixels: the policy's training data's (an episode
    file fixes its own)."""
    episodes: str | None = None
    """An episode file to play (batch member k plays episodes k, k + batch, ...); None:
    episodes drawn from each reset's seed (lerobot-eval's ``--seed`` onwards)."""
    step_limit: int | None = None
    """Actions before an episode is cut; None: each episode's own (500 in the houses, 2,000
    in the areas)."""
    renderer: str = "auto"
    """pybullet renderer: ``tiny`` (CPU), ``egl`` (GPU) or ``auto``."""
    depth_unit: str = DEFAULT_DEPTH_UNIT
    """Unit of the depth handed to the policy: its training's ``--dataset.depth_output_unit``
    ("mm", lerobot 0.6.1's default, or "m")."""
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    """Filled from ``resolution``: the camera, the depth map, the pose and the action. The
    goal views are left out: lerobot's env features take 3-d images only."""
    features_map: dict[str, str] = field(default_factory=lambda: {
        f"{PIXELS}/{CAMERA}": RGB, _raw(DEPTH): DEPTH, AGENT_POS: STATE, ACTION: ACTION})
    """Env feature -> the policy's key."""

    def __post_init__(self) -> None:
        if self.depth_unit not in DEPTH_UNITS:
            raise PanoError(f"--env.depth_unit {self.depth_unit!r}; choose one of "
                            f"{', '.join(DEPTH_UNITS)}")
        n = self.resolution
        self.features = {
            f"{PIXELS}/{CAMERA}": PolicyFeature(type=FeatureType.VISUAL, shape=(n, n, 3)),
            _raw(DEPTH): PolicyFeature(type=FeatureType.VISUAL, shape=(n, n, 1)),
            AGENT_POS: PolicyFeature(type=FeatureType.STATE, shape=(len(POSE_NAMES),)),
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(len(Action),))}

    @property
    def gym_id(self) -> str:
        return pano_env.ENV_ID

    @property
    def gym_kwargs(self) -> dict:
        return {"env": self.task, "episodes": self.episodes, "resolution": self.resolution,
                "step_limit": self.step_limit, "renderer": self.renderer,
                "render_mode": "rgb_array"}

    def make_one(self, index: int = 0, stride: int = 1) -> LeRobotImageNav:
        """Batch member ``index`` of ``stride``: ``pano/ImageNav-v0`` in LeRobot's layout."""
        env = gym.make(self.gym_id, disable_env_checker=self.disable_env_checker,
                       **self.gym_kwargs)
        return LeRobotImageNav(env, self.depth_unit, index, stride)

    def create_envs(self, n_envs: int, use_async_envs: bool = False
                    ) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """``{"pano": {0: VectorEnv}}`` of ``n_envs`` envs, each frozen once its episode ends
        (lerobot's ``FreezeAfterEpisodeEnd``: the autoreset would draw a new episode, planning
        included, for nothing)."""
        fns = [freeze_after_episode_end(lambda i=i: self.make_one(i, n_envs))
               for i in range(n_envs)]
        mode = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}
        if use_async_envs and n_envs > 1:
            vec = gym.vector.AsyncVectorEnv(fns, context="forkserver", **mode)
        else:
            vec = gym.vector.SyncVectorEnv(fns, **mode)
        return {self.type: {0: vec}}
