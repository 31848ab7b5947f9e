"""Evaluation: episode files, the ``pano/ImageNav-v0`` Gymnasium environment, the agent
registry, the measures and the harness behind ``pano-policy eval``. Importing it registers the
environment with Gymnasium."""

from pano_policy.evaluation.env import ENV_ID, ImageNavEnv, register

register()

__all__ = ["ENV_ID", "ImageNavEnv", "register"]
