"""Configuration of the goal checker (the paper's "Goal Checking Model"), a LeRobot reward
model like lerobot's own success classifier (``lerobot/rewards/classifier``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.rewards import RewardModelConfig
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
from lerobot.optim.optimizers import AdamConfig

from pano_policy.policies.encoder import EncoderConfig
from pano_policy.policies.frames import DEPTH, RGB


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
    autoencoder_path: str | None = None
    """A trained ``pano_autoencoder`` folder (``config.json`` + ``model.safetensors``) whose
    ``encoder.*`` weights the checker's frozen encoder starts from (``lerobot-train
    --reward_model.autoencoder_path=DIR``); its hash goes to ``autoencoder_sha256``. Loaded
    when the model is made and no hash is recorded yet: a saved checker already holds its
    encoder, so reloading it never reads this folder. None: the encoder keeps its initial
    weights."""
    dataset_root: str | None = None
    """The training dataset's root, recorded by the checker from the ``dataset_meta`` it is
    made with (``lerobot-train`` makes it before the processors, and lerobot 0.6 hands a reward
    model's processor factory no dataset: the goal views are read through this, see
    ``goal_views``); not needed at run time."""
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
        if not self.input_features:  # lerobot's make_reward_model does not fill them
            self.input_features = self.default_input_features()
        if self.encoder.embedding_dim % 4:
            raise ValueError(f"pano_goal_checker: the embedding ({self.encoder.embedding_dim}) "
                             "must be divisible by 4 for the goal branch")

    def default_input_features(self) -> dict[str, PolicyFeature]:
        """The current view's RGB camera and depth map at the encoder's resolution: what the
        goal pairs hold and the checker reads (the goal views are added by ``goal_views``)."""
        side = self.encoder.resolution
        return {RGB: PolicyFeature(FeatureType.VISUAL, (3, side, side)),
                DEPTH: PolicyFeature(FeatureType.VISUAL, (1, side, side))}

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.learning_rate, weight_decay=0.0)
