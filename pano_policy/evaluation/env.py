"""``pano/ImageNav-v0``: the Gymnasium environment every agent is evaluated in.

The robot starts at an episode's start and sees its RGBD camera and the goal's 8-view panorama;
actions are ``Discrete(4)`` (forward 0.1 m, left 10°, right 10°, done: ``Action``). An
episode ends (``terminated``) at ``done`` or at a collision (a failure: the paper's rule), and
is cut (``truncated``) when the step limit is spent. ``collisions="block"`` (for training
learners as Habitat does, never for evaluation) keeps an episode going after a collision: the
robot stays where it was. ``info`` holds what a researcher (and the
LOC variant, and the expert) may look at but a map-free agent must not: the pose, the
collision flag, the straight and geodesic distances to the goal, the path driven.

Reward (for learners; the evaluation does not use it): Habitat's PointNav reward, -0.01 per
action plus the decrease of the geodesic distance to the goal, plus 2.5 on success.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pano_dataset.errors import PanoError
from pano_dataset.expert.planner import GoalPlanner
from pano_dataset.sim.actions import Action
from pano_dataset.sim.pose import Pose2D
from pano_dataset.sim.robot import RobotConfig
from pano_dataset.sim.simulator import PANORAMA_VIEWS, Simulator
from pano_policy.evaluation.episodes import SUCCESS_RADIUS, Episode, EpisodeSet
from pano_policy.evaluation.world import EvalWorld, open_world

ENV_ID = "pano/ImageNav-v0"
SLACK_REWARD, SUCCESS_REWARD = -0.01, 2.5  # Habitat's PointNav reward terms
RGB, DEPTH, GOAL_RGB, GOAL_DEPTH = "rgb", "depth", "goal_rgb", "goal_depth"
"""The observation's keys: the camera's RGB (H, W, 3) uint8 and depth (H, W) uint16 mm, and
the goal panorama's (8, H, W, 3) and (8, H, W) views, first view at the goal's heading."""
DEPTH_MM_MAX = 65535
COLLISIONS = ("end", "block")
"""What a collision does: ``end`` the episode as a failure (the paper's rule, the evaluation's),
or ``block`` the move and go on (Habitat's training rule)."""


class ImageNavEnv(gym.Env):
    """Image-goal navigation in one pano environment (a built-in name or an imported file).

    Episodes come from an episode file (``episodes=``: played in order, or the one
    ``reset(options={"episode": k})`` names), or are drawn from the reset's seed: a free
    goal and a start at least 1 m away that the expert can drive to it.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, env: str = "house1", episodes: str | Path | EpisodeSet | None = None,
                 resolution: int = 64, robot: RobotConfig | None = None,
                 renderer: str = "auto", step_limit: int | None = None,
                 render_mode: str | None = None, world: EvalWorld | None = None,
                 collisions: str = "end") -> None:
        if collisions not in COLLISIONS:
            raise PanoError(f"collisions {collisions!r}; choose one of {', '.join(COLLISIONS)}")
        self.collisions = collisions
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise PanoError(f"render_mode {render_mode!r}; choose rgb_array or None")
        if episodes is not None and not isinstance(episodes, EpisodeSet):
            episodes = EpisodeSet.load(Path(episodes))
        self.episode_set = episodes
        if episodes is not None:
            resolution, robot = episodes.resolution, episodes.robot
        self.world = world or open_world(env, robot or RobotConfig(), resolution, renderer)
        if episodes is not None:
            self.world.check_episodes(episodes)
        self.sim: Simulator = self.world.sim
        self.render_mode = render_mode
        self.step_limit = step_limit
        n = self.sim.resolution
        self.observation_space = spaces.Dict({
            RGB: spaces.Box(0, 255, (n, n, 3), np.uint8),
            DEPTH: spaces.Box(0, DEPTH_MM_MAX, (n, n), np.uint16),
            GOAL_RGB: spaces.Box(0, 255, (PANORAMA_VIEWS, n, n, 3), np.uint8),
            GOAL_DEPTH: spaces.Box(0, DEPTH_MM_MAX, (PANORAMA_VIEWS, n, n), np.uint16),
        })
        self.action_space = spaces.Discrete(len(Action))
        self._next = 0
        self.episode: Episode | None = None

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        if self.episode_set is not None:
            k = options.get("episode", self._next)
            if not 0 <= k < len(self.episode_set.episodes):
                raise PanoError(f"episode {k}: the file holds episodes 0 to "
                                f"{len(self.episode_set.episodes) - 1}")
            self.episode = self.episode_set.episodes[k]
            self._next = (k + 1) % len(self.episode_set.episodes)
        else:
            self.episode = self.world.sample_episode(self.np_random, self.step_limit)
        ep = self.episode
        self.limit = self.step_limit or ep.step_limit
        self.planner = GoalPlanner(self.world.navmap, (ep.goal.x, ep.goal.y),
                                   self.world.planner)
        self.sim.reset(ep.start)
        goal_views = self.sim.panorama(ep.goal)
        self._goal = (np.stack([v.rgb for v in goal_views]),
                      np.stack([v.depth for v in goal_views]))
        self.steps, self.path_length, self.collided, self.success = 0, 0.0, False, False
        self.called_done, self.collision_count = False, 0
        self._geodesic = self.planner.distance((ep.start.x, ep.start.y))
        return self._observation(), self._info()

    def step(self, action):
        if self.episode is None:
            raise RuntimeError("call reset() before step()")
        action = Action(int(action))
        before = self.sim.pose
        self.steps += 1
        terminated = False
        if action == Action.STOP:
            self.called_done = terminated = True
            self.success = self.sim.pose.distance_to(self.episode.goal) <= SUCCESS_RADIUS
        else:
            result = self.sim.step(action)
            self.path_length += before.distance_to(result.pose)
            self.collided = result.collided
            self.collision_count += result.collided
            terminated = result.collided and self.collisions == "end"
        geodesic = self.planner.distance((self.sim.pose.x, self.sim.pose.y))
        reward = SLACK_REWARD + (self._geodesic - geodesic) + SUCCESS_REWARD * self.success
        self._geodesic = geodesic
        truncated = not terminated and self.steps >= self.limit
        return self._observation(), float(reward), terminated, truncated, self._info()

    def render(self):
        if self.render_mode == "rgb_array":
            return self.sim.render().rgb
        return None

    def close(self) -> None:
        pass  # the simulator belongs to the world, which may serve other envs in this process

    # ------------------------------------------------------------------ helpers
    def _observation(self) -> dict:
        frame = self.sim.render()
        # fresh goal arrays each time: a caller may keep and modify what it was given
        return {RGB: frame.rgb, DEPTH: frame.depth, GOAL_RGB: self._goal[0].copy(),
                GOAL_DEPTH: self._goal[1].copy()}

    def _info(self) -> dict:
        ep, pose = self.episode, self.sim.pose
        return {"episode_id": ep.episode_id, "pose": pose.as_array(),
                "goal": ep.goal.as_array(), "collided": self.collided,
                "collisions": self.collision_count,
                "distance_to_goal": pose.distance_to(ep.goal),
                "geodesic_distance": self._geodesic, "path_length": self.path_length,
                "steps": self.steps, "step_limit": self.limit, "success": self.success,
                "called_done": self.called_done}

    @property
    def pose(self) -> Pose2D:
        return self.sim.pose


def register() -> None:
    """Register ``pano/ImageNav-v0`` with Gymnasium (``import pano_policy.evaluation`` does)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="pano_policy.evaluation.env:ImageNavEnv")
