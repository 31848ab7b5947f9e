"""The paper's three networks as LeRobot models, one folder each in LeRobot's naming.

Importing this registers ``pano_autoencoder`` and ``pano_nav`` with ``PreTrainedConfig``,
``pano_goal_checker`` with ``RewardModelConfig`` and the ``pano_goal_views`` processor step
(``goal_views``) with ``ProcessorStepRegistry``, so that LeRobot's factories
(``get_policy_class``, ``get_reward_model_class``, ``make_pre_post_processors``,
``lerobot-train``) find them.
"""

from pano_policy.policies import goal_views  # noqa: F401  (registers pano_goal_views)
from pano_policy.policies.pano_autoencoder import PanoAutoencoderConfig
from pano_policy.policies.pano_goal_checker import PanoGoalCheckerConfig
from pano_policy.policies.pano_nav import VARIANTS, PanoNavConfig

__all__ = ["VARIANTS", "PanoAutoencoderConfig", "PanoGoalCheckerConfig", "PanoNavConfig"]
