"""pano_policy: the paper's three networks (autoencoder, navigation policy, goal checker) as
LeRobot policies, the navigator and its evaluation. It builds on pano_dataset's simulator,
scenes and planner; pano_dataset never imports it.

Importing it registers the models with LeRobot (``pano_policy.policies``: ``pano_autoencoder``,
``pano_nav``, ``pano_goal_checker`` and the ``pano_goal_views`` processor step), so that
``lerobot-train --policy.discover_packages_path=pano_policy`` and a fresh process's
``get_policy_class`` / ``make_pre_post_processors`` find them. That loads torch and lerobot's
configs (about 3.5 s on 2 cores), never pybullet."""

import pano_policy.policies  # noqa: F401  (registers the models with LeRobot)
