"""The RL baselines' training methods, by name (``METHODS``, ``@register_method``): what each
learns with, its hyper-parameters (a dataclass config), its reward, what it sees (its
observation wrapper) and which goals it trains on."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, ClassVar

from pano_dataset.errors import PanoError


@dataclass(frozen=True)
class PPOConfig:
    """PPO as Habitat's PointNav baseline sets it up (habitat-baselines ``ppo`` defaults)."""

    n_steps: int = 128
    """Rollout length per env between updates (Habitat's ``num_steps``)."""
    n_epochs: int = 4
    """Passes over a rollout per update (``ppo_epoch``)."""
    minibatches: int = 2
    """Minibatches a rollout is split into (``num_mini_batch``)."""
    learning_rate: float = 2.5e-4
    """Adam's step size (``lr``)."""
    gamma: float = 0.99
    """Discount."""
    gae_lambda: float = 0.95
    """GAE's λ (Habitat's ``tau``)."""
    clip_range: float = 0.2
    """PPO's ratio clip (``clip_param``)."""
    ent_coef: float = 0.01
    """Entropy bonus (``entropy_coef``)."""
    vf_coef: float = 0.5
    """Value loss weight (``value_loss_coef``)."""
    max_grad_norm: float = 0.5
    """Gradient norm clip."""
    hidden: int = 512
    """Width of the visual embedding and of the recurrent state (``hidden_size``)."""
    reward: str = "pointnav"
    """The reward (``rewards.REWARDS``): Habitat's PointNav reward."""


@dataclass(frozen=True)
class ActorCriticConfig:
    """The target-driven actor-critic as Zhu et al. trained it (A3C; their released code's
    constants), run as sb3's synchronous A2C."""

    n_steps: int = 5
    """Rollout length per env between updates (A3C's ``LOCAL_T_MAX``)."""
    learning_rate: float = 7e-4
    """RMSProp's step size (Zhu et al.'s log-uniform draw, ≈ 7e-4)."""
    rms_prop_eps: float = 0.1
    """RMSProp's ε (``RMSP_EPSILON``; its decay is sb3's 0.99, theirs too)."""
    gamma: float = 0.99
    """Discount."""
    gae_lambda: float = 1.0
    """1: plain n-step returns, as A3C."""
    ent_coef: float = 0.01
    """Entropy bonus (``ENTROPY_BETA``)."""
    vf_coef: float = 0.5
    """Value loss weight (sb3's A2C default)."""
    max_grad_norm: float = 40.0
    """Gradient norm clip (``GRAD_NORM_CLIP``)."""
    hidden: int = 512
    """Width of the siamese embedding, the fused layer and the scene-specific layer."""
    targets: int = 100
    """Training goals drawn once from the seed (the paper's 100 targets); training episodes
    take one of them, with a random start."""
    reward: str = "target"
    """The reward (``rewards.REWARDS``): +10 at the goal, -0.01 a step."""


@dataclass(frozen=True)
class DFPConfig:
    """Direct future prediction as Dosovitskiy and Koltun set it up (their network widths,
    temporal offsets, goal weights, replay and optimiser), with navigation's measurements."""

    offsets: tuple[int, ...] = (1, 2, 4, 8, 16, 32)
    """Temporal offsets (frames) at which the future measurements are predicted."""
    offset_weights: tuple[float, ...] = (0.0, 0.0, 0.0, 0.5, 0.5, 1.0)
    """How much each offset's predicted change counts when choosing an action (theirs: the
    last three, 0.5, 0.5, 1)."""
    measure_weights: tuple[float, ...] = (-1.0, -1.0)
    """The goal: weights of the changes of the predicted measurements (``MEASURES``: geodesic
    metres to the goal, collisions); -1, -1: a collision costs as much as a metre."""
    hidden: int = 512
    """Width of the perception module's output and of the two streams' hidden layers."""
    module_width: int = 128
    """Width of the measurement and goal modules' three layers."""
    learning_rate: float = 1e-4
    """Adam's step size (theirs; β1 0.95, ε 1e-4)."""
    batch_size: int = 64
    """Experiences per minibatch (theirs)."""
    replay: int = 20_000
    """Most recent experiences kept to sample from (theirs)."""
    frames_per_update: int = 8
    """New frames between minibatch updates (each experience is drawn ~8 times)."""
    explore_start: float = 1.0
    """ε of the ε-greedy exploration at the first frame."""
    explore_end: float = 0.05
    """ε after ``explore_frames`` (kept from there on)."""
    explore_frames: int = 200_000
    """Frames over which ε falls linearly from ``explore_start`` to ``explore_end``."""
    reward: str = "pointnav"
    """Unused by the learner (DFP learns from measurements, not a reward); the wrapper's."""

    def __post_init__(self) -> None:
        from pano_policy.baselines.rl.observation import MEASURES

        if len(self.offset_weights) != len(self.offsets):
            raise ValueError("DFPConfig: one offset weight per offset")
        if len(self.measure_weights) != len(MEASURES):
            raise ValueError(f"DFPConfig: one measure weight per measurement {MEASURES}")


