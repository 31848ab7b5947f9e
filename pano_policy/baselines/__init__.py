"""Baselines evaluated through the same harness as the navigator: the expert (the harness's
upper bound), a random agent, and any LeRobot policy folder. Importing registers them."""

from pano_policy.baselines import expert, lerobot_policy, random_agent  # noqa: F401  (registers)
