"""Every pipeline in pipelines/ still runs against the package as it is: its --help starts
(its imports resolve, its arguments parse)."""

import subprocess
import sys
from pathlib import Path

import pytest

PIPELINES = sorted((Path(__file__).parent.parent / "pipelines").glob("*.py"))


@pytest.mark.parametrize("script", PIPELINES, ids=[p.stem for p in PIPELINES])
def test_a_pipeline_starts(script):
    out = subprocess.run([sys.executable, str(script), "--help"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "usage" in out.stdout.lower() or "python pipelines/" in out.stdout