class Method:
    """A training method: builds a fresh model and loads a saved one; names the observation
    wrapper its envs and agent use, and the goals it trains on."""

    name: ClassVar[str] = ""
    config_class: ClassVar[type]

    def __init__(self, config: Any = None) -> None:
        self.config = config or self.config_class()

    @property
    def reward(self) -> str:
        return self.config.reward

    def record(self) -> dict:
        """The config as saved with the run."""
        return {"method": self.name, **asdict(self.config)}

    @staticmethod
    def algorithm() -> type:
        """The stable-baselines3 algorithm class it trains with."""
        raise NotImplementedError

    @staticmethod
    def wrapper() -> type:
        """What it sees: an ``observation.PointGoalWrapper`` (sub)class."""
        from pano_policy.baselines.rl.observation import PointGoalWrapper

        return PointGoalWrapper

    def targets(self, world, seed: int) -> tuple:
        """The training goals (``envs.Targets``) of a run on ``world`` with ``seed``; empty:
        a fresh goal anywhere each episode."""
        return ()

    def build(self, env, seed: int, device: str):
        """A fresh model on the vectorized ``env``."""
        raise NotImplementedError

    def load(self, path, env=None, device: str = "cpu"):
        """The model saved at ``path`` (on ``env`` to train on, or none to act)."""
        return self.algorithm().load(path, env=env, device=device)


METHODS: dict[str, type[Method]] = {}


def register_method(cls: type[Method]) -> type[Method]:
    """Make a ``Method`` subclass selectable as ``--method <cls.name>``."""
    METHODS[cls.name] = cls
    return cls


def method(name: str) -> Method:
    """The method ``name`` with its default config; one line naming the known ones if unknown."""
    if name not in METHODS:
        raise PanoError(f"unknown --method {name!r}; known methods: {', '.join(METHODS)}")
    return METHODS[name]()


@register_method
class PPO(Method):
    """sb3-contrib's ``RecurrentPPO`` after Habitat's PointNav baseline: RGBD through
    SimpleCNN, the goal vector beside it, one recurrent layer shared by a linear actor and a
    linear critic. sb3-contrib has LSTM cells, not Habitat's GRU: an LSTM it is."""

    name = "ppo"
    config_class = PPOConfig

    @staticmethod
    def algorithm() -> type:
        from sb3_contrib import RecurrentPPO

        return RecurrentPPO

    def build(self, env, seed: int, device: str):
        from pano_policy.baselines.rl.networks import PointNavCNN

        c = self.config
        policy_kwargs = {
            "features_extractor_class": PointNavCNN,
            "features_extractor_kwargs": {"hidden": c.hidden},
            "lstm_hidden_size": c.hidden, "n_lstm_layers": 1,
            "shared_lstm": True, "enable_critic_lstm": False,
            "net_arch": {"pi": [], "vf": []},  # linear actor and critic on the recurrent state
        }
        return self.algorithm()(
            "MultiInputLstmPolicy", env, learning_rate=c.learning_rate, n_steps=c.n_steps,
            batch_size=c.n_steps * env.num_envs // c.minibatches, n_epochs=c.n_epochs,
            gamma=c.gamma, gae_lambda=c.gae_lambda, clip_range=c.clip_range,
            ent_coef=c.ent_coef, vf_coef=c.vf_coef, max_grad_norm=c.max_grad_norm,
            policy_kwargs=policy_kwargs, seed=seed, device=device)


@register_method
class DirectFuturePrediction(Method):
    """Dosovitskiy and Koltun's DFP (``dfp.DFP``, no library implements it): RGBD, the goal
    vector and the goal weights in; the change of the geodesic distance to the goal and of
    the collision count at 6 future offsets out, per action; the action whose prediction the
    goal weights score best. Sees what PPO sees (``observation.MeasurementWrapper``)."""

    name = "dfp"
    config_class = DFPConfig

    @staticmethod
    def algorithm() -> type:
        from pano_policy.baselines.rl.dfp import DFP

        return DFP

    @staticmethod
    def wrapper() -> type:
        from pano_policy.baselines.rl.observation import MeasurementWrapper

        return MeasurementWrapper

    def build(self, env, seed: int, device: str):
        return self.algorithm()(env, self.config, seed=seed, device=device)


@register_method
class ActorCritic(Method):
    """The paper's "SAC": Zhu et al.'s target-driven siamese actor-critic with sb3's ``A2C``
    (``networks.SiameseCNN``: the view and the target image through one shared encoder, a
    fused layer, one scene-specific layer; linear actor and critic heads), trained on
    ``targets`` fixed goals with the target reward."""

    name = "actor-critic"
    config_class = ActorCriticConfig

    @staticmethod
    def algorithm() -> type:
        from stable_baselines3 import A2C

        return A2C

    @staticmethod
    def wrapper() -> type:
        from pano_policy.baselines.rl.observation import TargetImageWrapper

        return TargetImageWrapper

    def targets(self, world, seed: int) -> tuple:
        from pano_policy.baselines.rl.envs import draw_targets

        return draw_targets(world, self.config.targets, seed)

    def build(self, env, seed: int, device: str):
        from pano_policy.baselines.rl.networks import SiameseCNN

        c = self.config
        policy_kwargs = {
            "features_extractor_class": SiameseCNN,
            "features_extractor_kwargs": {"hidden": c.hidden},
            "net_arch": {"pi": [], "vf": []},  # linear heads on the scene-specific layer
        }
        return self.algorithm()(
            "MultiInputPolicy", env, learning_rate=c.learning_rate, n_steps=c.n_steps,
            gamma=c.gamma, gae_lambda=c.gae_lambda, ent_coef=c.ent_coef, vf_coef=c.vf_coef,
            max_grad_norm=c.max_grad_norm, rms_prop_eps=c.rms_prop_eps, use_rms_prop=True,
            policy_kwargs=policy_kwargs, seed=seed, device=device)
