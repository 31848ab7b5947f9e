"""Feature extractors of the RL baselines (stable-baselines3 ``BaseFeaturesExtractor``s)."""

from __future__ import annotations

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from pano_policy.baselines.rl.observation import GOAL, RGBD, TARGET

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


def image_encoder(image: spaces.Box, hidden: int) -> nn.Sequential:
    """SimpleCNN and a linear layer to ``hidden`` features (ReLU) for channel-first ``image``s
    (as sb3 transposes them)."""
    cnn, flat = simple_cnn(image.shape[0], image.shape[1])
    return nn.Sequential(cnn, nn.Linear(flat, hidden), nn.ReLU())


class PointNavCNN(BaseFeaturesExtractor):
    """Habitat's PointNav baseline encoder: RGBD through SimpleCNN and a linear layer to
    ``hidden`` features (ReLU), concatenated with the goal vector."""

    def __init__(self, observation_space: spaces.Dict, hidden: int = 512) -> None:
        super().__init__(observation_space, hidden + observation_space[GOAL].shape[0])
        self.cnn = image_encoder(observation_space[RGBD], hidden)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.cat([self.cnn(observations[RGBD]), observations[GOAL]], dim=1)


class SiameseCNN(BaseFeaturesExtractor):
    """Zhu et al.'s target-driven network up to its heads: the observation and the target
    image through one encoder (``encoder``: the same weights for both, the siamese layers) to
    ``hidden`` features each, concatenated, a fused layer (``fusion``) and the scene-specific
    layer (``scene``: one scene here), ``hidden`` wide with ReLUs. sb3's linear actor and
    critic heads sit on ``scene``'s output."""

    def __init__(self, observation_space: spaces.Dict, hidden: int = 512) -> None:
        super().__init__(observation_space, hidden)
        self.encoder = image_encoder(observation_space[RGBD], hidden)
        self.fusion = nn.Sequential(nn.Linear(2 * hidden, hidden), nn.ReLU())
        self.scene = nn.Sequential(nn.Linear(hidden, hidden), nn.ReLU())

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        pair = [self.encoder(observations[RGBD]), self.encoder(observations[TARGET])]
        return self.scene(self.fusion(torch.cat(pair, dim=1)))


def leaky_mlp(width_in: int, widths: tuple[int, ...]) -> nn.Sequential:
    """Fully connected layers of ``widths``, each followed by DFP's leaky ReLU (slope 0.2)."""
    layers: list[nn.Module] = []
    for width in widths:
        layers += [nn.Linear(width_in, width), nn.LeakyReLU(0.2)]
        width_in = width
    return nn.Sequential(*layers)


class DFPNetwork(nn.Module):
    """Dosovitskiy and Koltun's DFP network: a perception module (RGBD through SimpleCNN and a
    linear layer to ``hidden``), a measurement module and a goal module (3 layers of
    ``module_width`` each), joined; an expectation stream and an action stream (``hidden``,
    then the predictions), the action stream normalised to zero mean over the actions.
    ``forward`` gives, per action, the predicted changes of the measurements at each offset
    (batch, actions, offsets × measurements)."""

    def __init__(self, size: int, inputs: int, actions: int, predictions: int,
                 hidden: int = 512, module_width: int = 128) -> None:
        super().__init__()
        self.actions, self.predictions = actions, predictions
        self.perception = image_encoder(spaces.Box(0, 255, (4, size, size)), hidden)
        widths = (module_width,) * 3
        self.measurement = leaky_mlp(inputs, widths)
        self.goal = leaky_mlp(predictions, widths)
        joint = hidden + 2 * module_width
        self.expectation = nn.Sequential(leaky_mlp(joint, (hidden,)),
                                         nn.Linear(hidden, predictions))
        self.action = nn.Sequential(leaky_mlp(joint, (hidden,)),
                                    nn.Linear(hidden, actions * predictions))

    def forward(self, image: torch.Tensor, measurement: torch.Tensor, goal: torch.Tensor
                ) -> torch.Tensor:
        """``image``: (B, H, W, 4) uint8; ``measurement``: (B, inputs); ``goal``: (B,
        predictions) or (predictions,)."""
        pixels = image.permute(0, 3, 1, 2).float() / 255.0
        goal = goal.expand(len(image), -1)
        joint = torch.cat([self.perception(pixels), self.measurement(measurement),
                           self.goal(goal)], dim=1)
        action = self.action(joint).view(-1, self.actions, self.predictions)
        return self.expectation(joint)[:, None] + action - action.mean(dim=1, keepdim=True)
