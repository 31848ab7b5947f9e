"""The evaluation's measures, one class each (as habitat-lab's), over per-episode outcomes.

Success: ``done`` within 0.5 m of the goal, before the step limit, without a collision (any
collision ends the episode as a failure). SPL = 1/N Σ S_i · l_i / max(p_i, l_i) and OOR =
the mean of p_i / l_i over the successes, each twice: l = the geodesic on the eroded map
(Habitat's convention, the headline) and l = the expert planner's costmap path (the paper's
comparison); p = the length the robot drove. Confidence intervals are bootstrapped by goal:
episodes that share a goal are resampled together.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from pano_policy.evaluation.episodes import SUCCESS_RADIUS

NEAR_RADIUS = 1.0  # metres: "success at 1 m"
BOOTSTRAP = 2000  # resamples of the goals for a 95 % interval
CONFIDENCE = 0.95


@dataclass(frozen=True)
class Outcome:
    """How one episode ended: what every measure reads."""

    episode_id: int
    goal: str
    """The goal's key: episodes with the same key share a goal (bootstrap groups)."""
    called_done: bool
    distance: float
    """Metres from the final position to the goal (straight line)."""
    collided: bool
    steps: int
    step_limit: int
    path_length: float
    geodesic: float
    expert_length: float
    checks: int = 0
    """360° goal checks the agent made."""
    heading_error: float = 0.0
    """Degrees between the final heading and the goal panorama's first view."""
    nearest_train_goal: float = 0.0

    @property
    def success(self) -> bool:
        return (self.called_done and not self.collided and self.steps <= self.step_limit
                and self.distance <= SUCCESS_RADIUS)

    @property
    def timed_out(self) -> bool:
        return not self.called_done and not self.collided

    def to_dict(self) -> dict:
        return {**asdict(self), "success": self.success, "timed_out": self.timed_out}


class Measure:
    """One figure: a value per episode (None where it does not count, as OOR's failures),
    averaged over the episodes that count."""

    name: str = ""
    label: str = ""

    def value(self, o: Outcome) -> float | None:
        raise NotImplementedError


MEASURES: dict[str, Measure] = {}


def register_measure(cls: type[Measure]) -> type[Measure]:
    MEASURES[cls.name] = cls()
    return cls


@register_measure
class Success(Measure):
    name, label = "success", "Success"

    def value(self, o: Outcome) -> float:
        return float(o.success)


@register_measure
class SuccessAt1m(Measure):
    name, label = "success_1m", "Success (1 m)"

    def value(self, o: Outcome) -> float:
        return float(o.called_done and not o.collided and o.steps <= o.step_limit
                     and o.distance <= NEAR_RADIUS)


class _PathMeasure(Measure):
    reference = "geodesic"  # the Outcome field l comes from

    def l(self, o: Outcome) -> float:  # noqa: E743 - the papers' name
        return getattr(o, self.reference)


@register_measure
class SPL(_PathMeasure):
    name, label = "spl", "SPL (geodesic)"

    def value(self, o: Outcome) -> float:
        return float(o.success) * self.l(o) / max(o.path_length, self.l(o))


@register_measure
class SPLExpert(SPL):
    name, label, reference = "spl_expert", "SPL (planner)", "expert_length"


@register_measure
class OOR(_PathMeasure):
    name, label = "oor", "OOR (geodesic)"

    def value(self, o: Outcome) -> float | None:
        return o.path_length / self.l(o) if o.success else None


@register_measure
class OORExpert(OOR):
    name, label, reference = "oor_expert", "OOR (planner)", "expert_length"


@register_measure
class CollisionRate(Measure):
    name, label = "collision_rate", "Collisions"

    def value(self, o: Outcome) -> float:
        return float(o.collided)


@register_measure
class TimeoutRate(Measure):
    name, label = "timeout_rate", "Timeouts"

    def value(self, o: Outcome) -> float:
        return float(o.timed_out)


@register_measure
class Steps(Measure):
    name, label = "steps", "Actions"

    def value(self, o: Outcome) -> float:
        return float(o.steps)


def summarize(outcomes: list[Outcome], seed: int = 0, resamples: int = BOOTSTRAP) -> dict:
    """Every measure over ``outcomes``: ``{name: {"value", "low", "high", "n"}}`` with a 95 %
    interval from ``resamples`` bootstrap draws of the goals (None where nothing counts)."""
    keys = sorted({o.goal for o in outcomes})
    group = np.array([keys.index(o.goal) for o in outcomes], dtype=np.int64)
    draws = np.random.default_rng([seed, 7]).integers(0, len(keys), (resamples, len(keys)))
    out: dict[str, dict] = {}
    for name, measure in MEASURES.items():
        values = [measure.value(o) for o in outcomes]
        counts = np.bincount(group, [v is not None for v in values], len(keys))
        sums = np.bincount(group, [v or 0.0 for v in values], len(keys))
        n = int(counts.sum())
        if n == 0:
            out[name] = {"value": None, "low": None, "high": None, "n": 0}
            continue
        num, den = sums[draws].sum(1), counts[draws].sum(1)
        boot = num[den > 0] / den[den > 0]
        tail = (1 - CONFIDENCE) / 2
        out[name] = {"value": float(sums.sum() / n), "low": float(np.quantile(boot, tail)),
                     "high": float(np.quantile(boot, 1 - tail)), "n": n}
    return out
