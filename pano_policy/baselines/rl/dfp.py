"""Direct future prediction (Dosovitskiy and Koltun, ICLR 2017), which no maintained library
implements: a supervised learner of how the measurements will change at a few future offsets
after each action, acting by the goal-weighted best prediction.

- **Measurements** (``observation.MEASURES``): the geodesic distance to the goal and the
  episode's collision count. Targets: ``m[t + τ] - m[t]`` for τ in ``offsets``; past the
  episode's end the last measurement stands (the robot stays where the episode left it).
- **Goal**: ``offset_weights ⊗ measure_weights``; the action is
  ``argmax_a goal · prediction(a)``.
- **Experience**: a step enters a replay of the ``replay`` most recent, with its targets, as
  soon as they are known (its farthest offset seen, or its episode over); every
  ``frames_per_update`` new frames one minibatch of ``batch_size`` is drawn and the taken
  action's prediction regressed on its targets (MSE).
  Acting is ε-greedy, ε falling linearly over ``explore_frames``.

``DFP`` has the surface of a stable-baselines3 model that ``train.py``, the callbacks and the
agents use (``learn``, ``predict``, ``save``, ``load``, ``num_timesteps``,
``set_random_seed``, ``set_logger``, ``get_env``), so it trains, checkpoints, resumes and
evaluates like the sb3 methods. A checkpoint holds the network, the optimiser and the frame
count, not the replay (as sb3's off-policy ``save`` does not): a resumed run refills it.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from pano_policy.baselines.rl.methods import DFPConfig
from pano_policy.baselines.rl.networks import DFPNetwork
from pano_policy.baselines.rl.observation import GOAL, MEASURE, MOVES, RGBD

FORMAT = "pano-dfp/1"


def future_targets(measures: np.ndarray, offsets: tuple[int, ...]) -> np.ndarray:
    """The targets of an episode's steps: ``measures`` (T + 1, M) holds the measurements at
    each step's observation and, last, after the final action; the result (T, offsets × M),
    offset-major, is ``m[min(t + τ, T)] - m[t]``."""
    steps = len(measures) - 1
    t = np.arange(steps)
    future = measures[np.minimum(t[:, None] + np.asarray(offsets)[None], steps)]
    return (future - measures[:steps, None]).reshape(steps, -1)


def goal_vector(config: DFPConfig) -> np.ndarray:
    """The goal: how much each predicted change counts (offset-major, as the targets)."""
    return np.outer(config.offset_weights, config.measure_weights).ravel().astype(np.float32)


class Replay:
    """The most recent ``capacity`` experiences: RGBD, goal vector, action, targets."""

    def __init__(self, capacity: int) -> None:
        self.capacity, self.size, self.next = capacity, 0, 0
        self.arrays: dict[str, np.ndarray] = {}

    def add(self, **columns: np.ndarray) -> None:
        """Append rows (every column the same length), overwriting the oldest when full."""
        if not self.arrays:
            self.arrays = {k: np.zeros((self.capacity, *v.shape[1:]), v.dtype)
                           for k, v in columns.items()}
        rows = len(next(iter(columns.values())))
        at = (self.next + np.arange(rows)) % self.capacity
        for key, value in columns.items():
            self.arrays[key][at] = value
        self.next = int((self.next + rows) % self.capacity)
        self.size = min(self.capacity, self.size + rows)

    def sample(self, rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
        pick = rng.integers(self.size, size=n)
        return {key: value[pick] for key, value in self.arrays.items()}


class DFP:
    """The DFP learner on a vectorized env of ``observation.MeasurementWrapper``s."""

    def __init__(self, env, config: DFPConfig | None = None, seed: int = 0,
                 device: str = "cpu", *, size: int | None = None,
                 inputs: int | None = None) -> None:
        self.config = config or DFPConfig()
        self.env, self.device = env, torch.device(device)
        if env is not None:
            spaces = env.observation_space
            size, inputs = spaces[RGBD].shape[0], spaces[GOAL].shape[0]
        self.size, self.inputs = size, inputs
        c = self.config
        self.goal = torch.as_tensor(goal_vector(c), device=self.device)
        self.net = DFPNetwork(size, inputs, MOVES, len(self.goal), c.hidden,
                              c.module_width).to(self.device)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=c.learning_rate,
                                          betas=(0.95, 0.999), eps=1e-4)
        self.num_timesteps, self.logger = 0, None
        self.replay = Replay(c.replay)
        self._last_obs, self._pending = None, []
        self.set_random_seed(seed)

    # ------------------------------------------------------------------ sb3's surface
    def set_random_seed(self, seed: int) -> None:
        """Seed exploration, minibatches and (from their next reset) the env's episodes."""
        self.rng = np.random.default_rng(seed)
        torch.manual_seed(seed)
        if self.env is not None:
            self.env.seed(seed)
            self._last_obs = None  # start fresh episodes from the new seeds

    def set_logger(self, logger) -> None:
        self.logger = logger

    def get_env(self):
        return self.env

    def epsilon(self) -> float:
        """The exploration rate at the current frame."""
        c = self.config
        done = min(1.0, self.num_timesteps / c.explore_frames)
        return c.explore_start + (c.explore_end - c.explore_start) * done

    def scores(self, observation: dict) -> np.ndarray:
        """The goal-weighted predictions (batch, actions) for a batch of observations."""
        with torch.no_grad():
            self.net.eval()
            predicted = self.net(torch.as_tensor(observation[RGBD], device=self.device),
                                 torch.as_tensor(observation[GOAL], device=self.device),
                                 self.goal)
        return (predicted @ self.goal).cpu().numpy()

    def predict(self, observation: dict, state=None, episode_start=None,
                deterministic: bool = True):
        """Actions for a batch of observations: the best-scored (``deterministic``), else
        ε-greedy at the current ε; no recurrent state (``None`` back)."""
        actions = self.scores(observation).argmax(axis=1)
        if not deterministic:
            explore = self.rng.random(len(actions)) < self.epsilon()
            actions[explore] = self.rng.integers(MOVES, size=int(explore.sum()))
        return actions, None

    def learn(self, total_timesteps: int, callback=None, reset_num_timesteps: bool = True,
              **_) -> DFP:
        """Act in the env for ``total_timesteps`` more frames (sb3's meaning, counted from
        the current frame when not ``reset_num_timesteps``), learning as it goes."""
        from stable_baselines3.common.callbacks import CallbackList

        if reset_num_timesteps:
            self.num_timesteps = 0
        end = self.num_timesteps + total_timesteps
        callback = callback or CallbackList([])
        callback.init_callback(self)
        if self._last_obs is None:
            self._last_obs = self.env.reset()
            self._pending = [[] for _ in range(self.env.num_envs)]
        horizon = max(self.config.offsets)
        callback.on_training_start(locals(), globals())
        due = 0
        while self.num_timesteps < end:
            obs = self._last_obs
            actions, _ = self.predict(obs, deterministic=False)
            self._last_obs, _, dones, infos = self.env.step(actions)
            for k, pending in enumerate(self._pending):
                pending.append((obs[RGBD][k], obs[GOAL][k], obs[MEASURE][k], actions[k]))
                if dones[k]:  # every step's targets known: the last measurement stands
                    last = infos[k]["terminal_observation"][MEASURE]
                    self._remember(pending, np.vstack([[p[2] for p in pending], [last]]),
                                   len(pending))
                    pending.clear()
                elif len(pending) > horizon:  # the oldest step's farthest future is seen
                    self._remember(pending, np.stack([p[2] for p in pending]), 1)
                    del pending[0]
            self.num_timesteps += self.env.num_envs
            due += self.env.num_envs
            while due >= self.config.frames_per_update:
                due -= self.config.frames_per_update
                if self.replay.size >= self.config.batch_size:
                    self._update()
            if not callback.on_step():
                break
        callback.on_training_end()
        return self

    def save(self, path: str | Path) -> None:
        torch.save({"format": FORMAT, "config": asdict(self.config), "size": self.size,
                    "inputs": self.inputs, "num_timesteps": self.num_timesteps,
                    "network": self.net.state_dict(), "optimizer": self.optimizer.state_dict()},
                   path)

    @classmethod
    def load(cls, path: str | Path, env=None, device: str = "cpu") -> DFP:
        """A saved model, on ``env`` to go on training, or on none to act."""
        saved = torch.load(path, map_location=device, weights_only=True)
        config = DFPConfig(**{k: tuple(v) if isinstance(v, list) else v
                              for k, v in saved["config"].items()})
        model = cls(env, config, device=device, size=saved["size"], inputs=saved["inputs"])
        model.net.load_state_dict(saved["network"])
        model.optimizer.load_state_dict(saved["optimizer"])
        model.num_timesteps = saved["num_timesteps"]
        return model

    # ------------------------------------------------------------------ learning
    def _remember(self, steps: list, measures: np.ndarray, rows: int) -> None:
        """The first ``rows`` of ``steps`` (rgbd, goal, measure, action) into the replay with
        their targets; ``measures``: the steps' measurements and any seen after them."""
        images, goals, _, actions = map(np.stack, zip(*steps[:rows], strict=True))
        targets = future_targets(measures, self.config.offsets)[:rows]
        self.replay.add(rgbd=images, goal=goals, action=actions.astype(np.int64),
                        target=targets.astype(np.float32))

    def _update(self) -> None:
        """One minibatch: the taken actions' predictions regressed on their targets."""
        batch = {k: torch.as_tensor(v, device=self.device)
                 for k, v in self.replay.sample(self.rng, self.config.batch_size).items()}
        self.net.train()
        predicted = self.net(batch["rgbd"], batch["goal"], self.goal)
        taken = predicted[torch.arange(len(predicted)), batch["action"]]
        loss = ((taken - batch["target"]) ** 2).sum(dim=1).mean()
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
