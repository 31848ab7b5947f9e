"""``pipelines/reproduce.py`` end to end on the tiny preset: build, train, evaluate (expert,
LOC, no-LOC) and the report, each stage found up to date when run again."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _reproduce(data, models, tmp_path):
    cmd = [sys.executable, str(ROOT / "pipelines" / "reproduce.py"), "--env", "house2",
           "--preset", "tiny", "--episodes", "2", "--max-steps", "300", "--workers", "1",
           "--data", str(data), "--models", str(models), "--evals", str(tmp_path / "evals"),
           "--out", str(tmp_path / "report")]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path)


def test_reproduce_runs_every_stage_and_writes_the_report(tiny_models, tmp_path):
    data, models = tiny_models
    result = _reproduce(data, models, tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    report = (tmp_path / "report" / "report.md").read_text()
    assert "| house2 (2 ep.) | no-loc |" in report and "| house2 (2 ep.) | loc |" in report
    assert "0.9875" in report  # the paper's house2 no-LOC success beside ours
    assert "pano-dataset build --env house2 --preset tiny" in report
    assert (tmp_path / "report" / "house2-navigator-no-loc.png").is_file()
    saved = json.loads((tmp_path / "report" / "report.json").read_text())
    assert saved["results"]["house2"]["expert"]["summary"]["success"]["value"] == 1.0
    again = _reproduce(data, models, tmp_path)
    assert again.returncode == 0, again.stderr[-3000:]
    # the three models and the three evaluations
    assert (again.stdout + again.stderr).count("up to date") >= 6


@pytest.mark.slow
def test_the_ablation_trains_and_evaluates_each_row(tiny_models, tmp_path):
    data, shared = tiny_models
    models = tmp_path / "models"  # it trains more policies: not into the session's models
    shutil.copytree(shared, models)
    cmd = [sys.executable, str(ROOT / "pipelines" / "ablation.py"), "--env", "house2",
           "--preset", "tiny", "--episodes", "1", "--max-steps", "30", "--workers", "1",
           "--policies", "1h1g", "5h8g", "5h8g-done", "--data", str(data), "--models",
           str(models), "--evals", str(tmp_path / "evals"), "--out", str(tmp_path / "out")]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    table = (tmp_path / "out" / "ablation.md").read_text()
    for row in ("| 1h1g (navigator-loc-1h1g) |", "| 5h8g (navigator-loc) |",
                "| 5h8g-done (navigator-policy-done) |"):
        assert row in table
    assert "0.8847" in table and "not SPL as the paper defines it" in table
