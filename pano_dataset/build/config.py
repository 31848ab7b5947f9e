"""What a build is asked for: ``BuildConfig`` (every field documented where it is defined),
the presets beside it, and the checks of its values (made before any work starts).

The config knows nothing of what each dataset kind does with it: a kind (``kinds/``) says
which fields its data depends on (its part of the config hash) and checks the fields it uses.
"""

from __future__ import annotations

import importlib.util
import os
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .. import __version__
from ..errors import PanoError
from ..expert.goals import split_counts
from ..scenes.sources import ImportOptions
from ..sim.robot import RobotConfig
from ..sim.simulator import check_resolution
from .executor import EXECUTORS, RAY_INSTALL

STARTS_PER_GOAL = {"default": 1, "paper": 10}
"""Presets: expert trajectories per goal, so goals = trajectories / this. ``default``: one, every
trajectory to a goal of its own, like the paper's random start-goal pairs (the goal checker
generalizes with the number of goals: 0.884 with 140 house1 goals, 0.966 with 1,400;
docs/models.md). ``paper``: ten, unchanged (not measured here; its 7,000 goals at 256² would
hold 18 GB of goal views in memory under ``lerobot-train``)."""
REPO_PREFIX = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,95}$")  # a Hugging Face namespace


@dataclass(frozen=True)
class Preset:
    """Counts and resolution of a preset; every one can be overridden on the command line."""

    goals: int
    """Goal locations of the goal set (each with a panorama), split 80/20 by goal."""
    episodes: int
    """Expert trajectories, shared among the goals."""
    views: int
    """Autoencoder views."""
    pairs: int
    """Goal-checker pairs per class: ``pairs`` positives and ``pairs`` negatives."""
    resolution: int
    """Image side in pixels (square images)."""


# the paper's trajectory counts per environment (default: a fifth); an imported env counts as
# house17; areas have longer trajectories, so fewer
_TRAJECTORIES = {
    "paper": {"house2": 7000, "house1": 7000, "house17": 5000, "area2": 3000, "area1": 3000},
    "default": {"house2": 1400, "house1": 1400, "house17": 1000, "area2": 600, "area1": 600},
}


