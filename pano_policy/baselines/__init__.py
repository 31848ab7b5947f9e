"""Baselines evaluated through the same harness as the navigator: the expert (the harness's
upper bound), a random agent, any LeRobot policy folder, and the trained RL baselines
(``rl``: ``--agent ppo``). Importing registers them."""

from pano_policy.baselines import (  # noqa: F401  (registers)
    expert,
    lerobot_policy,
    random_agent,
    rl,
)
