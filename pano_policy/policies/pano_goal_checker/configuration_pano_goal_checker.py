"""Configuration of the goal checker (the paper's "Goal Checking Model"), a LeRobot reward
model like lerobot's own success classifier (``lerobot/rewards/classifier``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.rewards import RewardModelConfig
from lerobot.configs.types import NormalizationMode
from lerobot.optim.optimizers import AdamConfig

from pano_policy.policies.encoder import EncoderConfig

GOAL_VIEWS = 8


@RewardModelConfig.register_subclass("pano_goal_checker")
@dataclass
class PanoGoalCheckerConfig(RewardModelConfig):
    """The current view's embedding and a 1-D convolution over the 8 goal views' embeddings,
    fused, then an MLP -> P(at the goal)."""

    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    """The autoencoder's encoder shape: the checker embeds frames with a copy of it."""
    goal_channels: int = 8
    """Channels of the goal branch's first Conv1d (over the 8 views as input channels, kernel
    and stride 4 along the embedding): the branch gives D/4 numbers (1024 at D = 4096)."""
    hidden_dim: int = 512
    """Hidden units of the MLP over the fused vector (the paper's 512)."""
    dropout: float = 0.0
    """Dropout on the fused vector (0: none, as in the paper)."""
    threshold: float = 0.5
    """P(at goal) above which a pair counts as "at the goal" in the reported accuracy."""
    learning_rate: float = 1e-3
    """Adam's step size (the paper's 0.001)."""
    autoencoder_sha256: str | None = None
    """Hash of the autoencoder folder the encoder and the training embeddings came from."""
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {"VISUAL": NormalizationMode.IDENTITY,
                                 "STATE": NormalizationMode.IDENTITY,
                                 "REWARD": NormalizationMode.IDENTITY})
    """IDENTITY: frames are scaled by fixed ranges inside the model."""
    device: str | None = None
    """Where it runs; None picks a GPU where there is one."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.encoder.check()
        if self.encoder.embedding_dim % 4:
            raise ValueError(f"pano_goal_checker: the embedding ({self.encoder.embedding_dim}) "
                             "must be divisible by 4 for the goal branch")

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.learning_rate, weight_decay=0.0)
