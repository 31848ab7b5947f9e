"""Processors of the navigation policy: LeRobot's default scaffold with IDENTITY normalisation
(the frames are scaled inside the model by fixed ranges, the action is one-hot)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import (
    PolicyAction,
    PolicyProcessorPipeline,
    make_default_pre_post_processors,
)

from pano_policy.policies.pano_nav.configuration_pano_nav import PanoNavConfig


def make_pano_nav_pre_post_processors(
    config: PanoNavConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
           PolicyProcessorPipeline[PolicyAction, PolicyAction]]:
    """Rename -> batch -> device -> (identity) normalise; and back to the CPU."""
    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
