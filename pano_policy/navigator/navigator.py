"""The navigator: the policy and the goal checker on one autoencoder, driving by argmax.

Each frame is embedded once (the policy's frozen encoder; the goal checker was trained on the
same autoencoder, which loading checks), then:

- **no-loc** (the paper's main result): when the goal checker's P(at goal) is over
  ``check_trigger`` (0.99), the robot turns a full circle in 10° steps, calling the checker
  after each turn, and decides ``done`` if the mean is over ``check_accept`` (0.9); otherwise
  it resumes the policy (and starts no new check for ``check_cooldown`` policy actions). The
  check's frames do not enter the policy's history.
- **loc**: ``done`` when the true position is within ``loc_radius`` (0.5 m) of the goal: the
  paper's LOC, a goal checker without errors; the policy still never sees a position.
- **policy-done**: the policy's own 4th output (the 5h8g-done model) says ``done``.

A policy that has turned in place ``unstick_turns`` times in a row draws its next action from
its softmax instead of the argmax, until it drives forward (pano's; off by default): argmax
in a deterministic simulator can fall into a cycle of turns (left, right, left, ...) that
lasts until the step limit. With ``unstick_drive`` (pano's; off by default) it drives instead,
up to that many steps, after a 360° look: the heading nearest its own whose straight drive keeps
the navigation map's margin from everything the look saw (the final approach's test), the most
steps up to that many; where none is clear, the policy resumes. A robot that turns in place is
often near the goal, so in no-loc the look is a 360° check (counted as one): an accepted check,
or a drive of the final approach, goes as any check's would, and only what is left drives the
clear way. The look's other actions and the drive are the ``unstick`` phase: a recovery
behaviour, as a ROS navigation stack's, that takes the robot somewhere its policy sees
something new.

Before it emits ``done`` it turns to face the goal panorama's first view: the view whose
embedding is nearest the current one tells the heading offset (45° a view), and it turns that
many 10° steps back (the paper's local alignment). Every turn counts as a step.

With ``approach`` (pano's; off by default) a 360° check is followed by a drive to where the
goal views' depth puts the goal (``approach.py``: the check's depth frames matched against the
goal panorama's), when that match is trusted: an accepted check then says done there (aligned
by the match's heading), a declined one whose mean is over ``approach_from`` checks again there
(and does not approach a second time before the policy has driven on). A check whose match
puts the robot within half a step of the goal says done where it stands, aligned, when it is
accepted or its mean is over ``approach_from`` (a re-check included): there is nowhere to
drive, and checking again from the same spot gives the same mean.

With ``guard`` (pano's; off by default) a policy ``forward`` whose 0.1 m the current depth frame
shows blocked (``approach.path_clear``: a point it sees within the robot's radius and a margin
of the step) becomes the policy's likelier turn: a collision ends an episode, and the camera
sees most walls it is about to hit. Those turns are the ``guard`` phase and count as the
policy's turns in place (``unstick_turns``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch

from pano_dataset.errors import PanoError
from pano_dataset.sim.actions import Action
from pano_dataset.sim.simulator import PANORAMA_VIEWS
from pano_policy.evaluation.agents import Agent, AgentSpec, register_agent
from pano_policy.evaluation.env import DEPTH, GOAL_DEPTH, GOAL_RGB, RGB
from pano_policy.navigator.approach import (
    DRIVE_MARGIN,
    check_points,
    clear_steps,
    drive_steps,
    goal_points,
    match,
    path_clear,
    step_blocked,
    thinned,
)

VARIANTS = ("no-loc", "loc", "policy-done")
DONE_POLICY = "5h8g-done"  # the pano_nav variant with a done output
STREAM = 22  # seed stream of the navigator's draws (unstick_turns)


@dataclass(frozen=True)
class NavigatorConfig:
    """The navigator's thresholds (the paper's, where it gives them)."""

    check_trigger: float = 0.99
    """P(at goal) over which a 360° check starts (no-loc)."""
    check_accept: float = 0.9
    """Mean P(at goal) over the check's turns over which the robot says done."""
    check_cooldown: int = 10
    """Policy actions after a failed check before another may start (pano's: without it the
    robot would check again on the spot until the step limit)."""
    loc_radius: float = 0.5
    """Metres: LOC says done within this true distance of the goal."""
    align: bool = True
    """Turn to face the goal panorama's first view before done."""
    unstick_turns: int = 0
    """Policy turns in place in a row (checks and the alignment not counted) after which its
    actions are drawn from its softmax, seeded by ``--seed`` and the episode, until it drives
    forward (pano's, not the paper's); 0: argmax throughout."""
    unstick_drive: int = 0
    """With ``unstick_turns``: once the policy has turned in place that many times, look
    around (a 360° turn; in no-loc a check) and drive up to this many steps the clear way
    nearest its heading, instead of the softmax draw (pano's, not the paper's; module
    docstring); 0: the draw."""
    approach: bool = False
    """After a 360° check, drive to where the goal views' depth puts the goal, when that match
    is trusted (pano's, not the paper's; module docstring)."""
    approach_from: float = 0.5
    """With ``approach``: mean P(at goal) over which a declined check still approaches, then
    checks again, or, where its match puts the robot at the goal already, says done."""
    guard: bool = False
    """Turn instead of a policy forward that the current depth frame shows blocked (pano's,
    not the paper's; module docstring)."""

    def __post_init__(self) -> None:
        for name in ("approach", "guard"):
            value = getattr(self, name)
            if not isinstance(value, bool) and value not in (0, 1):
                raise PanoError(f"{name} must be true or false, got {value!r}")
        for name in ("check_trigger", "check_accept", "approach_from"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not 0.0 <= value < 1.0:
                raise PanoError(f"--{name.replace('_', '-')} must be a probability in [0, 1), "
                                f"got {value!r}")
        if not isinstance(self.loc_radius, (int, float)) or not self.loc_radius > 0:
            raise PanoError(f"--loc-radius must be a positive number of metres, got "
                            f"{self.loc_radius!r}")
        for name, what in (("unstick_turns", "turns >= 0 (0: never)"),
                           ("unstick_drive", "steps >= 0 (0: the softmax draw)")):
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or value != int(value) or value < 0):
                raise PanoError(f"--{name.replace('_', '-')} must be a whole number of {what}, "
                                f"got {value!r}")
        if self.unstick_drive and not self.unstick_turns:
            raise PanoError("--unstick-drive drives once the policy has turned in place "
                            "--unstick-turns times: add --unstick-turns")

    @classmethod
    def from_overrides(cls, overrides: tuple[tuple[str, float], ...]) -> NavigatorConfig:
        known = {f.name for f in fields(cls)}
        unknown = [k for k, _ in overrides if k not in known]
        if unknown:
            raise PanoError(f"unknown navigator setting(s) {', '.join(unknown)}; known: "
                            f"{', '.join(sorted(known))}")
        return cls(**dict(overrides))


