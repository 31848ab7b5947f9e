"""Configuration of the RGBD autoencoder (the paper's "Autoencoder Model")."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import NormalizationMode

from pano_policy.policies.configs import RGBDConfig
from pano_policy.policies.encoder import EncoderConfig


@PreTrainedConfig.register_subclass("pano_autoencoder")
@dataclass
class PanoAutoencoderConfig(RGBDConfig, PreTrainedConfig):
    """6 stride-2 conv layers (BatchNorm, ReLU) and 6 transposed-conv layers (BatchNorm before
    each), trained with Adam on the MSE of the RGBD reconstruction."""

    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    """Shape and input scaling of the encoder half (the decoder mirrors it)."""
    learning_rate: float = 1e-3
    """Adam's step size (the paper's 0.001)."""
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {"VISUAL": NormalizationMode.IDENTITY})
    """IDENTITY: frames are scaled by fixed ranges inside the model (``frames.rgbd``)."""
    push_to_hub: bool = False
    """Models are released on purpose (docs/models.md), never pushed as a side effect."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.encoder.check()
