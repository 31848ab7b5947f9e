"""The RGBD encoder every model shares: its shape (``EncoderConfig``) and the network.

The paper's encoder is 6 stride-2 convolutions, each followed by BatchNorm and ReLU, taking a
256×256×4 RGBD image to a 4096-d latent (64× fewer numbers). Keeping that compression at any
resolution fixes the last layer's channels: with ``L`` halvings the latent is
``C × (R / 2^L)²`` for ``C = 4^(L+1) / compression`` — 256 × 4 × 4 at 256² (the paper's),
256 × 1 × 1 at 64² (``default``), 64 × 1 × 1 at 32² with 5 layers (``tiny``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from pano_policy.policies.frames import rgbd
from pano_policy.policies.layers import Conv2d

CHANNELS = 4  # RGB + depth


@dataclass
class EncoderConfig:
    """The encoder's shape and input scaling; the policy and goal checker carry a copy of the
    autoencoder's, so that they encode frames exactly as it was trained."""

    resolution: int = 64
    """Side of the square input images, in pixels (the datasets' ``--resolution``)."""
    num_layers: int = 6
    """Stride-2 conv layers (the paper's 6); the resolution must be divisible by 2^num_layers."""
    compression: int = 64
    """Input numbers per latent number: 64 in the paper (256²×4 -> 4096)."""
    base_width: int = 32
    """Channels of the first conv layer; each next layer doubles them, up to ``max_width``."""
    max_width: int = 512
    """Most channels of a hidden conv layer."""
    kernel_size: int = 4
    """Conv kernel (stride 2, padding (k-2)/2: an exact halving)."""
    depth_max: float = 10.0
    """Metres that map to 1.0: the robot's depth range (``RobotConfig.depth_max``)."""
    depth_unit: str = "mm"
    """Unit of float depth inputs (``lerobot-train``'s ``--dataset.depth_output_unit``);
    integer depth is always millimetres."""

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        """Refuse a shape the layers cannot take, naming the field to change."""
        if self.num_layers < 1 or self.resolution < 1:
            raise ValueError("encoder: resolution and num_layers must be positive")
        if self.resolution % (2**self.num_layers):
            raise ValueError(
                f"encoder: resolution {self.resolution} cannot take {self.num_layers} stride-2 "
                f"layers (needs a multiple of {2**self.num_layers}); use fewer layers")
        if self.kernel_size % 2 or self.kernel_size < 2:
            raise ValueError(f"encoder: kernel_size must be even, got {self.kernel_size}")
        numbers = 4 ** (self.num_layers + 1)
        if self.compression < 1 or numbers % self.compression:
            raise ValueError(
                f"encoder: compression {self.compression} does not divide the {numbers} numbers "
                f"per output cell of {self.num_layers} layers")
        if self.depth_unit not in ("m", "mm"):
            raise ValueError(f"encoder: depth_unit must be 'm' or 'mm', got {self.depth_unit!r}")

    @property
    def widths(self) -> list[int]:
        """Output channels of each conv layer, the last one the latent's."""
        hidden = [min(self.base_width * 2**i, self.max_width) for i in range(self.num_layers - 1)]
        return [*hidden, self.latent_channels]

    @property
    def latent_channels(self) -> int:
        return 4 ** (self.num_layers + 1) // self.compression

    @property
    def latent_side(self) -> int:
        return self.resolution // 2**self.num_layers

    @property
    def embedding_dim(self) -> int:
        """D: the length of one frame's embedding."""
        return self.latent_channels * self.latent_side**2


def conv_block(cin: int, cout: int, k: int) -> nn.Sequential:
    return nn.Sequential(Conv2d(cin, cout, k, stride=2, padding=(k - 2) // 2, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class Encoder(nn.Module):
    """RGBD frames -> embeddings (B, D): ``num_layers`` × conv (stride 2) + BatchNorm + ReLU."""

    def __init__(self, config: EncoderConfig):
        super().__init__()
        self.config = config
        widths = [CHANNELS, *config.widths]
        self.layers = nn.Sequential(*(conv_block(a, b, config.kernel_size)
                                      for a, b in zip(widths, widths[1:], strict=False)))

    def latent(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 4, R, R) scaled frames -> (B, C, r, r) latent maps."""
        return self.layers(x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.latent(x).flatten(1)

    def frames(self, rgb, depth) -> torch.Tensor:
        """Scaled input from raw frames in any of the accepted layouts (see ``frames.rgbd``)."""
        x = rgbd(rgb, depth, self.config.depth_unit, self.config.depth_max)
        side = self.config.resolution
        if x.shape[-2:] != (side, side):
            raise ValueError(
                f"frames are {tuple(x.shape[-2:])} pixels; this encoder takes {side}×{side}")
        return x

    def embed(self, rgb, depth) -> torch.Tensor:
        """Raw frames with any leading dims (..., H, W[, C]) -> embeddings (..., D)."""
        x = self.frames(rgb, depth)
        lead = x.shape[:-3]
        param = next(self.parameters())
        out = self(x.reshape(-1, *x.shape[-3:]).to(param.device, param.dtype))
        return out.reshape(*lead, out.shape[-1])
