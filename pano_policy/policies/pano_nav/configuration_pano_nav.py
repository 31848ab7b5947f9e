"""Configuration of the navigation policy (the paper's "Policy Model") and its ablations."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import NormalizationMode

from pano_policy.policies.configs import RGBDConfig
from pano_policy.policies.encoder import EncoderConfig

HEADS = ("mlp", "conv", "lstm")

VARIANTS: dict[str, dict] = {
    "5h8g": {},  # the paper's final model: 4 past frames + the current one, 8 goal views, MLP
    "1h1g": {"history": 1, "goal_views": 1},
    "5h1g": {"history": 5, "goal_views": 1},
    "5h8g2s": {"history_stride": 3},  # "training every third image": frames t, t-3, ..., t-12
    "5h8g-conv": {"head": "conv"},
    "15h8g-conv": {"history": 15, "head": "conv"},
    "25h8g-conv": {"history": 25, "head": "conv"},
    "15h8g-lstm": {"history": 15, "head": "lstm"},
    "5h8g-done": {"predict_done": True},  # no separate goal checker: a 4th output, stop
}
"""The paper's ablations (Table "ablation_study") by name: the fields each one changes."""
DEFAULT_VARIANT = "5h8g"


@PreTrainedConfig.register_subclass("pano_nav")
@dataclass
class PanoNavConfig(RGBDConfig, PreTrainedConfig):
    """Embeddings of the last frames and of the goal panorama -> forward / left / right."""

    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    """The autoencoder's encoder shape: the policy embeds frames with a copy of it."""
    variant: str = DEFAULT_VARIANT
    """Name of the ablation this config is (``VARIANTS``): it names the model folder."""
    history: int = 5
    """Frames the policy sees: the current one and ``history - 1`` before it. At an episode's
    start the missing past repeats the first frame (as lerobot's loader pads)."""
    history_stride: int = 1
    """Actions between two history frames (3 = the paper's "2S": every third frame)."""
    goal_views: int = 8
    """Goal views used: 8 (the panorama) or 1 (view 0 only: the "1G" ablations)."""
    head: str = "mlp"
    """How the embeddings are combined: ``mlp`` (flatten, the paper's), ``conv`` (1-D
    convolutions along the frames first) or ``lstm`` (an LSTM over the history frames)."""
    hidden_dims: list[int] = field(default_factory=lambda: [512, 128, 16])
    """Widths of the fully-connected layers (each FC + BatchNorm + ReLU); the paper's last is
    16, before the output layer. The paper does not give the others: see docs/models.md."""
    dropout: float = 0.0
    """Dropout before each fully-connected layer (0: none, as in the paper)."""
    conv_channels: list[int] = field(default_factory=lambda: [128, 64])
    """``conv`` head: channels of its Conv1d layers along the frame axis (kernel 3)."""
    lstm_hidden: int = 512
    """``lstm`` head: hidden units of the LSTM over the history embeddings."""
    predict_done: bool = False
    """A 4th output, ``stop``, trained on the trajectories' last frames (the paper's "policy
    done" ablation: no separate goal checker)."""
    learning_rate: float = 1e-3
    """Adam's step size (the paper's 0.001)."""
    autoencoder_sha256: str | None = None
    """Hash of the autoencoder folder the encoder and the training embeddings came from."""
    autoencoder_path: str | None = None
    """A trained ``pano_autoencoder`` folder (``config.json`` + ``model.safetensors``) whose
    ``encoder.*`` weights the policy's frozen encoder starts from (``lerobot-train
    --policy.autoencoder_path=DIR``); its hash goes to ``autoencoder_sha256``. Loaded when the
    model is made and no hash is recorded yet: a saved policy already holds its encoder, so
    reloading it never reads this folder. None: the encoder keeps its initial weights."""
    dataset_root: str | None = None
    """The training dataset's root, recorded by the policy from the ``dataset_meta`` it is made
    with (``lerobot-train`` makes it before the processors, which read the goal views through
    it: ``goal_views``); not needed at run time."""
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {"VISUAL": NormalizationMode.IDENTITY,
                                 "STATE": NormalizationMode.IDENTITY,
                                 "ACTION": NormalizationMode.IDENTITY})
    """IDENTITY: frames are scaled by fixed ranges inside the model; the action is one-hot."""
    push_to_hub: bool = False
    """Models are released on purpose (docs/models.md), never pushed as a side effect."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.encoder.check()
        if self.head not in HEADS:
            raise ValueError(f"pano_nav: unknown head {self.head!r}; choose one of {HEADS}")
        if self.history < 1 or self.history_stride < 1:
            raise ValueError("pano_nav: history and history_stride must be at least 1")
        if self.goal_views not in (1, 8):
            raise ValueError(f"pano_nav: goal_views must be 1 or 8, got {self.goal_views}")
        if not self.hidden_dims:
            raise ValueError("pano_nav: hidden_dims needs at least one layer")

    @classmethod
    def for_variant(cls, name: str, **fields) -> PanoNavConfig:
        """The config of one of the paper's ablations (``VARIANTS``), with ``fields`` on top."""
        if name not in VARIANTS:
            raise ValueError(
                f"unknown pano_nav variant {name!r}; choose one of {', '.join(VARIANTS)}")
        return cls(**{**VARIANTS[name], **fields, "variant": name})

    @property
    def outputs(self) -> int:
        """Logits: forward, left, right (the dataset's action order), and stop if predicted."""
        return 4 if self.predict_done else 3

    @property
    def offsets(self) -> list[int]:
        """Frame offsets of the history, oldest first, ending at 0 (the current frame)."""
        return [-k * self.history_stride for k in reversed(range(self.history))]

    @property
    def observation_delta_indices(self) -> list[int]:
        return self.offsets
