"""The goal checker: is the current view at the goal shown by the panorama?"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812
from lerobot.rewards.pretrained import PreTrainedRewardModel
from torch import nn

from pano_dataset.format.features import REWARD
from pano_policy.policies.embedding import FrozenEncoderModel
from pano_policy.policies.frames import DEPTH, EMBEDDINGS, GOAL_DEPTH, GOAL_RGB, GOAL_VIEWS, RGB
from pano_policy.policies.pano_goal_checker.configuration_pano_goal_checker import (
    PanoGoalCheckerConfig,
)


class PanoGoalCheckerRewardModel(FrozenEncoderModel, PreTrainedRewardModel):
    """Dual branch: goal views (8, D) -> Conv1d (kernel = stride = 4) -> D/4, concatenated with
    the current embedding (D) -> BatchNorm -> MLP with ``hidden_dim`` units -> 2 logits; the
    reward is P(at the goal). Trained on the goal pairs' ``next.reward`` with cross-entropy.
    The BatchNorm on the fused vector is pano's: it puts the two branches on one scale."""

    config_class = PanoGoalCheckerConfig
    name = "pano_goal_checker"

    def __init__(self, config: PanoGoalCheckerConfig, **kwargs):
        super().__init__(config)
        self.config = config
        d = config.encoder.embedding_dim
        self.init_encoder(config, kwargs.get("dataset_meta"))
        c = config.goal_channels
        self.goal_branch = nn.Sequential(
            nn.Conv1d(GOAL_VIEWS, c, 4, stride=4), nn.BatchNorm1d(c), nn.ReLU(inplace=True),
            nn.Conv1d(c, 1, 1), nn.Flatten(1))
        fused = d + d // 4
        self.mlp = nn.Sequential(
            nn.BatchNorm1d(fused), nn.Dropout(config.dropout), nn.Linear(fused, config.hidden_dim),
            nn.ReLU(inplace=True), nn.Linear(config.hidden_dim, 2))

    def get_optim_params(self):
        return [p for n, p in self.named_parameters() if not n.startswith("encoder.")]

    def embeddings(self, batch: dict) -> torch.Tensor:
        """(B, 1 + 8, D): the current frame's embedding, then the goal views'."""
        if EMBEDDINGS in batch:
            return batch[EMBEDDINGS].float()
        current = self.encoder.embed(batch[RGB], batch[DEPTH])
        goal = self.encoder.embed(batch[GOAL_RGB], batch[GOAL_DEPTH])
        return torch.cat([current[:, None], goal], dim=1)

    def logits(self, emb: torch.Tensor) -> torch.Tensor:
        emb = emb.to(next(self.mlp.parameters()).dtype)
        return self.mlp(torch.cat([emb[:, 0], self.goal_branch(emb[:, 1:])], dim=1))

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict]:
        labels = batch[REWARD].reshape(-1).round().long()
        logits = self.logits(self.embeddings(batch))
        loss = F.cross_entropy(logits, labels)
        accuracy = (logits.argmax(-1) == labels).float().mean().item()
        return loss, {"accuracy": accuracy}

    @torch.no_grad()
    def compute_reward(self, batch: dict) -> torch.Tensor:
        """(B,) P(at the goal) for each current view and goal panorama of the batch."""
        return self.logits(self.embeddings(batch)).softmax(-1)[:, 1]
