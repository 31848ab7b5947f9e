"""The navigation policy: frame-history and goal-panorama embeddings -> the next action."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import torch
import torch.nn.functional as F  # noqa: N812
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import nn

from pano_dataset.format.features import ACTION
from pano_dataset.sim.actions import ACTION_NAMES
from pano_policy.policies.embedding import FrozenEncoderModel
from pano_policy.policies.frames import DEPTH, EMBEDDINGS, GOAL_DEPTH, GOAL_RGB, RGB
from pano_policy.policies.pano_nav.configuration_pano_nav import PanoNavConfig

STOP = ACTION_NAMES.index("stop")
HEADS: dict[str, Callable[[PanoNavConfig], nn.Module]] = {}


def register_head(name: str):
    """Make a head class available as ``PanoNavConfig.head = name``."""
    def add(cls):
        HEADS[name] = cls
        return cls
    return add


def fully_connected(width: int, dims: list[int], outputs: int, dropout: float) -> nn.Sequential:
    """FC + BatchNorm + ReLU per hidden width, then the output layer (the paper's 3 FC -> 16
    -> 3 logits)."""
    layers: list[nn.Module] = []
    for d in dims:
        if dropout:
            layers.append(nn.Dropout(dropout))
        layers += [nn.Linear(width, d), nn.BatchNorm1d(d), nn.ReLU(inplace=True)]
        width = d
    layers.append(nn.Linear(width, outputs))
    return nn.Sequential(*layers)


@register_head("mlp")
class MLPHead(nn.Module):
    """All embeddings flattened into one vector (13 × D for 5H+8G), then the FC layers."""

    def __init__(self, config: PanoNavConfig):
        super().__init__()
        frames = config.history + config.goal_views
        self.fc = fully_connected(frames * config.encoder.embedding_dim, config.hidden_dims,
                                  config.outputs, config.dropout)

    def forward(self, emb: torch.Tensor) -> torch.Tensor:
        return self.fc(emb.flatten(1))


@register_head("conv")
class ConvHead(nn.Module):
    """Conv1d along the frame axis (embedding dims as channels, kernel 3), then flatten and
    the FC layers: fewer weights per frame, so more frames fit."""

    def __init__(self, config: PanoNavConfig):
        super().__init__()
        frames = config.history + config.goal_views
        widths = [config.encoder.embedding_dim, *config.conv_channels]
        self.conv = nn.Sequential(*(layer for a, b in zip(widths, widths[1:], strict=False)
                                    for layer in (nn.Conv1d(a, b, 3, padding=1),
                                                  nn.BatchNorm1d(b), nn.ReLU(inplace=True))))
        self.fc = fully_connected(frames * widths[-1], config.hidden_dims, config.outputs,
                                  config.dropout)

    def forward(self, emb: torch.Tensor) -> torch.Tensor:
        return self.fc(self.conv(emb.transpose(1, 2)).flatten(1))


@register_head("lstm")
class LSTMHead(nn.Module):
    """An LSTM over the history embeddings; its last state and the flattened goal embeddings
    go through the FC layers."""

    def __init__(self, config: PanoNavConfig):
        super().__init__()
        self.history = config.history
        d = config.encoder.embedding_dim
        self.lstm = nn.LSTM(d, config.lstm_hidden, batch_first=True)
        self.fc = fully_connected(config.lstm_hidden + config.goal_views * d, config.hidden_dims,
                                  config.outputs, config.dropout)

    def forward(self, emb: torch.Tensor) -> torch.Tensor:
        _, (h, _) = self.lstm(emb[:, : self.history])
        return self.fc(torch.cat([h[-1], emb[:, self.history :].flatten(1)], dim=1))


class PanoNavPolicy(FrozenEncoderModel, PreTrainedPolicy):
    """The paper's policy model with its encoder inside: ``select_action`` takes raw frames
    (the current RGBD view and the 8 goal views) and keeps the frame history itself."""

    config_class = PanoNavConfig
    name = "pano_nav"

    def __init__(self, config: PanoNavConfig, **kwargs):
        super().__init__(config)
        self.config = config
        self.init_encoder(config, kwargs.get("dataset_meta"))
        self.head = HEADS[config.head](config)
        self.reset()

    def get_optim_params(self):
        return self.head.parameters()

    def reset(self) -> None:
        """Forget the frame history and the goal: call it at the start of every episode."""
        self._history: deque[torch.Tensor] = deque(maxlen=self.config.offsets[0] * -1 + 1)
        self._goal: torch.Tensor | None = None

    def goal_embeddings(self, batch: dict) -> torch.Tensor:
        """(B, goal_views, D) embeddings of the goal panorama's views (view 0 alone for 1G)."""
        emb = self.encoder.embed(batch[GOAL_RGB], batch[GOAL_DEPTH])
        return emb[:, : self.config.goal_views]

    def embeddings(self, batch: dict) -> torch.Tensor:
        """(B, history + goal_views, D): precomputed (``EMBEDDINGS``) or encoded from images
        (``RGB``/``DEPTH`` with a history axis, as lerobot-train's loader gives them)."""
        if EMBEDDINGS in batch:
            return batch[EMBEDDINGS].float()
        rgb, depth = batch[RGB], batch[DEPTH]
        if self.config.history == 1 and rgb.ndim == 4:  # (B, C, H, W): no history axis
            rgb, depth = rgb[:, None], depth[:, None]
        history = self.encoder.embed(rgb, depth)
        return torch.cat([history, self.goal_embeddings(batch)], dim=1)

    def logits(self, emb: torch.Tensor) -> torch.Tensor:
        return self.head(emb.to(next(self.head.parameters()).dtype))

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict]:
        """Cross-entropy against the expert's action; without a ``stop`` output the episodes'
        stop frames are left out."""
        labels = batch[ACTION].argmax(-1)
        emb = self.embeddings(batch)
        if not self.config.predict_done:
            keep = labels != STOP
            labels, emb = labels[keep], emb[keep]
        logits = self.logits(emb)
        loss = F.cross_entropy(logits, labels)
        accuracy = (logits.argmax(-1) == labels).float().mean().item()
        return loss, {"accuracy": accuracy}

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict, **kwargs) -> torch.Tensor:
        """(B, 1, 4) one-hot actions for the current frames, advancing the history."""
        rgb, depth = batch[RGB], batch[DEPTH]
        single = rgb.ndim == 3
        current = self.encoder.embed(rgb[None] if single else rgb,
                                     depth[None] if single else depth)
        goal = None
        if self._goal is None:
            goal = {GOAL_RGB: batch[GOAL_RGB], GOAL_DEPTH: batch[GOAL_DEPTH]}
            if single:
                goal = {k: torch.as_tensor(v)[None] for k, v in goal.items()}
            goal = self.goal_embeddings(goal)
        choice = self.step_embeddings(current, goal).argmax(-1)
        return F.one_hot(choice, len(ACTION_NAMES)).float()[:, None]

    @torch.no_grad()
    def step_embeddings(self, current: torch.Tensor, goal: torch.Tensor | None = None
                        ) -> torch.Tensor:
        """(B, outputs) logits for the current frame's embedding (B, D), advancing the
        history (an episode's first frame fills it); ``goal`` (B, 8, D), the goal views'
        embeddings, is kept for the episode (give it on the first call). The navigator
        embeds a frame once for the policy and the goal checker through this."""
        if goal is not None:
            self._goal = goal[:, : self.config.goal_views]
        if self._goal is None:
            raise ValueError("no goal embeddings: give them on an episode's first step")
        if not self._history:
            self._history.extend([current] * self._history.maxlen)
        else:
            self._history.append(current)
        frames = [self._history[len(self._history) - 1 + k] for k in self.config.offsets]
        return self.logits(torch.cat([torch.stack(frames, dim=1), self._goal], dim=1))

    @torch.no_grad()
    def select_action(self, batch: dict, **kwargs) -> torch.Tensor:
        """(B, 4) one-hot ``[forward, left, right, stop]``; ``stop`` only with ``predict_done``."""
        was_training = self.training
        self.eval()
        action = self.predict_action_chunk(batch)[:, 0]
        self.train(was_training)
        return action
