"""A random agent: each action uniform over forward, left, right and done (Habitat's
RandomAgent), seeded by ``--seed`` and the episode."""

from __future__ import annotations

import numpy as np

from pano_dataset.sim.actions import Action
from pano_policy.evaluation.agents import Agent, register_agent

STREAM = 21  # seed stream of the random agent's choices


@register_agent
class RandomAgent(Agent):
    name = "random"

    def reset(self, observation: dict, info: dict) -> None:
        super().reset(observation, info)
        self.rng = np.random.default_rng([self.spec.seed, STREAM, int(info["episode_id"])])

    def act(self, observation: dict, info: dict) -> int:
        return int(self.rng.integers(len(Action)))
