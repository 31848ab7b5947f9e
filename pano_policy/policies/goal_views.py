"""The goal panorama of every training frame, joined in by a processor step for ``lerobot-train``.

A ``lerobot-train`` batch holds only what the dataset's own rows give the processors:
``observation.*``, ``action``, ``next.reward``, ``*_is_pad``, ``index``, ``episode_index`` and
``task*`` (``goal.index`` is dropped by ``batch_to_transition``), while the navigation policy
and the goal checker also need the 8 views of the frame's goal, which live in another root.
``GoalViewsStep`` (registered as ``pano_goal_views``) adds them as ``GOAL_RGB`` and
``GOAL_DEPTH``:

- ``episode_index`` -> the episode's goal: a table read from the dataset's own parquet
  ``goal.index`` column (one value per episode), the step's state, saved as safetensors beside
  the weights with the rest of the pre-processor;
- goal -> the 8 frames of that goal's episode (views 0..7) in the sibling ``<env>-panoramas``
  root: the root the dataset's ``pano/manifest.json`` names, beside the dataset root (or its
  release there: ``pano_dataset.format.release.referenced_root``), whose content hash must be
  the one the manifest records.

The goal images are read **lazily**, on the first batch that needs them, from the panoramas
root (only its path is saved), decoded once and held in memory as uint8 RGB and uint16
millimetres (5 bytes a pixel: 8 × 1,400 goals at 64², the default, is 230 MB). They are added
in the values the loader gives the dataset's own frames: RGB float32 (B, 8, 3, H, W) in
[0, 1], depth float32 (B, 8, 1, H, W) in ``depth_unit`` (the encoder's ``depth_unit``, which is
``--dataset.depth_output_unit``: millimetres by default in lerobot 0.6.1), so ``frames.rgbd``
scales both alike.

An observation that already holds goal views (run time: the navigator hands the goal's
pictures in) goes through untouched, so a saved pre-processor works at run time without the
datasets.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.configs.types import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.processor import (
    ObservationProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    ProcessorStepRegistry,
    TransitionKey,
    make_default_policy_processor_steps,
    make_policy_processor_pipelines,
)

from pano_dataset.format.features import GOAL_INDEX, RGB, VIEW_INDEX
from pano_dataset.read import arrays
from pano_policy.policies.frames import DEPTH_UNITS, GOAL_DEPTH, GOAL_RGB, GOAL_VIEWS, MM_PER_M

GOAL_VIEWS_STEP = "pano_goal_views"
EPISODE_INDEX = "episode_index"

__all__ = ["GOAL_VIEWS_STEP", "GoalViewsStep", "goal_table", "panoramas_root"]


def goal_table(root: str | Path) -> torch.Tensor:
    """(episodes,) int64: the goal index of each episode of a dataset with ``goal.index``
    (trajectories, goal pairs), read from its own parquet files; -1 where an episode has no
    frame. One goal per episode, else ``ValueError``."""
    import pyarrow.parquet as pq

    if any(GOAL_INDEX not in pq.read_schema(p).names for p in arrays.data_files(root)):
        raise ValueError(f"{root}: the data has no {GOAL_INDEX!r} column (the goal views "
                         "come from trajectories or goal pairs)")
    episode = arrays.column(root, EPISODE_INDEX).astype(np.int64)
    goal = arrays.column(root, GOAL_INDEX).astype(np.int64)
    table = np.full(int(episode.max()) + 1, -1, np.int64)
    table[episode] = goal
    if (table[episode] != goal).any():
        raise ValueError(f"{root}: an episode has frames of more than one {GOAL_INDEX}")
    return torch.from_numpy(table)


def panoramas_root(root: str | Path) -> Path:
    """The panoramas root a dataset's manifest refers to, beside it; ``ValueError`` when the
    manifest names none or the root found is not the one it was built against."""
    from pano_dataset.format.release import referenced_root

    root = Path(root)
    manifest = json.loads((root / "pano" / "manifest.json").read_text())
    ref = manifest.get("panoramas")
    if ref is None:
        raise ValueError(f"{root}: its manifest refers to no panoramas root")
    found = referenced_root(root.parent, ref)
    have = found / "pano" / "manifest.json"
    if not have.exists():
        raise FileNotFoundError(f"{root}: its goal panoramas {ref['repo_id']} are not beside it "
                                f"(looked for {found})")
    sha = json.loads(have.read_text()).get("content_sha256")
    if ref.get("content_sha256") not in (None, sha):
        raise ValueError(f"{found}: content sha256 {str(sha)[:12]}, but {root.name} was built "
                         f"against {ref['content_sha256'][:12]}: not its goal panoramas")
    return found



def load_panoramas(root: str | Path) -> tuple[torch.Tensor, torch.Tensor]:
    """Every goal's 8 views of a panoramas root, decoded: uint8 RGB (goals, 8, 3, H, W) and
    uint16 depth in mm (goals, 8, 1, H, W), goal g = episode g, views in ``view.index``
    order."""
    try:
        rows = arrays.panorama_rows(arrays.column(root, EPISODE_INDEX),
                                    arrays.column(root, VIEW_INDEX), GOAL_VIEWS)
    except ValueError as exc:
        raise ValueError(f"{root}: {exc}") from exc
    frames = list(arrays.images(root))
    rgb = np.concatenate([f[0] for f in frames])[rows].transpose(0, 1, 4, 2, 3)
    depth = np.concatenate([f[1] for f in frames])[rows][:, :, None]
    return torch.from_numpy(np.ascontiguousarray(rgb)), torch.from_numpy(depth)


@ProcessorStepRegistry.register(GOAL_VIEWS_STEP)
@dataclass
class GoalViewsStep(ObservationProcessorStep):
    """Adds ``GOAL_RGB`` / ``GOAL_DEPTH`` (the 8 views of each frame's goal) to an observation
    from the batch's ``episode_index``; an observation that has them passes untouched."""

    panoramas_root: str | None = None
    """The ``<env>-panoramas`` root the goal views are read from, on first use."""
    depth_unit: str = "mm"
    """Unit of the float depth added: the encoder's ``depth_unit`` (the loader's
    ``--dataset.depth_output_unit``)."""
    goal_index: torch.Tensor | None = field(default=None, repr=False)
    """The state: (episodes,) goal of each episode of the training dataset, -1 for none."""
    _rgb: torch.Tensor | None = field(default=None, init=False, repr=False)
    _depth: torch.Tensor | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.depth_unit not in DEPTH_UNITS:
            raise ValueError(f"{GOAL_VIEWS_STEP}: depth_unit must be one of {DEPTH_UNITS}, "
                             f"got {self.depth_unit!r}")

    @classmethod
    def from_dataset(cls, root: str | Path | None, depth_unit: str = "mm") -> GoalViewsStep:
        """The step of a trajectories or goal-pairs root: its goal table and the panoramas
        root beside it. Without a root (no dataset at hand), a step that only passes goal
        views through."""
        if root is None:
            return cls(depth_unit=depth_unit)
        return cls(panoramas_root=str(panoramas_root(root)), depth_unit=depth_unit,
                   goal_index=goal_table(root))

    def get_config(self) -> dict:
        return {"panoramas_root": self.panoramas_root, "depth_unit": self.depth_unit}

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {} if self.goal_index is None else {"goal_index": self.goal_index}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.goal_index = state["goal_index"].to(torch.int64) if "goal_index" in state else None

    def views(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The decoded goal views (uint8 RGB, uint16 mm), read on the first call."""
        if self._rgb is None:
            if self.panoramas_root is None:
                raise ValueError(f"{GOAL_VIEWS_STEP}: the observation has no goal views "
                                 f"({GOAL_RGB}) and this step knows no panoramas root to "
                                 "read them from")
            self._rgb, self._depth = load_panoramas(self.panoramas_root)
        return self._rgb, self._depth

    def goals(self, episode_index) -> torch.Tensor:
        """The goal index of each of the batch's episodes."""
        if self.goal_index is None:
            raise ValueError(f"{GOAL_VIEWS_STEP}: no goal table (built without a dataset)")
        episodes = torch.as_tensor(episode_index, dtype=torch.int64).reshape(-1).cpu()
        if (episodes < 0).any() or (episodes >= len(self.goal_index)).any():
            raise ValueError(f"{GOAL_VIEWS_STEP}: episode index out of the goal table's "
                             f"{len(self.goal_index)} episodes")
        goals = self.goal_index[episodes]
        if (goals < 0).any():
            raise ValueError(f"{GOAL_VIEWS_STEP}: an episode of the batch has no goal")
        return goals

    def observation(self, observation: dict) -> dict:
        if GOAL_RGB in observation and GOAL_DEPTH in observation:
            return observation
        extra = self.transition.get(TransitionKey.COMPLEMENTARY_DATA) or {}
        if EPISODE_INDEX not in extra:
            raise ValueError(f"{GOAL_VIEWS_STEP}: the observation has no goal views "
                             f"({GOAL_RGB}) and the batch no {EPISODE_INDEX} to look them up")
        goals = self.goals(extra[EPISODE_INDEX])
        rgb, depth = self.views()
        depth_goal = depth[goals].to(torch.float32)
        observation[GOAL_RGB] = rgb[goals].to(torch.float32) / 255.0
        observation[GOAL_DEPTH] = depth_goal / MM_PER_M if self.depth_unit == "m" else depth_goal
        return observation

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        """Adds the goal views beside the camera they are pictures of (same size)."""
        obs = features.get(PipelineFeatureType.OBSERVATION, {})
        if RGB in obs and GOAL_RGB not in obs:
            side = tuple(obs[RGB].shape[-2:])
            obs[GOAL_RGB] = PolicyFeature(FeatureType.VISUAL, (GOAL_VIEWS, 3, *side))
            obs[GOAL_DEPTH] = PolicyFeature(FeatureType.VISUAL, (GOAL_VIEWS, 1, *side))
        return features


def goal_view_processors(config, dataset_stats: dict | None = None, dataset_meta: Any = None
                         ) -> tuple[PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
                                    PolicyProcessorPipeline[PolicyAction, PolicyAction]]:
    """The processors of a model that needs the goal views (``pano_nav``,
    ``pano_goal_checker``): rename -> batch -> goal views -> device -> (identity) normalise;
    and back to the CPU.

    The goal views come from the dataset ``dataset_meta`` is of, else ``config.dataset_root``
    (``lerobot-train`` hands a plugin's factory no dataset — lerobot 0.6's
    ``make_reward_pre_post_processors`` passes only ``dataset_stats`` — but the model, made
    first, records its dataset's root there); with neither, the step only passes goal views
    through."""
    root = dataset_meta.root if dataset_meta is not None else config.dataset_root
    s = make_default_policy_processor_steps(config, dataset_stats,
                                            normalizer_device=config.device)
    goal = GoalViewsStep.from_dataset(root, depth_unit=config.encoder.depth_unit)
    return make_policy_processor_pipelines(
        input_steps=[s.rename_observations, s.add_batch_dim, goal, s.to_device, s.normalize],
        output_steps=[s.unnormalize, s.to_cpu])
