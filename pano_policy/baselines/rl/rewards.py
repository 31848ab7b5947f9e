"""Rewards of the RL baselines, one small class each, computed from the env's ``info``.

A reward is told the episode's first ``info`` (``reset``) and then each step's (``step``); it
returns that step's reward. ``REWARDS`` holds them by name (``@register_reward``).
"""

from __future__ import annotations

from typing import ClassVar

from pano_policy.evaluation.env import SLACK_REWARD, SUCCESS_REWARD


class Reward:
    """Base class: the reward of one step from the ``info`` after it."""

    name: ClassVar[str] = ""

    def reset(self, info: dict) -> None:
        """Start an episode at ``info`` (the reset's)."""

    def step(self, info: dict) -> float:
        raise NotImplementedError


REWARDS: dict[str, type[Reward]] = {}


def register_reward(cls: type[Reward]) -> type[Reward]:
    """Make a ``Reward`` subclass selectable by its ``name``."""
    REWARDS[cls.name] = cls
    return cls


@register_reward
class PointNavReward(Reward):
    """Habitat's PointNav reward (the env's own): ``slack`` per step, plus the decrease of the
    geodesic distance to the goal since the last step, plus ``success`` on success."""

    name = "pointnav"

    def __init__(self, slack: float = SLACK_REWARD, success: float = SUCCESS_REWARD) -> None:
        self.slack, self.success = slack, success
        self._geodesic = 0.0

    def reset(self, info: dict) -> None:
        self._geodesic = float(info["geodesic_distance"])

    def step(self, info: dict) -> float:
        geodesic = float(info["geodesic_distance"])
        reward = self.slack + (self._geodesic - geodesic) + self.success * bool(info["success"])
        self._geodesic = geodesic
        return reward


@register_reward
class TargetReward(Reward):
    """Zhu et al.'s target-driven reward: ``goal`` on reaching the target, else ``slack``."""

    name = "target"

    def __init__(self, goal: float = 10.0, slack: float = -0.01) -> None:
        self.goal, self.slack = goal, slack

    def step(self, info: dict) -> float:
        return self.goal if info["success"] else self.slack
