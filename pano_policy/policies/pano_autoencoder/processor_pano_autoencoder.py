"""Processors of the autoencoder: LeRobot's default scaffold with IDENTITY normalisation
(the frames are scaled inside the model by fixed ranges)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import (
    PolicyAction,
    PolicyProcessorPipeline,
    make_default_pre_post_processors,
)

from pano_policy.policies.pano_autoencoder.configuration_pano_autoencoder import (
    PanoAutoencoderConfig,
)


def make_pano_autoencoder_pre_post_processors(
    config: PanoAutoencoderConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
           PolicyProcessorPipeline[PolicyAction, PolicyAction]]:
    """Rename -> batch -> device -> (identity) normalise; and back to the CPU."""
    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
