"""Feature extractors of the RL baselines (stable-baselines3 ``BaseFeaturesExtractor``s)."""

from __future__ import annotations

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from pano_policy.baselines.rl.observation import GOAL, RGBD

CONV_LAYERS = ((32, 8, 4), (64, 4, 2), (32, 3, 1))
"""Habitat's SimpleCNN: (channels, kernel, stride) of each convolution."""


def simple_cnn(channels: int, size: int) -> tuple[nn.Sequential, int]:
    """Habitat's SimpleCNN convolutions for (channels, size, size) inputs, and their flat output
    size. A layer whose kernel is larger than its input (the last one below 36² frames) is
    padded to keep a 1-pixel output — pano's addition, so the 32² tiny preset works."""
    layers: list[nn.Module] = []
    for out, kernel, stride in CONV_LAYERS:
        pad = max(0, (kernel - size + 1) // 2)
        layers += [nn.Conv2d(channels, out, kernel, stride, pad), nn.ReLU()]
        channels, size = out, (size + 2 * pad - kernel) // stride + 1
    return nn.Sequential(*layers, nn.Flatten()), channels * size * size


class PointNavCNN(BaseFeaturesExtractor):
    """Habitat's PointNav baseline encoder: RGBD through SimpleCNN and a linear layer to
    ``hidden`` features (ReLU), concatenated with the goal vector."""

    def __init__(self, observation_space: spaces.Dict, hidden: int = 512) -> None:
        image, goal = observation_space[RGBD], observation_space[GOAL]
        channels, size = image.shape[0], image.shape[1]  # channel-first after sb3's transpose
        cnn, flat = simple_cnn(channels, size)
        super().__init__(observation_space, hidden + goal.shape[0])
        self.cnn = nn.Sequential(cnn, nn.Linear(flat, hidden), nn.ReLU())

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.cat([self.cnn(observations[RGBD]), observations[GOAL]], dim=1)
