"""The paper's navigator (policy + goal checker on one autoencoder) as an evaluation agent.
Importing registers it as ``--agent navigator``."""

from pano_policy.navigator.navigator import VARIANTS, Navigator, NavigatorConfig

__all__ = ["VARIANTS", "Navigator", "NavigatorConfig"]
