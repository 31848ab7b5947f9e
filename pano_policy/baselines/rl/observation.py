"""What the RL baselines see, as the paper gave it to them: RGBD and the relative goal vector,
and a stop by position.

- ``rgbd``: one (H, W, 4) uint8 image, the camera's RGB and its depth as a 4th channel scaled
  to the robot's depth range: ``round(255 * depth / depth_max)`` (``RobotConfig.depth_max``,
  10 m by default, so one level is ~4 cm); 0 stays 0 ("no return", too near or too far).
- ``goal``: Habitat's PointNav polar goal in the robot frame, encoded as Habitat's ResNet
  PointNav policy feeds it: ``(distance m, cos θ, sin θ)``, θ the bearing of the goal from the
  robot's heading, counter-clockwise positive. It is computed from ``info``'s true pose and
  goal (these methods know both, as in the paper).
- Stopping: the agent's actions are forward, left and right only; the episode's ``done`` is
  said for it as soon as the robot is within ``STOP_RADIUS`` (0.5 m) of the goal, as the
  navigator's LOC variant does.

``MeasurementWrapper`` (DFP) adds ``measure``: the measurements DFP learns to predict, the
geodesic distance to the goal (m) and the episode's collisions so far — training targets read
from ``info`` as PPO's reward is, never an input of the network.

``TargetImageWrapper`` (the target-driven actor-critic, after Zhu et al.) gives ``target``
instead of ``goal``: the goal panorama's first view (the view at the goal's heading) as RGBD
like ``rgbd``, the one target image Zhu et al.'s network sees; it stops by position the same.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pano_dataset.sim.actions import Action
from pano_policy.baselines.rl.rewards import REWARDS, Reward
from pano_policy.evaluation.env import DEPTH, GOAL_DEPTH, GOAL_RGB, RGB
from pano_policy.evaluation.episodes import STEP_LIMITS, SUCCESS_RADIUS

RGBD, GOAL, TARGET, MEASURE = "rgbd", "goal", "target", "measure"
MEASURES = ("geodesic_distance", "collisions")
"""What ``measure`` holds, by ``info`` key."""
STOP_RADIUS = SUCCESS_RADIUS
"""Metres: within this of the goal the episode's ``done`` is said (LOC's rule)."""
MOVES = 3
"""The agent's actions: ``Action.FORWARD``, ``LEFT``, ``RIGHT`` (``STOP`` is by position)."""


def rgbd(observation: dict, depth_max: float, rgb: str = RGB, depth: str = DEPTH
         ) -> np.ndarray:
    """The camera's RGB and depth (uint16 mm) as one (H, W, 4) uint8 image (``rgb`` and
    ``depth`` name other keys of (H, W, ...) images, the goal view's)."""
    scaled = np.rint(observation[depth].astype(np.float32) * (0.255 / depth_max))
    return np.concatenate([observation[rgb], np.clip(scaled, 0, 255).astype(np.uint8)[..., None]],
                          axis=-1)


def goal_vector(pose: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """``(distance, cos θ, sin θ)`` of ``goal`` (x, y, ...) from ``pose`` (x, y, yaw)."""
    dx, dy = float(goal[0] - pose[0]), float(goal[1] - pose[1])
    bearing = math.atan2(dy, dx) - float(pose[2])
    return np.array([math.hypot(dx, dy), math.cos(bearing), math.sin(bearing)], np.float32)


def observe(observation: dict, info: dict, depth_max: float) -> dict:
    """The baselines' observation from the env's observation and ``info``."""
    return {RGBD: rgbd(observation, depth_max), GOAL: goal_vector(info["pose"], info["goal"])}


def observe_target(observation: dict, info: dict, depth_max: float) -> dict:
    """The target-driven observation: the camera's RGBD and the goal panorama's first view."""
    first = {RGB: observation[GOAL_RGB][0], DEPTH: observation[GOAL_DEPTH][0]}
    return {RGBD: rgbd(observation, depth_max), TARGET: rgbd(first, depth_max)}


def observe_measures(observation: dict, info: dict, depth_max: float) -> dict:
    """PPO's observation and the measurements (``MEASURES``) DFP predicts."""
    return {**observe(observation, info, depth_max),
            MEASURE: np.array([info[key] for key in MEASURES], np.float32)}


def image_space(n: int) -> spaces.Box:
    """An (n, n, 4) uint8 RGBD image."""
    return spaces.Box(0, 255, (n, n, 4), np.uint8)


def at_goal(info: dict) -> bool:
    """The stopping rule: within ``STOP_RADIUS`` of the goal."""
    return float(info["distance_to_goal"]) <= STOP_RADIUS


class PointGoalWrapper(gym.Wrapper):
    """``pano/ImageNav-v0`` as the RL baselines get it: ``{rgbd, goal}`` observations, three
    actions, ``done`` said by position, and the reward named by ``reward`` (``REWARDS``).
    A subclass changes what is seen: ``observe`` and ``observation_spaces``."""

    observe = staticmethod(observe)
    """The observation from the env's observation, ``info`` and the depth range."""

    def __init__(self, env: gym.Env, reward: str = "pointnav") -> None:
        super().__init__(env)
        self.depth_max = env.unwrapped.sim.robot.depth_max
        self.reward: Reward = REWARDS[reward]()
        self.observation_space = spaces.Dict(self.observation_spaces(env))
        self.action_space = spaces.Discrete(MOVES)

    @staticmethod
    def observation_spaces(env: gym.Env) -> dict[str, spaces.Space]:
        """The observation's spaces by key, for the unwrapped ``env``."""
        navmap = env.unwrapped.world.navmap
        reach = navmap.resolution * math.hypot(*navmap.shape)  # the map's diagonal
        return {RGBD: image_space(env.observation_space[RGB].shape[0]),
                GOAL: spaces.Box(np.array([0, -1, -1], np.float32),
                                 np.array([reach, 1, 1], np.float32), dtype=np.float32)}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        observation, info = self.env.reset(seed=seed, options=options)
        self.reward.reset(info)
        return self.observe(observation, info, self.depth_max), info

    def step(self, action):
        observation, _, terminated, truncated, info = self.env.step(int(action))
        if not (terminated or truncated) and at_goal(info):
            observation, _, terminated, truncated, info = self.env.step(int(Action.STOP))
        return (self.observe(observation, info, self.depth_max), self.reward.step(info),
                terminated, truncated, info)


class TargetImageWrapper(PointGoalWrapper):
    """The target-driven actor-critic's view: ``{rgbd, target}`` (the goal panorama's first
    view as RGBD), no goal vector; actions, stopping and reward as ``PointGoalWrapper``'s."""

    observe = staticmethod(observe_target)

    @staticmethod
    def observation_spaces(env: gym.Env) -> dict[str, spaces.Space]:
        n = env.observation_space[RGB].shape[0]
        return {RGBD: image_space(n), TARGET: image_space(n)}



class MeasurementWrapper(PointGoalWrapper):
    """DFP's view: PPO's ``{rgbd, goal}`` and ``measure`` (``MEASURES``); actions, stopping
    and reward as ``PointGoalWrapper``'s."""

    observe = staticmethod(observe_measures)

    @staticmethod
    def observation_spaces(env: gym.Env) -> dict[str, spaces.Space]:
        navmap = env.unwrapped.world.navmap
        longest = math.sqrt(2) * navmap.resolution * float(navmap.free.sum())  # a cell once each
        high = np.array([longest, max(STEP_LIMITS)], np.float32)
        return {**PointGoalWrapper.observation_spaces(env),
                MEASURE: spaces.Box(np.zeros(2, np.float32), high, dtype=np.float32)}
