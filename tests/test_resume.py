"""Interrupted builds resume from their finished shards and end equal to an uninterrupted
build; two builds never write into the same root at once."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import RESUMABLE_BUILD as ARGS
from helpers import children, start_build, wait_mid_shard

from pano_dataset.build.kinds import KINDS
from pano_dataset.build.run import _interrupts
from pano_dataset.build.staging import locked
from pano_dataset.cli import main


def content(root: Path) -> str:
    return json.loads((root / "pano" / "manifest.json").read_text())["content_sha256"]


@pytest.fixture
def reference(resumable_reference) -> Path:
    """The same build, never interrupted."""
    return resumable_reference


# a Ctrl-C'd or killed build resumes as one whose worker was killed does (the same shard
# records): those run with -m slow (26 s each), to keep the default suite in its budget
@pytest.mark.parametrize("how", ["kill a worker", pytest.param("ctrl-c", marks=pytest.mark.slow),
                                 pytest.param("kill the build", marks=pytest.mark.slow)])
def test_an_interrupted_build_resumes_and_equals_an_uninterrupted_one(tmp_path, reference,
                                                                      capsys, how):
    proc = start_build(tmp_path, "--workers", "2")
    staging = tmp_path / ".house2-trajectories.partial"
    wait_mid_shard(proc, staging)
    if how == "kill a worker":
        os.kill(children(proc.pid)[0], signal.SIGKILL)
    else:
        proc.send_signal(signal.SIGINT if how == "ctrl-c" else signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    # Ctrl-C: exit 130, or (rarely, when the interrupt lands while the interpreter is already
    # on its way out) killed by SIGINT itself; a shell reports both as 130
    expected = {"kill a worker": {2}, "ctrl-c": {130, -signal.SIGINT},
                "kill the build": {-signal.SIGKILL}}[how]
    assert proc.returncode in expected, err
    assert "Traceback" not in err
    if how == "kill a worker":
        assert "worker process died" in err and "run the same command again" in err
    # nothing looks finished: no root, and every file in the staging folder is either a
    # finished shard's or still has its .partial name
    assert not (tmp_path / "house2-trajectories").exists()
    finished = [json.loads(p.read_text()) for p in (staging / "pano/shards").glob("*.json")]
    assert finished
    listed = {rel for r in finished for rel in r["files"]}
    for path in staging.rglob("*"):
        rel = path.relative_to(staging).as_posix()
        if path.is_file() and rel.startswith(("data/", "raw/")):
            assert rel in listed or rel.endswith(".partial"), rel
    time.sleep(0.2)  # a killed build's workers die with it (PR_SET_PDEATHSIG): let them go
    capsys.readouterr()
    assert main([*ARGS, "--out", str(tmp_path), "--workers", "1"]) == 0
    assert f"resuming from {len(finished)} finished shard(s)" in capsys.readouterr().out
    for kind in KINDS:  # every kind equals the uninterrupted build's
        assert content(tmp_path / f"house2-{kind}") == content(reference / f"house2-{kind}")
    assert not staging.exists() and not list(tmp_path.glob(".*"))


def test_a_second_build_into_the_same_root_is_refused(tmp_path):
    root = tmp_path / "house2-trajectories"
    with locked([root]):  # as a running build holds it
        result = subprocess.run([sys.executable, "-m", "pano_dataset.cli", *ARGS, "--out",
                                 str(tmp_path)], capture_output=True, text=True)
        assert result.returncode == 2
        assert "another build is writing" in result.stderr and str(root) in result.stderr
        assert f"pid {os.getpid()}" in result.stderr
        assert "Traceback" not in result.stderr
        assert not root.exists() and not (tmp_path / ".house2-trajectories.partial").exists()
    assert not list(tmp_path.glob(".*.lock"))


def test_a_staging_folder_of_another_config_is_not_resumed(tmp_path, reference, capsys):
    staging = tmp_path / ".house2-trajectories.partial"
    (staging / "pano").mkdir(parents=True)
    (staging / "pano" / "build.json").write_text(json.dumps({"config_sha256": "other"}))
    (staging / "data").mkdir()
    (staging / "data" / "stale.parquet").write_text("from another build")
    assert main([*ARGS, "--out", str(tmp_path)]) == 0
    assert "resuming" not in capsys.readouterr().out
    assert content(tmp_path / "house2-trajectories") == content(
        reference / "house2-trajectories")


class _InterruptedWhileCollected:
    """An object whose ``__del__`` takes a Ctrl-C: Python cannot raise it from there."""

    def __del__(self):
        signal.raise_signal(signal.SIGINT)


class _FailsWhileCollected:
    def __del__(self):
        raise ValueError("not an interrupt")


def test_a_ctrl_c_python_cannot_raise_is_remembered_and_prints_no_traceback(monkeypatch):
    seen = []
    monkeypatch.setattr(sys, "unraisablehook", lambda info: seen.append(info.exc_type))
    hook = sys.unraisablehook
    with _interrupts() as interrupted:
        _InterruptedWhileCollected()  # collected at once: the interrupt lands in __del__
        assert interrupted.is_set()
        _FailsWhileCollected()  # any other exception still reaches the hook before ours
    assert seen == [ValueError]
    assert sys.unraisablehook is hook  # put back
