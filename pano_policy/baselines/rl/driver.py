"""Driving a trained (recurrent or not) policy one step at a time: its state reset per episode,
actions by argmax (the navigator's rule too; Habitat samples)."""

from __future__ import annotations

import numpy as np


class RecurrentDriver:
    """Actions of an sb3 (recurrent or not) model for one env, episode by episode."""

    def __init__(self, model) -> None:
        self.model = model
        self.reset()

    def reset(self) -> None:
        """Forget the last episode (the recurrent state starts afresh)."""
        self.state, self.start = None, np.ones(1, bool)

    def act(self, observation: dict) -> int:
        """The action for a baselines observation (a wrapper's ``observe``)."""
        batch = {key: value[None] for key, value in observation.items()}
        action, self.state = self.model.predict(batch, self.state, self.start,
                                                deterministic=True)
        self.start = np.zeros(1, bool)
        return int(action[0])


def success_rate(model, env, seeds: list[int]) -> float:
    """The share of the episodes drawn from ``seeds`` in the wrapped ``env`` that ``model``
    finishes at the goal."""
    driver, wins = RecurrentDriver(model), 0
    for seed in seeds:
        observation, info = env.reset(seed=seed)
        driver.reset()
        done = False
        while not done:
            observation, _, terminated, truncated, info = env.step(driver.act(observation))
            done = terminated or truncated
        wins += bool(info["success"])
    return wins / len(seeds)
