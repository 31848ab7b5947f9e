"""The one way an RGBD frame becomes a network input, whichever way it arrives.

A frame reaches a model from the dataset files (uint8 RGB, uint16 depth in mm), through
``lerobot-train``'s loader (float RGB in [0, 1], channels first; float depth in the loader's
``depth_output_unit``) or from the simulator (H×W×3 uint8 RGB, uint16 mm depth). All of them
give the same tensor: RGB in [0, 1] and depth in metres divided by the robot's depth range,
clipped to [0, 1] — a fixed, documented scaling, not the datasets' MEAN_STD statistics (which
would blow the inputs up to ±28: see docs/models.md).
"""

from __future__ import annotations

import numpy as np
import torch

from pano_dataset.format.features import DEPTH, RGB
from pano_dataset.sim.simulator import PANORAMA_VIEWS

MM_PER_M = 1000.0  # the loader's own factor (lerobot.datasets.depth_utils.MM_PER_METRE)
DEPTH_UNITS = ("m", "mm")

GOAL_VIEWS = PANORAMA_VIEWS
"""Views of a goal panorama (8, 45° apart)."""
GOAL_RGB = "observation.goal.rgb"
"""The goal panorama's RGB views at run time: (B, 8, 3, H, W) or (B, 8, H, W, 3)."""
GOAL_DEPTH = "observation.goal.depth"
"""The goal panorama's depth views at run time: (B, 8, H, W), (B, 8, 1, H, W) or (B, 8, H, W, 1)."""
EMBEDDINGS = "observation.embeddings"
"""Precomputed autoencoder embeddings (B, frames, D): how the cached training path feeds the
policy and the goal checker (history frames first, then the goal views)."""

__all__ = ["DEPTH", "DEPTH_UNITS", "EMBEDDINGS", "GOAL_DEPTH", "GOAL_RGB", "GOAL_VIEWS", "RGB",
           "rgbd"]


def _tensor(x) -> torch.Tensor:
    return x if isinstance(x, torch.Tensor) else torch.from_numpy(np.ascontiguousarray(x))


def _rgb(rgb) -> torch.Tensor:
    t = _tensor(rgb)
    if t.ndim >= 3 and t.shape[-1] == 3 and t.shape[-3] != 3:
        t = t.movedim(-1, -3)
    if t.shape[-3] != 3:
        raise ValueError(f"RGB must have 3 channels, got shape {tuple(t.shape)}")
    if t.dtype == torch.uint8:
        return t.to(torch.float32) / 255.0
    return t.to(torch.float32)


def _depth_m(depth, unit: str, frame_ndim: int) -> torch.Tensor:
    """Depth in metres with the frames' shape (..., H, W); ``frame_ndim`` = that shape's ndim,
    so that a channel axis (..., 1, H, W) or (..., H, W, 1) is told from a batch axis."""
    t = _tensor(depth)
    if t.ndim == frame_ndim + 1:
        if t.shape[-1] == 1:
            t = t.squeeze(-1)
        elif t.shape[-3] == 1:
            t = t.squeeze(-3)
    if t.ndim != frame_ndim:
        raise ValueError(f"depth of shape {tuple(t.shape)} does not match the RGB frames")
    if not t.dtype.is_floating_point:  # integers are the stored millimetres (uint16)
        return t.to(torch.float32) / MM_PER_M
    t = t.to(torch.float32)
    return t / MM_PER_M if unit == "mm" else t


def rgbd(rgb, depth, depth_unit: str = "mm", depth_max: float = 10.0) -> torch.Tensor:
    """(..., 4, H, W) float32 in [0, 1]: RGB over 255 (or as given when float), depth in metres
    over ``depth_max``. Integer depth is millimetres; float depth is in ``depth_unit``."""
    if depth_unit not in DEPTH_UNITS:
        raise ValueError(f"depth unit must be one of {DEPTH_UNITS}, got {depth_unit!r}")
    colour = _rgb(rgb)
    metres = _depth_m(depth, depth_unit, colour.ndim - 1)
    if metres.shape != colour.shape[:-3] + colour.shape[-2:]:
        raise ValueError(
            f"RGB {tuple(colour.shape)} and depth {tuple(metres.shape)} are not the same frames")
    scaled = (metres / depth_max).clamp_(0.0, 1.0)
    return torch.cat([colour, scaled.unsqueeze(-3)], dim=-3)
