"""Build configuration: presets, command-line overrides, validation and the config hash."""

from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from . import __version__
from .errors import PanoError
from .goals import split_counts
from .robot import RobotConfig
from .scenes.sources import ImportOptions

FORMAT_VERSION = "1.0.0"  # SemVer of the datasets pano writes (docs/dataset-format.md)
KINDS = ("trajectories", "panoramas")
PRESETS = ("tiny", "default", "paper")
STARTS_PER_GOAL = 10  # presets: trajectories per goal (every goal's field serves its starts)
PLANNER = {"factor": 3, "weight": 4.0, "falloff": 0.5}  # see docs/expert-trajectories.md

# the paper's trajectory counts (default: a fifth); areas have longer trajectories
_TRAJECTORIES = {
    "paper": {"house2": 7000, "house1": 7000, "house17": 5000, "area2": 3000, "area1": 3000},
    "default": {"house2": 1400, "house1": 1400, "house17": 1000, "area2": 600, "area1": 600},
}
_RESOLUTION = {"tiny": 32, "default": 64, "paper": 256}
_REPO_PREFIX = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,95}$")


def preset_values(preset: str, env: str) -> dict:
    """Counts and resolution a preset gives an environment."""
    if preset not in PRESETS:
        raise PanoError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    if preset == "tiny":
        return {"goals": 4, "episodes": 8, "resolution": _RESOLUTION[preset]}
    episodes = _TRAJECTORIES[preset].get(env, _TRAJECTORIES[preset]["house17"])
    return {"goals": max(2, episodes // STARTS_PER_GOAL), "episodes": episodes,
            "resolution": _RESOLUTION[preset]}


@dataclass(frozen=True)
class BuildConfig:
    """Everything a build needs. ``content`` fields are hashed; where and how fast are not."""

    env: str
    scene_sha256: str
    kind: str = "trajectories"
    goals: int = 4
    episodes: int = 8
    resolution: int = 32
    seed: int = 0
    renderer: str = "tiny"
    robot: RobotConfig = field(default_factory=RobotConfig)
    raw: bool = True  # MCAP raw logs in raw/ beside the LeRobot data (--no-raw: False)
    # not part of the config hash
    out: Path | None = None
    repo_prefix: str = "pano"
    workers: int = 1
    overwrite: bool = False
    command: str = ""
    # an imported env (``--env PATH``): its file and options (the scene hash covers what they
    # give), and the licence the user names for it
    source: str | None = None
    import_options: ImportOptions | None = None
    license: str | None = None

    def __post_init__(self) -> None:
        validate_counts(self.goals, self.episodes, self.resolution, self.seed)
        if self.kind not in KINDS:
            raise PanoError(f"unknown kind {self.kind!r}; choose one of {', '.join(KINDS)}")
        if not _REPO_PREFIX.match(self.repo_prefix):
            raise PanoError(f"invalid repo prefix {self.repo_prefix!r}: use letters, digits, "
                            "'-', '_' or '.' (a Hugging Face namespace)")
        if not isinstance(self.workers, int) or self.workers < 1:
            raise PanoError(f"--workers must be a positive integer, got {self.workers!r}")

    # ------------------------------------------------------------------ identity
    def content(self, kind: str) -> dict:
        """What the data of ``kind`` depends on: the config hash covers exactly this."""
        goal_set = {
            "format_version": FORMAT_VERSION, "env": self.env, "scene_sha256": self.scene_sha256,
            "robot": self.robot.to_dict(), "resolution": self.resolution,
            "renderer": self.renderer, "seed": self.seed, "goals": self.goals,
            "raw_logs": self.raw,
        }
        if kind == "panoramas":
            return {"kind": kind, **goal_set}
        return {"kind": kind, **goal_set, "episodes": self.episodes, "planner": PLANNER}

    def config_sha256(self, kind: str) -> str:
        text = json.dumps(self.content(kind), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def scene_args(self) -> tuple[str, ImportOptions | None, str]:
        """``open_env``'s arguments for this env: (built-in name or path, options, name)."""
        return self.source or self.env, self.import_options, self.env

    def kinds(self) -> list[str]:
        """The kinds this build makes, in order (trajectories need their panoramas)."""
        return ["panoramas"] if self.kind == "panoramas" else ["panoramas", "trajectories"]

    def repo_id(self, kind: str) -> str:
        return f"{self.repo_prefix}/{self.env}-{kind}"

    def root(self, kind: str) -> Path:
        """``--out DIR``: ``DIR/<env>-<kind>``; else ``$HF_LEROBOT_HOME/<prefix>/<env>-<kind>``
        (where the stock ``LeRobotDataset(repo_id)`` looks)."""
        if self.out is not None:
            return Path(self.out) / f"{self.env}-{kind}"
        return lerobot_home() / self.repo_id(kind)

    def episodes_per_goal(self) -> list[int]:
        base, extra = divmod(self.episodes, self.goals)
        return [base + (1 if g < extra else 0) for g in range(self.goals)]


def default_workers() -> int:
    """The cores this process may run on (a container's or ``taskset``'s limit included)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def lerobot_home() -> Path:
    """LeRobot's dataset home, without importing lerobot (same rule as lerobot 0.4.4)."""
    home = os.environ.get("HF_LEROBOT_HOME")
    if home:
        return Path(home).expanduser()
    hf_home = os.environ.get("HF_HOME") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "huggingface")
    return Path(hf_home).expanduser() / "lerobot"


def validate_counts(goals: int, episodes: int, resolution: int, seed: int) -> None:
    for name, value, lo in (("goals", goals, 2), ("episodes", episodes, 1),
                            ("resolution", resolution, 16)):
        if isinstance(value, bool) or not isinstance(value, int) or value < lo:
            raise PanoError(f"--{name} must be an integer >= {lo}, got {value!r}")
    if resolution > 1024:
        raise PanoError(f"--resolution must be at most 1024, got {resolution}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise PanoError(f"--seed must be an integer in [0, 2^63), got {seed!r}")
    split_counts(goals)


def generator_info() -> dict:
    """pano's version and, when run from a git checkout, its commit."""
    import subprocess

    commit = None
    try:
        repo = Path(__file__).resolve().parent.parent
        out = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5)
        if out.returncode == 0:
            commit = out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return {"name": "pano", "version": __version__, "git_commit": commit}
