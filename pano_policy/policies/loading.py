"""Loading a trained model folder as what it is meant to be, with the checks a user's folder
needs: its type (an autoencoder, a policy or a goal checker — not another, not an unknown
one) and, for the two that embed frames, the autoencoder they were trained on."""

from __future__ import annotations

import json
from pathlib import Path

from pano_dataset.errors import PanoError
from pano_dataset.hashing import files_sha256

KINDS = {"pano_autoencoder": "an autoencoder", "pano_nav": "a navigation policy",
         "pano_goal_checker": "a goal checker"}
"""Every model type pano trains, and what a user calls it."""


def model_sha256(folder: Path) -> str:
    """A model's identity: the hash of its config and weights."""
    return files_sha256([folder / "config.json", folder / "model.safetensors"], folder)[0]


def model_type(folder: Path) -> str:
    """The ``type`` in a model folder's config.json; a clear error for anything else."""
    path = Path(folder) / "config.json"
    try:
        kind = json.loads(path.read_text()).get("type")
    except (OSError, ValueError, AttributeError) as exc:
        raise PanoError(f"{path}: not a model folder's config ({exc})") from exc
    if kind not in KINDS:
        raise PanoError(f"{folder}: a model of unknown type {kind!r} (pano trains "
                        f"{', '.join(KINDS)})")
    return kind


def load_model(folder: Path, expected: str, autoencoder_sha256: str | None = None):
    """The model in ``folder``, which must be of type ``expected`` and, where
    ``autoencoder_sha256`` is given, trained on that autoencoder; on the CPU, in eval mode."""
    import pano_policy.policies  # noqa: F401  (registers the types)

    folder = Path(folder)
    kind = model_type(folder)
    if kind != expected:
        raise PanoError(f"{folder}: a {kind} model ({KINDS[kind]}), not {KINDS[expected]}")
    if kind == "pano_goal_checker":
        from lerobot.rewards.factory import get_reward_model_class as get_class
    else:
        from lerobot.policies.factory import get_policy_class as get_class
    if not (folder / "model.safetensors").is_file():
        raise PanoError(f"{folder}: no model.safetensors")
    model = get_class(kind).from_pretrained(folder)
    trained_on = getattr(model.config, "autoencoder_sha256", None)
    if autoencoder_sha256 is not None and trained_on != autoencoder_sha256:
        raise PanoError(f"{folder}: trained on the autoencoder {str(trained_on)[:12]}, not on "
                        f"{autoencoder_sha256[:12]}: the embeddings would not match")
    model.config.device = "cpu"
    return model.to("cpu").eval()
