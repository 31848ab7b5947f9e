"""Processors of the goal checker: LeRobot's default scaffold with IDENTITY normalisation."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import (
    PolicyAction,
    PolicyProcessorPipeline,
    make_default_pre_post_processors,
)

from pano_policy.policies.pano_goal_checker.configuration_pano_goal_checker import (
    PanoGoalCheckerConfig,
)


def make_pano_goal_checker_pre_post_processors(
    config: PanoGoalCheckerConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
           PolicyProcessorPipeline[PolicyAction, PolicyAction]]:
    """Rename -> batch -> device -> (identity) normalise; and back to the CPU."""
    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
