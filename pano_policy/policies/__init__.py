"""The paper's three networks as LeRobot models, one folder each in LeRobot's naming.

Importing this registers ``pano_autoencoder`` and ``pano_nav`` with ``PreTrainedConfig`` and
``pano_goal_checker`` with ``RewardModelConfig``, so that LeRobot's factories
(``get_policy_class``, ``get_reward_model_class``, ``lerobot-train``) find them.
"""

from pano_policy.policies.pano_autoencoder import PanoAutoencoderConfig
from pano_policy.policies.pano_goal_checker import PanoGoalCheckerConfig
from pano_policy.policies.pano_nav import VARIANTS, PanoNavConfig

__all__ = ["VARIANTS", "PanoAutoencoderConfig", "PanoGoalCheckerConfig", "PanoNavConfig"]
