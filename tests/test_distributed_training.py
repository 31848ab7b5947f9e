"""Data-parallel ``pano-policy train``: two CPU processes launched as docs/models.md says
(``torchrun --standalone --nproc_per_node 2``) train the three tiny models; the main process
alone computes the caches, prints, shows bars and writes one folder per model, and the test
metrics match the single-process run's (``tiny_models``) within the documented tolerance; an
interrupted two-process run resumes."""

import contextlib
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pano_policy.training.loop import batches

BIN = Path(sys.executable).parent
MODELS = ("pano_autoencoder", "pano_nav", "pano_goal_checker")
LOSS_TOLERANCE = 0.10
"""Relative, on test losses and MSE (docs/models.md: a change of seed moves them more)."""
ACCURACY_TOLERANCE = 0.05
"""Absolute, on test accuracies."""
LEROBOT_LINE = "Loading weights from local directory"  # from_pretrained's print, every process


def _torchrun(logs: Path, *args: str) -> list[str]:
    return [str(BIN / "torchrun"), "--standalone", "--nproc_per_node", "2", "--log-dir",
            str(logs), "--redirects", "3", str(BIN / "pano-policy"), "train", "--env", "house2",
            "--preset", "tiny", "--device", "cpu", *args]


def _env(cache: Path) -> dict[str, str]:
    return {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1",
            "PANO_CACHE_DIR": str(cache)}


def _rank_logs(logs: Path) -> list[dict[str, str]]:
    """Each process's stdout and stderr, as torchrun's ``--redirects`` kept them."""
    (attempt,) = logs.glob("*/attempt_0")
    return [{s: (attempt / str(rank) / f"{s}.log").read_text() for s in ("stdout", "stderr")}
            for rank in (0, 1)]


@pytest.fixture(scope="module")
def two_processes(tiny_models, tmp_path_factory):
    """The three models trained by two processes from the tiny build, with a fresh cache:
    (models root, cache, per-rank logs)."""
    data, _ = tiny_models
    tmp = tmp_path_factory.mktemp("two-processes")
    out, cache = tmp / "models", tmp / "cache"
    result = subprocess.run(_torchrun(tmp / "logs", "--model", "all", "--data", str(data),
                                      "--out", str(out)),
                            env=_env(cache), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    return out, cache, _rank_logs(tmp / "logs")


def _ours(stdout: str) -> list[str]:
    """The lines pano printed."""
    return [ln for ln in stdout.splitlines() if ln.strip() and ln != LEROBOT_LINE]


def _metrics(out: Path, name: str) -> dict:
    return json.loads((out / "pano" / f"house2-{name}" / "metrics.json").read_text())


def test_every_process_takes_the_same_batches_as_one_process():
    for n, size, world in [(101, 32, 2), (97, 8, 3), (65, 32, 2), (6, 4, 2), (33, 32, 1)]:
        whole = list(batches(np.arange(n), size, np.random.default_rng(0)))
        shared = list(batches(np.arange(n), size, np.random.default_rng(0), world))
        assert [b.tolist() for b in shared] == [b.tolist() for b in whole
                                                if len(b) >= 2 * world]
        shares = [[b[rank::world] for b in shared] for rank in range(world)]
        assert len({len(s) for s in shares}) == 1  # as many steps on every process
        assert min(len(part) for s in shares for part in s) >= 2
        assert sorted(np.concatenate([p for s in shares for p in s])) == sorted(
            np.concatenate(shared))
    for n in (33, 34):  # one process, as before: shuffled batches, a lone example dropped
        order = np.random.default_rng(0).permutation(n)
        assert [b.tolist() for b in batches(np.arange(n), 32, np.random.default_rng(0))] == [
            c.tolist() for c in (order[:32], order[32:]) if len(c) > 1]


def test_one_folder_per_model_written_by_the_main_process_and_it_loads(two_processes):
    from pano_policy.policies.loading import load_model

    out, _, _ = two_processes
    assert sorted(p.name for p in (out / "pano").iterdir()) == sorted(
        f"house2-{m}" for m in MODELS)
    assert not [p for p in out.rglob("*") if p.is_file() and ".work" in p.parts]
    for name in MODELS:
        folder = out / "pano" / f"house2-{name}"
        assert json.loads((folder / "training.json").read_text())["processes"] == 2
        model = load_model(folder, name)
        assert not model.training


def test_only_the_main_process_prints_shows_bars_and_fills_the_caches(two_processes):
    _, cache, (main, other) = two_processes
    assert main["stdout"].count("epoch 1/") == 3 and main["stdout"].count(": written") == 3
    assert "decode house2-autoencoder" in main["stderr"]
    assert "embed house2-trajectories" in main["stderr"]
    assert not _ours(other["stdout"])
    for bar in ("decode ", "embed ", "epoch "):
        assert bar not in other["stderr"], other["stderr"][-2000:]
    # one cache per dataset, complete: trajectories, goal pairs and panoramas
    assert len(list((cache / "embeddings").iterdir())) == 3
    assert not list(cache.rglob("*.partial"))


def test_the_test_metrics_match_one_process_within_the_tolerance(two_processes, tiny_models):
    _, one = tiny_models
    two, _, _ = two_processes
    for name in MODELS:
        a, b = _metrics(one, name), _metrics(two, name)
        for key in ("test_mse", "test_accuracy"):
            if key in a["test"]:
                x, y = a["test"][key], b["test"][key]
                limit = LOSS_TOLERANCE * x if key == "test_mse" else ACCURACY_TOLERANCE
                assert abs(x - y) <= limit, (name, key, x, y)
        x, y = a["history"][-1]["test_loss"], b["history"][-1]["test_loss"]
        assert abs(x - y) <= LOSS_TOLERANCE * x, (name, "last test_loss", x, y)
        assert len(a["history"]) == len(b["history"])


def test_two_processes_resume_an_interrupted_training(two_processes, tiny_models, tmp_path):
    data, _ = tiny_models
    models, cache, _ = two_processes
    args = ["--model", "nav", "--data", str(data), "--out", str(tmp_path / "out"),
            "--autoencoder", str(models / "pano" / "house2-pano_autoencoder"), "--epochs", "400",
            "--no-progress"]
    # no --redirects: the processes' lines come through torchrun's stdout
    launch = [a for a in _torchrun(tmp_path / "logs", *args) if a not in ("--redirects", "3")]
    proc = subprocess.Popen(launch, env=_env(cache), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        for line in proc.stdout:
            if line.startswith("epoch 3/"):  # printed once that checkpoint is whole
                break
        proc.send_signal(signal.SIGINT)  # torchrun stops both processes
        proc.communicate(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    work = tmp_path / "out" / ".work" / "pano"
    done = max(int(p.name.split("-")[1]) for p in work.glob("*/epoch-*")
               if not p.name.endswith(".partial"))
    assert 3 <= done < 400 and not (tmp_path / "out" / "pano").exists()
    args[args.index("400")] = str(done + 2)
    result = subprocess.run(_torchrun(tmp_path / "logs2", *args), env=_env(cache),
                            capture_output=True, text=True, timeout=300)
    main, other = _rank_logs(tmp_path / "logs2")
    assert result.returncode == 0, main["stderr"][-2000:]
    assert f"resuming after epoch {done}" in main["stdout"] and not _ours(other["stdout"])
    history = _metrics(tmp_path / "out", "pano_nav")["history"]
    assert [h["epoch"] for h in history] == list(range(1, done + 3))
    assert not list(work.glob("*"))
