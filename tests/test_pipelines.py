"""Every pipeline in pipelines/ still runs against the package as it is: its --help starts
(its imports resolve, its arguments parse)."""

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

PIPELINES = sorted((Path(__file__).parent.parent / "pipelines").glob("*.py"))


@pytest.fixture(scope="module")
def helps() -> dict[Path, subprocess.CompletedProcess]:
    """Every pipeline's ``--help``, run a process per core at once: each spends its seconds
    importing torch and lerobot on one core."""
    def run(script: Path) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, str(script), "--help"], capture_output=True,
                              text=True, timeout=120)

    with ThreadPoolExecutor(os.cpu_count() or 1) as pool:
        return dict(zip(PIPELINES, pool.map(run, PIPELINES), strict=True))


@pytest.mark.parametrize("script", PIPELINES, ids=[p.stem for p in PIPELINES])
def test_a_pipeline_starts(script, helps):
    out = helps[script]
    assert out.returncode == 0, out.stderr[-2000:]
    assert "usage" in out.stdout.lower() or "python pipelines/" in out.stdout
