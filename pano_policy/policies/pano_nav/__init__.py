"""``pano_nav``: the navigation policy over frame and goal-panorama embeddings."""

from pano_policy.policies.pano_nav.configuration_pano_nav import VARIANTS, PanoNavConfig

__all__ = ["VARIANTS", "PanoNavConfig"]
