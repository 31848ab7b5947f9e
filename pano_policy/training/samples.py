"""Training examples as index arrays into the embedding caches, and their split.

A policy example is the rows of its history frames (oldest first; before an episode's first
frame the first frame repeats, as lerobot's loader pads) and the rows of its goal's panorama
views, with the expert's action. A goal-checker example is a pair's row, its goal's 8 view
rows, the label (``next.reward``) and the pair's kind.

Two splits: ``goal`` (the datasets' own: test goals are never seen in training — the
headline) and ``paper`` (the paper's: a random 80/20 of the training goals' trajectories, a
random 90/10 of their pairs; the test goals' data is left out), seeded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pano_dataset.errors import PanoError
from pano_dataset.format.features import ACTION, GOAL_INDEX, PAIR_KIND, REWARD, VIEW_INDEX
from pano_dataset.read.arrays import panorama_rows
from pano_dataset.sim.actions import ACTION_NAMES
from pano_policy.policies.frames import GOAL_VIEWS
from pano_policy.training.data import Source

SPLITS = ("goal", "paper")
PAPER_TEST_FRACTION = {"trajectories": 0.2, "goal_pairs": 0.1}
STOP = ACTION_NAMES.index("stop")


@dataclass(frozen=True)
class Examples:
    """Index arrays of one model's examples; ``train``/``test`` select among them."""

    frames: np.ndarray
    """(N, F) rows of the frames' embeddings (policy: the history, oldest first; goal checker:
    the pair's current view, F = 1)."""
    goals: np.ndarray
    """(N, 8) rows of the goal views' embeddings in the panoramas root, view order."""
    views: int
    """Goal views an example uses: the first ``views`` of ``goals`` (8, or 1 for "1G")."""
    labels: np.ndarray
    """(N,) class: the expert's action (forward, left, right, stop) or at-goal (1) / not (0)."""
    kinds: np.ndarray
    """(N,) the pair kind (goal checker) or the episode index (policy)."""
    train: np.ndarray
    """Example indices of the training split."""
    test: np.ndarray
    """Example indices of the test split (where the best epoch is chosen and metrics told)."""

    def with_training(self, extra: Examples) -> Examples:
        """These examples and every one of ``extra`` added to the training split (``extra``'s
        frame rows already point past this set's frames, in one joined table)."""
        n = len(self.labels)
        if extra.views != self.views or extra.frames.shape[1] != self.frames.shape[1]:
            raise ValueError("examples of another history or goal-view count")
        join = np.concatenate
        return Examples(join([self.frames, extra.frames]), join([self.goals, extra.goals]),
                        self.views, join([self.labels, extra.labels]),
                        join([self.kinds, extra.kinds]),
                        join([self.train, n + np.arange(len(extra.labels))]), self.test)

    def gather(self, which: np.ndarray, frame_emb: torch.Tensor, goal_emb: torch.Tensor,
               roll: np.ndarray | None = None) -> torch.Tensor:
        """(len(which), F + views, D) float32 embeddings of the chosen examples. With ``roll``
        (a first view per example, drawn at random in training), each example's panorama
        starts at that view (kept in order): view 0's heading is drawn at random per goal, so
        which view comes first carries no meaning and the label stays true. ``index_select``
        on the memory-mapped tables: about 5x faster than numpy's fancy indexing here."""
        n, goals = len(which), self.goals[which]
        if roll is not None:
            views = goals.shape[1]
            start = roll[:, None]
            goals = np.take_along_axis(goals, (np.arange(views)[None] + start) % views, axis=1)
        goals = goals[:, : self.views]
        frames = torch.index_select(frame_emb, 0, torch.from_numpy(self.frames[which].ravel()))
        goal = torch.index_select(goal_emb, 0, torch.from_numpy(goals.ravel()))
        return torch.cat([frames.view(n, self.frames.shape[1], -1),
                          goal.view(n, self.views, -1)], dim=1).float()


def goal_view_rows(panoramas: Source) -> np.ndarray:
    """(goals, 8) row of each goal's view ``k`` in the panoramas root."""
    try:
        return panorama_rows(panoramas.column(GOAL_INDEX), panoramas.column(VIEW_INDEX),
                             GOAL_VIEWS)
    except ValueError as exc:
        raise PanoError(f"{panoramas.root}: {exc}") from exc


def _split(episode: np.ndarray, n_train_episodes: int, split: str, test_fraction: float,
           seed: int, by_episode: bool) -> tuple[np.ndarray, np.ndarray]:
    if split not in SPLITS:
        raise PanoError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)}")
    in_train_goals = episode < n_train_episodes
    if split == "goal":
        return np.flatnonzero(in_train_goals), np.flatnonzero(~in_train_goals)
    rng = np.random.default_rng([seed, 7])
    if by_episode:  # whole trajectories go to one side
        chosen = rng.permutation(n_train_episodes)[: max(1, round(test_fraction *
                                                                  n_train_episodes))]
        test = in_train_goals & np.isin(episode, chosen)
    else:
        pick = np.flatnonzero(in_train_goals)
        test = np.zeros(len(episode), bool)
        test[rng.permutation(pick)[: max(1, round(test_fraction * len(pick)))]] = True
    return np.flatnonzero(in_train_goals & ~test), np.flatnonzero(test)


def history_rows(episode: np.ndarray, offsets: list[int]) -> np.ndarray:
    """(N, F) rows of each frame's history (frame ``k`` + each offset, oldest first), for frames
    stored episode after episode; before an episode's first frame the first frame repeats."""
    index = np.arange(len(episode))
    starts = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
    first = starts[np.searchsorted(starts, index, side="right") - 1]
    return np.maximum(index[:, None] + np.asarray(offsets)[None], first[:, None])


def policy_examples(trajectories: Source, panoramas: Source, offsets: list[int],
                    goal_views: int, with_stop: bool, split: str, seed: int) -> Examples:
    """Every trajectory frame (its ``stop`` frames only ``with_stop``) as a policy example."""
    episode = trajectories.column("episode_index").astype(np.int64)
    index = trajectories.column("index").astype(np.int64)
    if not np.array_equal(index, np.arange(len(index))):
        raise PanoError(f"{trajectories.root}: the frames' index is not 0..N-1 in file order")
    history = history_rows(episode, offsets)
    labels = trajectories.vectors(ACTION).argmax(1).astype(np.int64)
    goal = trajectories.column(GOAL_INDEX).astype(np.int64)
    goals = goal_view_rows(panoramas)[goal]
    keep = np.ones(len(labels), bool) if with_stop else labels != STOP
    history, goals, labels, episode = history[keep], goals[keep], labels[keep], episode[keep]
    train, test = _split(episode, trajectories.train_episodes, split,
                         PAPER_TEST_FRACTION["trajectories"], seed, by_episode=True)
    return Examples(history, goals, goal_views, labels, episode, train, test)


def pair_examples(pairs: Source, panoramas: Source, split: str, seed: int) -> Examples:
    """Every goal pair as a goal-checker example."""
    goal = pairs.column(GOAL_INDEX).astype(np.int64)
    labels = np.rint(pairs.column(REWARD)).astype(np.int64)
    kinds = pairs.column(PAIR_KIND).astype(np.int64)
    episode = pairs.column("episode_index").astype(np.int64)
    train, test = _split(episode, pairs.train_episodes, split,
                         PAPER_TEST_FRACTION["goal_pairs"], seed, by_episode=False)
    return Examples(np.arange(len(goal))[:, None], goal_view_rows(panoramas)[goal], GOAL_VIEWS,
                    labels, kinds, train, test)
