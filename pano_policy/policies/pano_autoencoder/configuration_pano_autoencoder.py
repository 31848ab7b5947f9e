"""Configuration of the RGBD autoencoder (the paper's "Autoencoder Model")."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode
from lerobot.optim.optimizers import AdamConfig

from pano_policy.policies.encoder import EncoderConfig
from pano_policy.policies.frames import DEPTH, RGB


@PreTrainedConfig.register_subclass("pano_autoencoder")
@dataclass
class PanoAutoencoderConfig(PreTrainedConfig):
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

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.learning_rate, weight_decay=0.0)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        visual = {k for k, f in self.input_features.items() if f.type is FeatureType.VISUAL}
        missing = [k for k in (RGB, DEPTH) if k not in visual]
        if missing:
            raise ValueError(f"pano_autoencoder needs the image features {missing}")
        side = self.input_features[RGB].shape[-1]
        if side != self.encoder.resolution:
            raise ValueError(f"pano_autoencoder: the images are {side}² but "
                             f"--policy.encoder.resolution is {self.encoder.resolution}")
