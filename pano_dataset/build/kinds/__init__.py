"""The dataset kinds, one module each, in one registry (``KINDS``, registration order = build
order). A new kind: a module with a ``DatasetKind`` subclass decorated with
``@register_kind``, imported here (or anywhere before the build)."""

from . import panoramas, trajectories, autoencoder, goal_pairs  # noqa: F401,I001 - registers them, in this order
from .base import (
    KINDS,
    DatasetKind,
    KindEstimate,
    config_content,
    config_sha256,
    get_kind,
    kinds_for,
    register_kind,
    run_shard,
)

__all__ = ["KINDS", "DatasetKind", "KindEstimate", "config_content", "config_sha256",
           "get_kind", "kinds_for", "register_kind", "run_shard"]
