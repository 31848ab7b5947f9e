"""The RGBD autoencoder: the encoder every other model uses, and the decoder that trains it."""

from __future__ import annotations

import json
import logging
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import nn

from pano_policy.policies.encoder import CHANNELS, Encoder, EncoderConfig
from pano_policy.policies.frames import DEPTH, RGB
from pano_policy.policies.pano_autoencoder.configuration_pano_autoencoder import (
    PanoAutoencoderConfig,
)


def deconv_block(cin: int, cout: int, k: int, last: bool) -> nn.Sequential:
    """BatchNorm, then a stride-2 transposed conv; ReLU between layers, a sigmoid at the end
    (the targets are in [0, 1])."""
    return nn.Sequential(
        nn.BatchNorm2d(cin),
        nn.ConvTranspose2d(cin, cout, k, stride=2, padding=(k - 2) // 2),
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


ENCODER_PREFIX = "encoder."
MM_ABOVE = 100.0  # a depth map whose largest value is above this is in mm (the robot sees 10 m)


def loader_depth_unit(dataset_meta) -> str | None:
    """The unit lerobot's loader gives a dataset's float depth in (its
    ``--dataset.depth_output_unit``: **mm** by default in lerobot 0.6.1), told from the depth
    stats, which the loader rescales to that unit in place; None without depth stats."""
    stats = (getattr(dataset_meta, "stats", None) or {}).get(DEPTH) or {}
    if "max" not in stats:
        return None
    return "mm" if float(np.max(np.asarray(stats["max"], dtype=np.float64))) > MM_ABOVE else "m"


def adopt_loader_depth_unit(encoder: EncoderConfig, dataset_meta) -> None:
    """Make ``encoder.depth_unit`` (the unit of float depth inputs) the one the loader of
    ``dataset_meta`` gives, so that ``lerobot-train`` reads depth right whatever
    ``--dataset.depth_output_unit`` is; a config made without a dataset keeps its own."""
    unit = loader_depth_unit(dataset_meta)
    if unit is not None and unit != encoder.depth_unit:
        logging.info("encoder.depth_unit: %s -> %s (the loader's depth_output_unit)",
                     encoder.depth_unit, unit)
        encoder.depth_unit = unit


def encoder_weights(folder: str | Path, expected: EncoderConfig) -> tuple[dict, str]:
    """The encoder's weights (``encoder.*`` of ``model.safetensors``, prefix removed) of a
    saved autoencoder folder, and the folder's hash (of its ``config.json`` and
    ``model.safetensors``, as pano's trainer records it); ``ValueError`` when its encoder is
    not shaped and scaled as ``expected`` (``depth_unit``, the loader's unit, may differ)."""
    from safetensors.torch import load_file

    from pano_dataset.hashing import files_sha256

    folder = Path(folder)
    files = [folder / "config.json", folder / "model.safetensors"]
    config = json.loads(files[0].read_text())
    if config.get("type") != PanoAutoencoderPolicy.name:
        raise ValueError(f"{folder}: a {config.get('type')!r} model, not a pano_autoencoder")
    saved, wanted = config.get("encoder", {}), asdict(expected)
    differ = [k for k, v in wanted.items() if k != "depth_unit" and saved.get(k, v) != v]
    if differ:
        raise ValueError(f"{folder}: its encoder has {', '.join(f'{k}={saved[k]}' for k in differ)}"
                         f"; this model's has {', '.join(f'{k}={wanted[k]}' for k in differ)}")
    state = {k.removeprefix(ENCODER_PREFIX): v for k, v in load_file(files[1]).items()
             if k.startswith(ENCODER_PREFIX)}
    if not state:
        raise ValueError(f"{folder}/model.safetensors holds no {ENCODER_PREFIX}* weights")
    return state, files_sha256(files, folder)[0]
