"""What the configs of ``pano_autoencoder`` and ``pano_nav`` share: the LeRobot hooks of a
model that reads the RGB camera and the depth map, trains with Adam at a fixed rate, and
predicts no action chunk."""

from __future__ import annotations

from lerobot.configs.types import FeatureType
from lerobot.optim.optimizers import AdamConfig

from pano_policy.policies.frames import DEPTH, RGB


class RGBDConfig:
    """Mixin before ``PreTrainedConfig``: needs ``encoder`` and ``learning_rate`` fields."""

    @property
    def observation_delta_indices(self) -> list[int] | None:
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
        """The dataset must have both images, at the encoder's resolution."""
        visual = {k for k, f in self.input_features.items() if f.type is FeatureType.VISUAL}
        missing = [k for k in (RGB, DEPTH) if k not in visual]
        if missing:
            raise ValueError(f"{self.type} needs the image features {missing}")
        side = self.input_features[RGB].shape[-1]
        if side != self.encoder.resolution:
            raise ValueError(f"{self.type}: the images are {side}² but "
                             f"--policy.encoder.resolution is {self.encoder.resolution}")
