"""Agents: anything that drives the robot through ``pano/ImageNav-v0``, in one small registry.

An agent is made from an ``AgentSpec`` and the ``EvalWorld``; per episode it gets
``reset(observation, info)`` and then ``act(observation, info) -> action`` until the episode
ends. ``info`` carries privileged facts (the pose, the goal); an agent that claims to navigate
without a map reads none of them (the navigator's LOC variant reads the distance to the goal,
as the paper's LOC does; the expert plans on the map). ``phase`` says what the last action was
for, so that plots can draw the navigator's 360° goal checks.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from pano_dataset.errors import PanoError

AGENT_MODULES = ("pano_policy.navigator", "pano_policy.baselines")
"""Modules whose import registers agents."""


@dataclass(frozen=True)
class AgentSpec:
    """Which agent, and what it is made from (``pano-policy eval --agent ...``)."""

    name: str = "navigator"
    """A registered agent (``agent_names()``)."""
    variant: str | None = None
    """The agent's variant (the navigator's no-loc, loc, policy-done); None: its default."""
    models: Path | None = None
    """The models root the navigator's networks are found under (``<models>/pano/<env>-*``)."""
    policy: Path | None = None
    """A LeRobot policy folder (``--agent lerobot``)."""
    policy_variant: str | None = None
    """The ``pano_nav`` ablation the navigator drives with (``--policy-variant``; None: 5h8g,
    or 5h8g-done for the policy-done variant)."""
    seed: int = 0
    """Seed of the agent's own random choices (the random agent's; the navigator's
    ``unstick_turns`` draws)."""
    config: tuple[tuple[str, float], ...] = ()
    """Overrides of the agent's own config fields (the navigator's thresholds), as
    (name, value) pairs; they name the results folder too."""

    def tag(self) -> str:
        """The results folder's name: the agent, and its variant where it has one."""
        variant = AGENTS[self.name].resolve_variant(self.variant) if self.name in AGENTS else None
        tag = self.name + (f"-{variant}" if variant else "")
        tag += f"-{self.policy_variant}" if self.policy_variant else ""
        return tag + "".join(f"-{k.replace('_', '-')}{v:g}" for k, v in self.config)


class Agent:
    """Base class of the registry's agents."""

    name: ClassVar[str] = ""
    variants: ClassVar[tuple[str, ...]] = ()
    """The variants it accepts, the default first (none: it takes no variant)."""
    uses_info: ClassVar[str] = "nothing"
    """What of ``info`` it reads, for the results table (honesty about privileged input)."""
    phase: str = "policy"
    checks: int = 0

    @classmethod
    def resolve_variant(cls, variant: str | None) -> str | None:
        if not cls.variants:
            if variant is not None:
                raise PanoError(f"agent {cls.name!r} takes no --variant")
            return None
        if variant is None:
            return cls.variants[0]
        if variant not in cls.variants:
            raise PanoError(f"unknown variant {variant!r} of agent {cls.name!r}; choose one of "
                            f"{', '.join(cls.variants)}")
        return variant

    @classmethod
    def check(cls, spec: AgentSpec, world) -> dict:
        """Refuse a spec this agent cannot run before any work (PanoError); return what the
        results should record about it (model hashes, ...)."""
        cls.resolve_variant(spec.variant)
        if spec.config:
            raise PanoError(f"agent {cls.name!r} takes no config overrides "
                            f"({', '.join(k for k, _ in spec.config)})")
        return {}

    def __init__(self, spec: AgentSpec, world) -> None:
        self.spec, self.world = spec, world
        self.variant = self.resolve_variant(spec.variant)

    def reset(self, observation: dict, info: dict) -> None:
        self.phase, self.checks = "policy", 0

    def act(self, observation: dict, info: dict) -> int:
        raise NotImplementedError


AGENTS: dict[str, type[Agent]] = {}


def register_agent(cls: type[Agent]) -> type[Agent]:
    """Make an ``Agent`` subclass selectable as ``--agent <cls.name>``."""
    AGENTS[cls.name] = cls
    return cls


def load_agents() -> None:
    for module in AGENT_MODULES:
        importlib.import_module(module)


def agent_names() -> list[str]:
    load_agents()
    return list(AGENTS)


def agent_class(name: str) -> type[Agent]:
    load_agents()
    if name not in AGENTS:
        raise PanoError(f"unknown agent {name!r}; known agents: {', '.join(AGENTS)}")
    return AGENTS[name]


def make_agent(spec: AgentSpec, world) -> Agent:
    return agent_class(spec.name)(spec, world)