def model_folders(models: Path, env: str, variant: str, policy_variant: str | None
                  ) -> dict[str, Path]:
    """The model folders a variant needs under a models root (``<models>/pano/<env>-...``)."""
    from pano_policy.training.run import model_name

    nav = policy_variant or (DONE_POLICY if variant == "policy-done" else None)
    folders = {"policy": Path(models) / "pano" / model_name(env, "pano_nav", nav)}
    if variant == "no-loc":
        folders["goal checker"] = Path(models) / "pano" / model_name(env, "pano_goal_checker")
    return folders


def _trained_on(folder: Path) -> tuple[int, set[str]]:
    """A model folder's encoder resolution and the environments of its training datasets."""
    try:
        config = json.loads((folder / "config.json").read_text())
        training = json.loads((folder / "training.json").read_text())
        resolution = int(config["encoder"]["resolution"])
        repos = [d["repo_id"] for d in training["datasets"].values()]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise PanoError(f"{folder}: not a model folder pano-policy train wrote ({exc})") from None
    return resolution, {r.split("/")[-1].rsplit("-", 1)[0] for r in repos}


@register_agent
class Navigator(Agent):
    name = "navigator"
    variants = VARIANTS
    uses_info = "nothing (loc: the true distance to the goal)"

    @classmethod
    def check(cls, spec: AgentSpec, world) -> dict:
        variant = cls.resolve_variant(spec.variant)
        if NavigatorConfig.from_overrides(spec.config).approach and variant != "no-loc":
            raise PanoError(f"--approach follows the no-loc variant's 360° checks; the "
                            f"{variant} variant makes none")
        if spec.models is None:
            raise PanoError("the navigator needs --models (a models root)")
        record = {}
        for role, folder in model_folders(spec.models, world.env, variant,
                                          spec.policy_variant).items():
            if not (folder / "config.json").is_file():
                raise PanoError(f"the {variant} navigator needs its {role}: no model at "
                                f"{folder} (train it: pano-policy train --env {world.env})")
            resolution, envs = _trained_on(folder)
            if resolution != world.sim.resolution:
                raise PanoError(f"{folder}: trained on {resolution}² frames; the episodes are "
                                f"{world.sim.resolution}²")
            if envs != {world.env}:
                raise PanoError(f"{folder}: trained on {', '.join(sorted(envs))}, not on "
                                f"{world.env}")
            from pano_policy.policies.loading import model_sha256

            record[role] = {"folder": str(folder), "sha256": model_sha256(folder)}
        return record

    def __init__(self, spec: AgentSpec, world, config: NavigatorConfig | None = None,
                 policy=None, goal_checker=None) -> None:
        """Loads the models from ``spec.models``; ``policy`` / ``goal_checker`` given here
        (loaded models, or stand-ins in tests) are used instead."""
        super().__init__(spec, world)
        from pano_policy.policies.loading import load_model

        self.config = config or NavigatorConfig.from_overrides(spec.config)
        folders = model_folders(spec.models or Path("."), world.env, self.variant,
                                spec.policy_variant)
        self.policy = policy or load_model(folders["policy"], "pano_nav")
        if self.variant == "policy-done" and not self.policy.config.predict_done:
            raise PanoError(f"{folders['policy']}: a policy without a done output")
        self.goal_checker = goal_checker
        if self.variant == "no-loc" and goal_checker is None:
            self.goal_checker = load_model(folders["goal checker"], "pano_goal_checker",
                                           self.policy.config.autoencoder_sha256)

    # ------------------------------------------------------------------ episode
    def reset(self, observation: dict, info: dict) -> None:
        super().reset(observation, info)
        self.policy.reset()
        self.goal = self.embed(observation[GOAL_RGB], observation[GOAL_DEPTH])[None]
        self.first = True
        self.pending: list[tuple[Action, str]] = []  # queued (action, phase), last first
        self.probabilities: list[float] = []
        self.depths: list[np.ndarray] = []  # the check's depth frames (approach)
        self.rechecking = False  # this check follows an approach
        self.check_means: list[float] = []  # each 360° check's mean P(at goal), for the record
        self.cooldown = 0
        self.turns = 0  # the policy's turns in place since it last drove forward
        self.scan: list[np.ndarray] | None = None  # the unstick drive's look's depth frames
        self.escaping = False  # this check is the unstick drive's look (no-loc)
        self.rng = np.random.default_rng([self.spec.seed, STREAM, int(info["episode_id"])])

    @torch.no_grad()
    def embed(self, rgb, depth) -> torch.Tensor:
        return self.policy.encoder.embed(torch.as_tensor(rgb), torch.as_tensor(depth))

    @torch.no_grad()
    def p_goal(self, current: torch.Tensor) -> float:
        """P(at goal) of the current view's embedding (1, D) under the goal checker."""
        from pano_policy.policies.frames import EMBEDDINGS

        emb = torch.cat([current[:, None], self.goal], dim=1)
        return float(self.goal_checker.compute_reward({EMBEDDINGS: emb})[0])

    def act(self, observation: dict, info: dict) -> int:
        if self.pending:
            action, self.phase = self.pending.pop()
            return int(action)
        if self.scan is not None:  # the unstick drive's look around
            self.scan.append(observation[DEPTH])
            if len(self.scan) < self.turns_per_circle:
                return int(Action.LEFT)
            moves, self.scan, self.turns = self.escape(self.scan), None, 0
            if moves:
                return self.begin(moves)
        current = self.embed(observation[RGB][None], observation[DEPTH][None])
        if self.phase == "check":
            self.probabilities.append(self.p_goal(current))
            if self.config.approach or self.escaping:
                self.depths.append(observation[DEPTH])
            if len(self.probabilities) < self.turns_per_circle:
                return int(Action.LEFT)
            mean = sum(self.probabilities) / len(self.probabilities)
            self.check_means.append(round(mean, 4))
            accepted = mean > self.config.check_accept
            self.probabilities, depths, rechecked = [], self.depths, self.rechecking
            self.depths, self.rechecking = [], False
            if self.config.approach and (accepted or mean > self.config.approach_from):
                moves = self.approach_moves(depths, observation[GOAL_DEPTH], accepted,
                                            drive=accepted or not rechecked)
                if moves:
                    self.rechecking = moves[-1] == (Action.LEFT, "check")
                    self.checks += self.rechecking
                    if self.escaping:  # the approach took the robot away: unstuck
                        self.escaping, self.turns = False, 0
                    return self.begin(moves)
            if accepted:
                return self.finish(current)
            if self.escaping:  # the check was the unstick drive's look
                self.escaping, self.turns = False, 0
                moves = self.escape(depths)
                if moves:
                    return self.begin(moves)
            self.phase, self.cooldown = "policy", self.config.check_cooldown
        self.phase = "policy"
        logits = self.policy.step_embeddings(current, self.goal if self.first else None)
        self.first = False
        action = self.choose(logits[0])
        may_check = self.cooldown == 0
        self.cooldown = max(0, self.cooldown - 1)
        if self.variant == "loc" and info["distance_to_goal"] <= self.config.loc_radius:
            return self.finish(current)
        if self.variant == "policy-done" and action == Action.STOP:
            return self.finish(current)
        if (self.variant == "no-loc" and may_check
                and self.p_goal(current) > self.config.check_trigger):
            self.phase, self.checks = "check", self.checks + 1
            return int(Action.LEFT)
        if self.stuck and self.config.unstick_drive:  # look around, then drive (escape)
            if self.variant == "no-loc":  # the look is a 360° check too
                self.phase, self.checks, self.escaping = "check", self.checks + 1, True
            else:
                self.scan, self.phase = [], "unstick"
            return int(Action.LEFT)
        if (action == Action.FORWARD and self.config.guard
                and step_blocked(observation[DEPTH], self.world.sim.robot)):
            left = logits[0][Action.LEFT] >= logits[0][Action.RIGHT]
            action, self.phase = (Action.LEFT if left else Action.RIGHT), "guard"
        self.turns = self.turns + 1 if action in (Action.LEFT, Action.RIGHT) else 0
        return int(action)

    def choose(self, logits: torch.Tensor) -> Action:
        """The argmax, or a draw from the softmax once the policy has turned in place
        ``unstick_turns`` times in a row."""
        if self.stuck and not self.config.unstick_drive:
            p = torch.softmax(logits.double(), -1).numpy()
            action = Action(int(self.rng.choice(len(p), p=p / p.sum())))
        else:
            action = Action(int(logits.argmax()))
        return action

    def escape(self, depths: list[np.ndarray]) -> list[tuple[Action, str]]:
        """The unstick drive after its 360° look: the heading nearest the current one whose
        straight drive of the most steps, up to ``unstick_drive``, keeps the navigation map's
        margin from everything the look saw; empty where no step is clear."""
        robot = self.world.sim.robot
        seen = check_points(depths, robot, thin=False)
        half = self.turns_per_circle // 2
        best, most = 0, 0
        for k in sorted(range(1 - half, half + 1), key=abs):  # the nearest heading first
            n = clear_steps(seen, k * robot.turn_step, robot, self.config.unstick_drive,
                            robot.radius + DRIVE_MARGIN)
            if n > most:
                best, most = k, n
        if not most:
            return []
        return [*self.turning(best * robot.turn_step_deg, "unstick"),
                *[(Action.FORWARD, "unstick")] * most]

    @property
    def stuck(self) -> bool:
        """Whether the policy has turned in place ``unstick_turns`` times in a row."""
        return bool(self.config.unstick_turns) and self.turns >= self.config.unstick_turns

    @property
    def turns_per_circle(self) -> int:
        return round(360.0 / self.world.sim.robot.turn_step_deg)

    def finish(self, current: torch.Tensor) -> int:
        """Align with the panorama's first view (if configured), then done."""
        offset = 0.0
        if self.config.align:
            view = int(torch.cdist(current[None], self.goal)[0, 0].argmin())
            offset = view * 360.0 / PANORAMA_VIEWS  # degrees left of the first view
        return self.begin([*self.turning(-offset, "align"), (Action.STOP, "align")])

    def begin(self, moves: list[tuple[Action, str]]) -> int:
        """Queue ``moves`` ((action, phase) in order) and take the first."""
        self.pending = moves[::-1]
        action, self.phase = self.pending.pop()
        return int(action)

    def turning(self, degrees: float, phase: str) -> list[tuple[Action, str]]:
        """The turns of ``degrees`` (left positive) the nearest way round, in whole steps."""
        degrees = math.remainder(degrees, 360.0)
        count = round(abs(degrees) / self.world.sim.robot.turn_step_deg)
        return [(Action.LEFT if degrees > 0 else Action.RIGHT, phase)] * count

    def approach_moves(self, depths: list[np.ndarray], goal_depth: np.ndarray,
                       accepted: bool, drive: bool = True) -> list[tuple[Action, str]]:
        """The drive to where the check's depth frames put the goal: turn to it, go straight,
        then (accepted) align with the goal's first view and say done, or (declined) start
        another check. Where the match puts the goal under half a step away: align and say
        done. None when the match is not trusted, when the goal is farther and ``drive`` is
        off (a re-check), or when the straight drive passes near anything the check saw."""
        robot = self.world.sim.robot
        seen = check_points(depths, robot, thin=False)
        found = match(thinned(seen), goal_points(goal_depth, robot))
        if found is None or not found.trusted:
            return []
        turns, forwards = drive_steps(found, robot)
        moves: list[tuple[Action, str]] = []
        turned = 0.0
        if forwards:
            turned = turns * robot.turn_step_deg
            moves = self.turning(turned, "approach")
            if not drive or not path_clear(seen, math.radians(turned),
                                           forwards * robot.forward_step,
                                           robot.radius + DRIVE_MARGIN):
                return []
            moves += [(Action.FORWARD, "approach")] * forwards
            if not accepted:
                return [*moves, (Action.LEFT, "check")]
        heading = math.degrees(found.yaw) + turned  # left of the goal's first view
        align = self.turning(-heading, "align") if self.config.align else []
        return [*moves, *align, (Action.STOP, "align")]
