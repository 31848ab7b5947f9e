"""``pano_autoencoder``: the RGBD autoencoder whose encoder embeds every frame."""

from pano_policy.policies.pano_autoencoder.configuration_pano_autoencoder import (
    PanoAutoencoderConfig,
)

__all__ = ["PanoAutoencoderConfig"]
