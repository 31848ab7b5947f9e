"""Convolutions computed as one matrix product where their shapes make them one.

torch's CPU convolutions are slow on the tiny maps these models have: at 64² the encoder's
last layer takes a 512 × 2 × 2 map to 256 × 1 × 1 and the decoder's first takes it back, and
on one 2-core VM the backward passes of those two cost 30 % of an autoencoder training step
(batch 64); there, as matrix products, an epoch of the default house1 autoencoder training took
132 s against 174 s with torch's layers. On another VM (AMD EPYC, AVX-512) the two ways ran
alike (docs/benchmarks.md). Each class below is its torch parent, with the same parameters
and state-dict keys, so trained models load either way; it takes the product only where it
gives the parent's result (up to float rounding), and the parent's own code elsewhere.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn


def _plain(layer: nn.modules.conv._ConvNd) -> bool:
    """No groups, dilation or padding other than zeros: what the products below assume."""
    return (layer.groups == 1 and all(d == 1 for d in layer.dilation)
            and layer.padding_mode == "zeros" and not isinstance(layer.padding, str))


class Conv2d(nn.Conv2d):
    """``nn.Conv2d``; where the kernel exactly covers the padded input (a 1 × 1 output), a
    linear map of the input over the kernel taps that meet it."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        (h, w), (ph, pw), (kh, kw) = x.shape[-2:], self.padding, self.kernel_size
        if not (_plain(self) and h + 2 * ph == kh and w + 2 * pw == kw):
            return super().forward(x)
        taps = self.weight[:, :, ph:ph + h, pw:pw + w].reshape(self.out_channels, -1)
        return F.linear(x.flatten(-3), taps, self.bias)[..., None, None]


class ConvTranspose2d(nn.ConvTranspose2d):
    """``nn.ConvTranspose2d``; on a 1 × 1 input, a linear map to the output's
    (k - 2p) × (k - 2p) pixels, each from the kernel tap it meets."""

    def forward(self, x: torch.Tensor, output_size: list[int] | None = None) -> torch.Tensor:
        if not (_plain(self) and output_size is None and x.shape[-2:] == (1, 1)
                and not any(self.output_padding)):
            return super().forward(x, output_size)
        (ph, pw), (kh, kw) = self.padding, self.kernel_size
        oh, ow = kh - 2 * ph, kw - 2 * pw
        taps = self.weight[:, :, ph:ph + oh, pw:pw + ow].reshape(self.in_channels, -1)
        out = (x.flatten(-3) @ taps).unflatten(-1, (self.out_channels, oh, ow))
        return out if self.bias is None else out + self.bias[:, None, None]
