"""Processors of the goal checker: LeRobot's default scaffold with IDENTITY normalisation
(the frames are scaled inside the model by fixed ranges), and the goal panorama's views joined
in for ``lerobot-train`` (``goal_views``: at run time the observation brings them and the step
passes it through)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline

from pano_policy.policies.goal_views import goal_view_processors
from pano_policy.policies.pano_goal_checker.configuration_pano_goal_checker import (
    PanoGoalCheckerConfig,
)


def make_pano_goal_checker_pre_post_processors(
    config: PanoGoalCheckerConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
    dataset_meta: Any | None = None,
) -> tuple[PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
           PolicyProcessorPipeline[PolicyAction, PolicyAction]]:
    """See ``goal_views.goal_view_processors``."""
    return goal_view_processors(config, dataset_stats, dataset_meta)
