"""``pano_goal_checker``: the reward model that says whether the robot is at the goal."""

from pano_policy.policies.pano_goal_checker.configuration_pano_goal_checker import (
    PanoGoalCheckerConfig,
)

__all__ = ["PanoGoalCheckerConfig"]
