"""Builds on a Ray cluster (``--executor ray``): the same datasets as the process pool's, a
task killed mid-shard redone, resume across executors, and the cluster checked before any
work. The cluster is a real one, started by ``ray start --head`` on this machine."""

import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import RESUMABLE_BUILD, manifest, one_line_error, start_build, wait_mid_shard

from pano_dataset.build.config import BuildConfig
from pano_dataset.build.executor import RayExecutor
from pano_dataset.build.kinds import KINDS
from pano_dataset.build.run import node_problems
from pano_dataset.cli import main
from pano_dataset.errors import PanoError
from pano_dataset.read.verify import verify_root
from pano_dataset.scenes import load_scene

ray = pytest.importorskip("ray")

RAY = Path(sys.executable).with_name("ray")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory) -> str:
    """A one-node Ray cluster of 2 CPUs, as ``ray start --head`` makes one; its address."""
    port = _free_port()
    mp = pytest.MonkeyPatch()
    # Ray >= 2.61 authenticates with a token on every cluster: the head and this driver
    # (and the builds it starts) share one through the environment
    mp.setenv("RAY_AUTH_TOKEN", secrets.token_hex(32))
    mp.setenv("RAY_USAGE_STATS_ENABLED", "0")
    subprocess.run([str(RAY), "start", "--head", "--num-cpus", "2", "--port", str(port),
                    "--include-dashboard", "false", "--disable-usage-stats"],
                   check=True, capture_output=True, timeout=120)
    yield f"127.0.0.1:{port}"
    subprocess.run([str(RAY), "stop", "--force"], capture_output=True, timeout=120)
    mp.undo()


@pytest.fixture
def reference(resumable_reference) -> Path:
    """The same build on the local process pool."""
    return resumable_reference


def _same(out: Path, reference: Path) -> None:
    for kind in KINDS:
        root = out / f"house2-{kind}"
        assert manifest(root)["content_sha256"] == manifest(
            reference / f"house2-{kind}")["content_sha256"], kind
        assert verify_root(root) == [], kind
    assert not list(out.glob(".*")), list(out.glob(".*"))  # no staging, lock or check files


@pytest.mark.slow  # 37 s with the cluster's start: every Ray test runs with -m slow, to keep
# the default suite in its 10-minute budget
def test_a_ray_build_equals_the_pool_build(tmp_path, cluster, reference, capsys):
    assert main([*RESUMABLE_BUILD, "--out", str(tmp_path), "--executor", "ray",
                 "--ray-address", cluster]) == 0
    out = capsys.readouterr().out
    assert f"per machine (1): {socket.gethostname()}" in out
    assert "2 worker(s)" in out  # the cluster's 2 CPUs, one per task
    _same(tmp_path, reference)


def _ray_tasks() -> list[int]:
    """Processes running a Ray task of pano's (Ray titles them ``ray::<function>``)."""
    pids = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            if cmdline.read_bytes().startswith(b"ray::pano_job"):
                pids.append(int(cmdline.parent.name))
        except OSError:
            continue
    return pids


def _task_mid_shard(proc: subprocess.Popen, staging: Path, since: float) -> int:
    """A Ray task's process while a data file begun after ``since`` is being written."""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        fresh = [p for p in staging.glob("data/*/*.parquet.partial")
                 if p.stat().st_mtime > since]
        tasks = _ray_tasks()
        if fresh and tasks:
            return tasks[0]
        if proc.poll() is not None:
            pytest.fail(f"the build ended before a task could be killed: {proc.stderr.read()}")
        time.sleep(0.02)
    pytest.fail("no shard task seen in 60 s")


@pytest.mark.slow  # 33 s; the pool's own kill-mid-shard resume stays in the default suite
# (tests/test_resume.py)
def test_a_pool_build_resumes_on_ray_and_a_task_killed_mid_shard_is_redone(
        tmp_path, cluster, reference, capsys):
    staging = tmp_path / ".house2-trajectories.partial"
    proc = start_build(tmp_path, "--workers", "2")
    wait_mid_shard(proc, staging)
    _interrupt(proc)
    # resumed on Ray, where one of the running shard tasks is killed: Ray redoes it
    since = time.time()
    proc = start_build(tmp_path, "--executor", "ray", "--ray-address", cluster)
    os.kill(_task_mid_shard(proc, staging, since), signal.SIGKILL)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "resuming from" in out
    _same(tmp_path, reference)


@pytest.mark.slow
def test_a_ray_build_resumes_on_the_pool(tmp_path, cluster, reference, capsys):
    proc = start_build(tmp_path, "--executor", "ray", "--ray-address", cluster)
    wait_mid_shard(proc, tmp_path / ".house2-trajectories.partial", seconds=60)
    _interrupt(proc)
    assert main([*RESUMABLE_BUILD, "--out", str(tmp_path), "--workers", "2"]) == 0
    assert "resuming from" in capsys.readouterr().out
    _same(tmp_path, reference)


def _interrupt(proc: subprocess.Popen) -> None:
    """Ctrl-C the build: it stops at once, leaving no root."""
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode in (130, -signal.SIGINT), err
    assert "Traceback" not in err


def test_the_nodes_are_checked_before_any_work(cluster, tmp_path):
    with RayExecutor(cluster) as ex:
        with pytest.raises(PanoError, match=r"node \S+: no GPU here"):
            ex.check_nodes(lambda: "no GPU here")
        ex.check_nodes(lambda: None)
    config = BuildConfig(env="house2", scene_sha256=load_scene("house2").sha256)
    token = tmp_path / ".pano-check-x"
    token.write_text("x")
    assert node_problems(config, "0.1.0", str(token), "x") is None
    problem = node_problems(config, "9.9", str(tmp_path / "elsewhere" / "check"), "x")
    assert "the driver 9.9" in problem and "does not see" in problem
    stale = BuildConfig(env="house2", scene_sha256="0" * 64)
    assert "the scene changed" in node_problems(stale, "0.1.0", str(token), "x")


def test_bad_executor_options_are_one_line_before_any_work(tmp_path, capsys, monkeypatch):
    base = [*RESUMABLE_BUILD, "--out", str(tmp_path)]
    one_line_error(capsys, [*base, "--executor", "slurm"], "unknown executor 'slurm'",
                   "pool, ray")
    one_line_error(capsys, [*base, "--executor", "ray", "--workers", "2"],
                   "--workers applies to --executor pool")
    one_line_error(capsys, [*base, "--ray-address", "auto"], "apply to --executor ray")
    nobody = f"127.0.0.1:{_free_port()}"
    one_line_error(capsys, [*base, "--executor", "ray", "--ray-address", nobody],
                   f"no Ray cluster answers at {nobody}")
    one_line_error(capsys, [*base, "--executor", "ray", "--cpus-per-task", "0"],
                   "--cpus-per-task must be a positive number")
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    one_line_error(capsys, [*base, "--executor", "ray"], "pip install 'pano[ray]'")
    assert not list(tmp_path.iterdir())
