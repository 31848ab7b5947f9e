"""What the policy and the goal checker share: a frozen copy of the autoencoder's encoder,
started from a trained autoencoder folder, and the loader's depth unit."""

from __future__ import annotations

import json
import logging
from dataclasses import asdict
from pathlib import Path

import numpy as np
from torch import nn

from pano_policy.policies.encoder import Encoder, EncoderConfig
from pano_policy.policies.frames import DEPTH
from pano_policy.policies.loading import model_sha256

AUTOENCODER = "pano_autoencoder"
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

    folder = Path(folder)
    files = [folder / "config.json", folder / "model.safetensors"]
    config = json.loads(files[0].read_text())
    if config.get("type") != AUTOENCODER:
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
    return state, model_sha256(folder)


class FrozenEncoderModel(nn.Module):
    """Mixin of ``pano_nav`` and ``pano_goal_checker``: ``self.encoder`` is the autoencoder's
    encoder, frozen and in eval mode; made with a dataset (``lerobot-train``) it records the
    dataset's root and the loader's depth unit in the config."""

    def init_encoder(self, config, dataset_meta) -> None:
        self.encoder = Encoder(config.encoder)
        self.encoder.requires_grad_(False)
        self.record_dataset(dataset_meta)
        self.load_autoencoder()

    def train(self, mode: bool = True):
        """The encoder stays in eval mode: it is the trained autoencoder's, frozen."""
        super().train(mode)
        self.encoder.eval()
        return self

    def record_dataset(self, dataset_meta) -> None:
        """Note the training dataset's root in the config (``dataset_root``): the processors,
        made after the model by ``lerobot-train``, read the goal views through it; and read
        float depth in the unit its loader gives (``adopt_loader_depth_unit``)."""
        if dataset_meta is not None and getattr(dataset_meta, "root", None) is not None:
            self.config.dataset_root = str(dataset_meta.root)
        adopt_loader_depth_unit(self.config.encoder, dataset_meta)

    def load_autoencoder(self) -> None:
        """Start the frozen encoder from ``config.autoencoder_path`` (its ``encoder.*``
        weights) and record that folder's hash; nothing to do without a path, or once a hash
        is recorded (a saved model's own weights hold its encoder)."""
        if self.config.autoencoder_path is None or self.config.autoencoder_sha256 is not None:
            return
        state, sha = encoder_weights(self.config.autoencoder_path, self.config.encoder)
        self.encoder.load_state_dict(state)
        self.config.autoencoder_sha256 = sha
