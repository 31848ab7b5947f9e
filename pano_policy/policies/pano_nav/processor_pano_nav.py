"""Processors of the navigation policy: LeRobot's default scaffold with IDENTITY normalisation
(the frames are scaled inside the model by fixed ranges, the action is one-hot), and the goal
panorama's views joined in for ``lerobot-train`` (``goal_views``: a batch of the trajectories
holds no goal views; at run time the observation brings them and the step passes it through)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import (
    PolicyAction,
    PolicyProcessorPipeline,
    make_default_policy_processor_steps,
    make_policy_processor_pipelines,
)

from pano_policy.policies.goal_views import GoalViewsStep
from pano_policy.policies.pano_nav.configuration_pano_nav import PanoNavConfig


def make_pano_nav_pre_post_processors(
    config: PanoNavConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
    dataset_meta: Any | None = None,
) -> tuple[PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
           PolicyProcessorPipeline[PolicyAction, PolicyAction]]:
    """Rename -> batch -> goal views -> device -> (identity) normalise; and back to the CPU.

    The goal views come from the dataset ``dataset_meta`` is of, else ``config.dataset_root``
    (what ``lerobot-train`` gives: the policy, made first, records its dataset's root there);
    with neither, the step only passes goal views through."""
    root = dataset_meta.root if dataset_meta is not None else config.dataset_root
    s = make_default_policy_processor_steps(config, dataset_stats,
                                            normalizer_device=config.device)
    goal = GoalViewsStep.from_dataset(root, depth_unit=config.encoder.depth_unit)
    return make_policy_processor_pipelines(
        input_steps=[s.rename_observations, s.add_batch_dim, goal, s.to_device, s.normalize],
        output_steps=[s.unnormalize, s.to_cpu])
