"""Build configuration: presets, command-line overrides, validation and the config hash."""

from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from ..errors import PanoError
from ..expert.goals import split_counts
from ..sim.robot import RobotConfig
from ..scenes.sources import ImportOptions

# SemVer of each kind of dataset pano writes; what a bump means: docs/dataset-format.md
DATASET_VERSIONS = {"panoramas": "1.1.0", "trajectories": "1.1.0", "autoencoder": "1.0.0",
                    "goal_pairs": "1.0.0"}
KINDS = tuple(DATASET_VERSIONS)
# what each kind needs built first (trajectories and pairs refer to the goal set's panoramas)
NEEDS = {"panoramas": (), "trajectories": ("panoramas",), "autoencoder": (),
         "goal_pairs": ("panoramas",)}
PRESETS = ("tiny", "default", "paper")
STARTS_PER_GOAL = 10  # presets: trajectories per goal (every goal's field serves its starts)
VIEWS_PER_EPISODE = 100  # autoencoder views are grouped into episodes of this many frames
VIEW_TEST_FRACTION = 0.1  # the paper's 90/10 split of the autoencoder views (by episode)
PLANNER = {"factor": 3, "weight": 4.0, "falloff": 0.5}  # see docs/expert-trajectories.md
# goal pairs (docs/dataset-format.md): positives within 0.1 m of the goal; negatives at least
# 1 m away, half of them hard (1-2 m with a clear line of sight), the rest easy; a goal's pairs
# in episodes of at most this many frames
PAIR_SAMPLING = {"positive_radius": 0.1, "negative_min": 1.0, "hard_max": 2.0,
                 "hard_fraction": 0.5, "frames_per_episode": 100}

# the paper's trajectory counts (default: a fifth); areas have longer trajectories
_TRAJECTORIES = {
    "paper": {"house2": 7000, "house1": 7000, "house17": 5000, "area2": 3000, "area1": 3000},
    "default": {"house2": 1400, "house1": 1400, "house17": 1000, "area2": 600, "area1": 600},
}
_RESOLUTION = {"tiny": 32, "default": 64, "paper": 256}
_VIEWS = {"tiny": 200, "default": 24_000, "paper": 120_000}  # autoencoder views
_PAIRS = {"tiny": 16, "default": 30_000, "paper": 150_000}  # goal pairs per class
_REPO_PREFIX = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,95}$")


def preset_values(preset: str, env: str) -> dict:
    """Counts and resolution a preset gives an environment."""
    if preset not in PRESETS:
        raise PanoError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    common = {"views": _VIEWS[preset], "pairs": _PAIRS[preset],
              "resolution": _RESOLUTION[preset]}
    if preset == "tiny":
        return {"goals": 4, "episodes": 8, **common}
    episodes = _TRAJECTORIES[preset].get(env, _TRAJECTORIES[preset]["house17"])
    return {"goals": max(2, episodes // STARTS_PER_GOAL), "episodes": episodes, **common}


@dataclass(frozen=True)
class BuildConfig:
    """Everything a build needs. ``content`` fields are hashed; where and how fast are not."""

    env: str
    scene_sha256: str
    kind: str = "all"  # a kind of KINDS (with what it needs) or all of them
    goals: int = 4
    episodes: int = 8
    views: int = 200
    pairs: int = 16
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
        if self.kind not in (*KINDS, "all"):
            raise PanoError(f"unknown kind {self.kind!r}; choose one of {', '.join(KINDS)} "
                            "or all")
        kinds = self.kinds()
        if "autoencoder" in kinds and (isinstance(self.views, bool) or not isinstance(
                self.views, int) or self.views < 2 * VIEWS_PER_EPISODE):
            raise PanoError(f"--views must be an integer >= {2 * VIEWS_PER_EPISODE} (two "
                            f"{VIEWS_PER_EPISODE}-view episodes: one train, one test), got "
                            f"{self.views!r}")
        if "goal_pairs" in kinds and (isinstance(self.pairs, bool) or not isinstance(
                self.pairs, int) or self.pairs < self.goals):
            raise PanoError(f"--pairs must be an integer >= --goals ({self.goals}: every goal "
                            f"gets a positive and a negative), got {self.pairs!r}")
        if not _REPO_PREFIX.match(self.repo_prefix):
            raise PanoError(f"invalid repo prefix {self.repo_prefix!r}: use letters, digits, "
                            "'-', '_' or '.' (a Hugging Face namespace)")
        if not isinstance(self.workers, int) or self.workers < 1:
            raise PanoError(f"--workers must be a positive integer, got {self.workers!r}")

    # ------------------------------------------------------------------ identity
    def content(self, kind: str) -> dict:
        """What the data of ``kind`` depends on: the config hash covers exactly this."""
        views = {
            "kind": kind, "dataset_version": DATASET_VERSIONS[kind], "env": self.env,
            "scene_sha256": self.scene_sha256, "robot": self.robot.to_dict(),
            "resolution": self.resolution, "renderer": self.renderer, "seed": self.seed,
            "raw_logs": self.raw,
        }
        if kind == "autoencoder":
            return {**views, "views": self.views, "views_per_episode": VIEWS_PER_EPISODE}
        goal_set = {**views, "goals": self.goals}
        if kind == "panoramas":
            return goal_set
        if kind == "goal_pairs":
            return {**goal_set, "pairs": self.pairs, "sampling": PAIR_SAMPLING}
        return {**goal_set, "episodes": self.episodes, "planner": PLANNER}

    def config_sha256(self, kind: str) -> str:
        text = json.dumps(self.content(kind), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def scene_args(self) -> tuple[str, ImportOptions | None, str]:
        """``open_env``'s arguments for this env: (built-in name or path, options, name)."""
        return self.source or self.env, self.import_options, self.env

    def kinds(self) -> list[str]:
        """The kinds this build makes, in ``KINDS`` order, with those they need."""
        wanted = set(KINDS) if self.kind == "all" else {self.kind, *NEEDS[self.kind]}
        return [k for k in KINDS if k in wanted]

    def repo_id(self, kind: str) -> str:
        return f"{self.repo_prefix}/{self.env}-{kind}"

    def root(self, kind: str) -> Path:
        """``--out DIR``: ``DIR/<env>-<kind>``; else ``$HF_LEROBOT_HOME/<prefix>/<env>-<kind>``
        (where the stock ``LeRobotDataset(repo_id)`` looks)."""
        if self.out is not None:
            return Path(self.out) / f"{self.env}-{kind}"
        return lerobot_home() / self.repo_id(kind)

    def per_goal(self, total: int) -> list[int]:
        """``total`` shared among the goals as evenly as possible (the first get one more)."""
        base, extra = divmod(total, self.goals)
        return [base + (1 if g < extra else 0) for g in range(self.goals)]

    def episodes_per_goal(self) -> list[int]:
        return self.per_goal(self.episodes)

    def view_episodes(self) -> list[int]:
        """Frames of each autoencoder episode: ``VIEWS_PER_EPISODE``, the last one fewer."""
        return [min(VIEWS_PER_EPISODE, self.views - a)
                for a in range(0, self.views, VIEWS_PER_EPISODE)]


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