def _scaled(preset: str, env: str, views: int, pairs: int, resolution: int) -> Preset:
    episodes = _TRAJECTORIES[preset].get(env, _TRAJECTORIES[preset]["house17"])
    return Preset(max(2, episodes // STARTS_PER_GOAL[preset]), episodes, views, pairs, resolution)


PRESETS = {
    # seconds: for tests and trying things out
    "tiny": lambda env: Preset(goals=4, episodes=8, views=200, pairs=16, resolution=32),
    # minutes on a 2-core CPU-only machine, at 64²: a fifth of the paper's trajectories and
    # views, two fifths of its pairs, a goal per trajectory
    "default": lambda env: _scaled("default", env, views=24_000, pairs=60_000, resolution=64),
    # the paper's counts at 256²
    "paper": lambda env: _scaled("paper", env, views=120_000, pairs=150_000, resolution=256),
}


def preset_values(preset: str, env: str) -> dict:
    """The counts and resolution a preset gives an environment, by field name."""
    if preset not in PRESETS:
        raise PanoError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    return asdict(PRESETS[preset](env))


@dataclass(frozen=True)
class BuildConfig:
    """Everything a build needs. The fields up to ``raw`` decide the data (each kind hashes the
    ones it depends on); the rest say where it goes and how it is run."""

    env: str
    """Dataset name of the environment: a built-in's name, or an imported file's name."""
    scene_sha256: str
    """Hash of the scene the build is for; a scene that changed since is refused."""
    kind: str = "all"
    """A dataset kind (``kinds.KINDS``; built with the kinds it refers to), or ``all``."""
    goals: int = 4
    """Goal locations of the shared goal set (at least 2: one train, one test)."""
    episodes: int = 8
    """Expert trajectories, shared among the goals."""
    views: int = 200
    """Autoencoder views."""
    pairs: int = 16
    """Goal-checker pairs per class."""
    resolution: int = 32
    """Image side in pixels."""
    seed: int = 0
    """Seed of every random choice (goals, starts, views, pairs)."""
    renderer: str = "tiny"
    """``tiny`` (TinyRenderer, CPU) or ``egl``; resolved from ``auto`` by the CLI."""
    robot: RobotConfig = field(default_factory=RobotConfig)
    """The robot: footprint, camera, action sizes."""
    raw: bool = True
    """MCAP raw logs in ``raw/`` beside the LeRobot data (``--no-raw``: False)."""
    out: Path | None = None
    """``--out DIR``: roots go to ``DIR/<env>-<kind>``; None: under ``$HF_LEROBOT_HOME``."""
    repo_prefix: str = "pano"
    """Namespace of the repo ids (``<prefix>/<env>-<kind>``)."""
    workers: int = 1
    """Jobs at once: the pool's worker processes (with Ray: the cluster's CPUs over
    ``cpus_per_task``, set once connected)."""
    executor: str = "pool"
    """Where the jobs run: ``pool`` (processes on this machine) or ``ray`` (a Ray cluster);
    ``executor.EXECUTORS``."""
    ray_address: str | None = None
    """``--ray-address``: ``auto`` or ``HOST:PORT`` of a running cluster; None starts a local
    Ray."""
    cpus_per_task: float = 1.0
    """CPUs Ray reserves for each job (``--cpus-per-task``)."""
    overwrite: bool = False
    """Replace roots that hold data of another config."""
    command: str = ""
    """The command line that asked for the build (recorded in manifests and cards)."""
    source: str | None = None
    """An imported env's file (``--env PATH``); None for a built-in."""
    import_options: ImportOptions | None = None
    """An imported env's options (the scene hash covers what they change)."""
    license: str | None = None
    """The licence the user names for an imported env (``--license``)."""

    def __post_init__(self) -> None:
        check_count("goals", self.goals, 2, "one train goal, one test goal")
        check_resolution(self.resolution)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not (
                0 <= self.seed < 2**63):
            raise PanoError(f"--seed must be an integer in [0, 2^63), got {self.seed!r}")
        split_counts(self.goals)
        if not REPO_PREFIX.match(self.repo_prefix):
            raise PanoError(f"invalid repo prefix {self.repo_prefix!r}: use letters, digits, "
                            "'-', '_' or '.' (a Hugging Face namespace)")
        if not isinstance(self.workers, int) or self.workers < 1:
            raise PanoError(f"--workers must be a positive integer, got {self.workers!r}")
        if self.executor not in EXECUTORS:
            raise PanoError(f"unknown executor {self.executor!r}; choose one of "
                            f"{', '.join(EXECUTORS)}")
        if self.executor == "ray" and importlib.util.find_spec("ray") is None:
            raise PanoError(f"--executor ray needs Ray: {RAY_INSTALL}")
        if self.executor != "ray" and (self.ray_address is not None or self.cpus_per_task != 1):
            raise PanoError("--ray-address and --cpus-per-task apply to --executor ray")
        if isinstance(self.cpus_per_task, bool) or not isinstance(
                self.cpus_per_task, int | float) or not self.cpus_per_task > 0:
            raise PanoError(f"--cpus-per-task must be a positive number, got "
                            f"{self.cpus_per_task!r}")

    def scene_content(self) -> dict:
        """What every kind's data depends on: the scene, the robot, the camera, the seed."""
        return {"env": self.env, "scene_sha256": self.scene_sha256,
                "robot": self.robot.to_dict(), "resolution": self.resolution,
                "renderer": self.renderer, "seed": self.seed, "raw_logs": self.raw}

    def scene_args(self) -> tuple[str, ImportOptions | None, str]:
        """``open_env``'s arguments for this env: (built-in name or path, options, name)."""
        return self.source or self.env, self.import_options, self.env

    def repo_id(self, kind: str) -> str:
        return f"{self.repo_prefix}/{self.env}-{kind}"

    def root(self, kind: str) -> Path:
        """``--out DIR``: ``DIR/<env>-<kind>``; else ``$HF_LEROBOT_HOME/<prefix>/<env>-<kind>``
        (where the stock ``LeRobotDataset(repo_id)`` looks)."""
        if self.out is not None:
            return Path(self.out) / f"{self.env}-{kind}"
        return lerobot_home() / self.repo_id(kind)


def check_count(name: str, value, lo: int, why: str) -> None:
    """Refuse a count that is not an integer of at least ``lo`` (``why``: what needs that)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise PanoError(f"--{name} must be an integer >= {lo} ({why}), got {value!r}")


def default_workers() -> int:
    """The cores this process may run on (a container's or ``taskset``'s limit included)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def lerobot_home() -> Path:
    """LeRobot's dataset home, without importing lerobot (the rule of lerobot 0.6 and 0.4)."""
    home = os.environ.get("HF_LEROBOT_HOME")
    if home:
        return Path(home).expanduser()
    hf_home = os.environ.get("HF_HOME") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "huggingface")
    return Path(hf_home).expanduser() / "lerobot"


def generator_info() -> dict:
    """pano's version and, when run from a git checkout, its commit."""
    import subprocess

    commit = None
    try:
        repo = Path(__file__).resolve().parents[2]
        out = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5)
        if out.returncode == 0:
            commit = out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return {"name": "pano", "version": __version__, "git_commit": commit}
