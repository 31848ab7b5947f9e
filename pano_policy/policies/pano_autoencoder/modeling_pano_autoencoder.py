"""The RGBD autoencoder: the encoder every other model uses, and the decoder that trains it."""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import nn

from pano_policy.policies.embedding import adopt_loader_depth_unit
from pano_policy.policies.encoder import CHANNELS, Encoder
from pano_policy.policies.frames import DEPTH, RGB
from pano_policy.policies.layers import ConvTranspose2d
from pano_policy.policies.pano_autoencoder.configuration_pano_autoencoder import (
    PanoAutoencoderConfig,
)


def deconv_block(cin: int, cout: int, k: int, last: bool) -> nn.Sequential:
    """BatchNorm, then a stride-2 transposed conv; ReLU between layers, a sigmoid at the end
    (the targets are in [0, 1])."""
    return nn.Sequential(
        nn.BatchNorm2d(cin),
        ConvTranspose2d(cin, cout, k, stride=2, padding=(k - 2) // 2),
        nn.Sigmoid() if last else nn.ReLU(inplace=True))


class Decoder(nn.Module):
    """(B, C, r, r) latent maps -> (B, 4, R, R) frames: the encoder's widths in reverse."""

    def __init__(self, encoder: Encoder):
        super().__init__()
        cfg = encoder.config
        widths = [*reversed(cfg.widths), CHANNELS]
        n = len(widths) - 1
        self.layers = nn.Sequential(*(deconv_block(widths[i], widths[i + 1], cfg.kernel_size,
                                                   i == n - 1) for i in range(n)))

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        return self.layers(latent)


class PanoAutoencoderPolicy(PreTrainedPolicy):
    """Trained like a LeRobot policy (``forward`` gives the loss); it does not act: it encodes.
    ``encode`` gives the embeddings the policy and the goal checker are trained on."""

    config_class = PanoAutoencoderConfig
    name = "pano_autoencoder"

    def __init__(self, config: PanoAutoencoderConfig, **kwargs):
        super().__init__(config)
        self.config = config
        adopt_loader_depth_unit(config.encoder, kwargs.get("dataset_meta"))
        self.encoder = Encoder(config.encoder)
        self.decoder = Decoder(self.encoder)

    def get_optim_params(self) -> dict:
        return self.parameters()

    def reset(self) -> None:
        """Nothing to clear: the autoencoder keeps no state between frames."""

    def inputs(self, batch: dict) -> torch.Tensor:
        """The scaled (B, 4, R, R) frames of a batch holding RGB and depth images."""
        x = self.encoder.frames(batch[RGB], batch[DEPTH])
        param = next(self.parameters())
        return x.reshape(-1, *x.shape[-3:]).to(param.device, param.dtype)

    def reconstruct(self, x: torch.Tensor) -> torch.Tensor:
        return self.decoder(self.encoder.latent(x))

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict]:
        x = self.inputs(batch)
        loss = F.mse_loss(self.reconstruct(x), x)
        return loss, {"mse": loss.item()}

    @torch.no_grad()
    def encode(self, batch: dict) -> torch.Tensor:
        """(B, D) embeddings of a batch's frames."""
        return self.encoder(self.inputs(batch))

    def predict_action_chunk(self, batch: dict, **kwargs) -> torch.Tensor:
        raise NotImplementedError("pano_autoencoder encodes frames and has no actions: use "
                                  "encode(), or the pano_nav policy that embeds this encoder")

    def select_action(self, batch: dict, **kwargs) -> torch.Tensor:
        return self.predict_action_chunk(batch)
