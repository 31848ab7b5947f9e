"""Test helpers: reading a built root (its manifest, pano's episode table and its data
columns) and checking the CLI's one-line errors."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

# a build of 8 trajectories shards: when the first is finished several are still to come, so
# an interruption lands mid-build even when a test's polling runs late on a loaded machine
RESUMABLE_BUILD = ["build", "--env", "house2", "--preset", "tiny", "--goals", "8",
                   "--episodes", "80"]


def episodes(root):
    return pq.read_table(root / "pano" / "episodes.parquet").to_pandas()


def frames_table(root, columns):
    """The columns of every data file of a root, in order."""
    return pa.concat_tables(pq.read_table(p, columns=columns)
                            for p in sorted((root / "data").rglob("*.parquet")))


def manifest(root):
    return json.loads((root / "pano" / "manifest.json").read_text())


def one_line_error(capsys, args, *needles, main=None):
    """``pano-dataset ARGS`` (or the CLI ``main`` given) exits 2 with one line on stderr, no
    traceback, holding every needle."""
    if main is None:
        from pano_dataset.cli import main

    assert main(args) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "Traceback" not in err[0], err
    for needle in needles:
        assert needle in err[0], err[0]


def start_build(out: Path, *extra: str) -> subprocess.Popen:
    """``RESUMABLE_BUILD`` into ``out`` in a process of its own (``extra``: more flags)."""
    return subprocess.Popen([sys.executable, "-m", "pano_dataset.cli", *RESUMABLE_BUILD,
                             "--out", str(out), *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ})


def wait_mid_shard(proc: subprocess.Popen, staging: Path, seconds: float = 180) -> None:
    """Until at least one trajectories shard is finished and another is being written (it
    returns as soon as that holds: the bound is for a machine other work slows down)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        finished = list((staging / "pano" / "shards").glob("*.json"))
        if finished and list(staging.glob("data/*/*.parquet.partial")):
            return
        if proc.poll() is not None:
            pytest.fail(f"the build ended before it could be interrupted: {proc.stderr.read()}")
        time.sleep(0.02)
    pytest.fail(f"no shard finished in {seconds:.0f} s")


def children(pid: int) -> list[int]:
    """The processes ``pid`` started that are alive (a zombie, dead but not reaped, is not)."""
    kids = [int(k) for task in Path(f"/proc/{pid}/task").iterdir()
            for k in (task / "children").read_text().split()]
    return [k for k in kids if alive(k)]


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (not gone, not a zombie)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


# ---------------------------------------------------------------------- navigator stand-ins
class StubEncoder:
    def embed(self, rgb, depth):
        x = torch.as_tensor(rgb).float()
        return x.reshape(*x.shape[:-3], -1)[..., :8] / 255.0


class StubPolicy:
    """Turns left forever (never collides); no done output."""

    def __init__(self):
        self.encoder, self.config = StubEncoder(), type("C", (), {"predict_done": False})()

    def reset(self):
        pass

    def step_embeddings(self, current, goal=None):
        return torch.tensor([[0.0, 1.0, 0.0]])


class ForwardPolicy(StubPolicy):
    """Drives forward whatever it sees (left its likelier turn)."""

    def step_embeddings(self, current, goal=None):
        return torch.tensor([[2.0, 1.0, 0.0]])


class ScriptedChecker:
    """P(at goal) from a script, then ``rest``."""

    def __init__(self, script, rest=0.0):
        self.script, self.rest = list(script), rest

    def compute_reward(self, batch):
        return torch.tensor([self.script.pop(0) if self.script else self.rest])


def stub_navigator(world, checker=None, policy=None, variant="no-loc", **config):
    """The navigator (no-loc unless ``variant`` says) on the stand-ins (``policy``:
    ``StubPolicy`` unless given; ``config``: ``NavigatorConfig``'s fields)."""
    from pano_policy.evaluation.agents import AgentSpec
    from pano_policy.navigator import Navigator, NavigatorConfig

    return Navigator(AgentSpec(variant=variant), world, NavigatorConfig(**config),
                     policy=policy or StubPolicy(), goal_checker=checker or ScriptedChecker([]))


def navigate(world, checker, limit=200, policy=None, variant="no-loc", **config):
    """One episode (seed 1) of the navigator on the stand-ins: (actions, phases,
    navigator)."""
    from pano_policy.evaluation import ImageNavEnv

    env = ImageNavEnv("house2", world=world, step_limit=limit)
    nav = stub_navigator(world, checker, policy, variant, **config)
    obs, info = env.reset(seed=1)
    nav.reset(obs, info)
    phases, actions = [], []
    done = False
    while not done:
        a = nav.act(obs, info)
        actions.append(a)
        phases.append(nav.phase)
        obs, _, term, trunc, info = env.step(a)
        done = term or trunc
    return actions, phases, nav
