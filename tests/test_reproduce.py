"""``pipelines/reproduce.py`` end to end on the tiny preset: build, train, evaluate (expert,
LOC, no-LOC) and the report, each stage found up to date when run again; the ablation; and
``pipelines/comparison.py``'s Table III beside ours (a tiny PPO run, a method not trained)."""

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


@pytest.mark.slow  # 19 s: with -m slow, to keep the default suite in its 10-minute budget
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
    report = json.loads((tmp_path / "out" / "ablation.json").read_text())
    assert set(report["accuracy"]) == {"1h1g", "5h8g", "5h8g-done"}
    assert all(0 <= a <= 1 for a in report["accuracy"].values())


def test_the_comparison_table_has_the_papers_rows_ours_and_what_is_not_trained(tiny_models,
                                                                                tmp_path):
    import importlib.util

    from pano_policy.cli import main

    data, shared = tiny_models
    models = tmp_path / "models"  # a PPO run goes in: not into the session's models
    shutil.copytree(shared, models)
    assert main(["baseline", "train", "--method", "ppo", "--env", "house2", "--data", str(data),
                 "--out", str(models), "--steps", "128", "--envs", "1", "--eval-every",
                 "100000", "--eval-episodes", "1", "--eval-max-steps", "60",
                 "--no-progress"]) == 0
    spec = importlib.util.spec_from_file_location("comparison",
                                                  ROOT / "pipelines" / "comparison.py")
    comparison = importlib.util.module_from_spec(spec)
    sys.modules["comparison"] = comparison  # its dataclasses look their module up
    spec.loader.exec_module(comparison)
    argv = ["--env", "house2", "--episodes", "2", "--max-steps", "30", "--workers", "1",
            "--data", str(data), "--models", str(models), "--evals", str(tmp_path / "evals"),
            "--out", str(tmp_path / "out"), "--no-progress"]
    assert comparison.main(argv) == 0
    table = (tmp_path / "out" / "comparison.md").read_text()
    for paper in ("0.2570", "0.3705", "0.6650", "0.5600", "0.2275", "8.853", "0.8715"):
        assert paper in table  # Table III's rows, the navigator's averages
    assert "| house2 | PPO | true position (≤ 0.5 m, like LOC) | 128 frames" in table
    assert "| house2 | Ours (LOC) |" in table and "| house2 | Ours (no LOC) |" in table
    assert "evaluated (2 ep.)" in table
    ac = next(line for line in table.splitlines() if "actor-critic" in line)
    assert "not trained" in ac and "baseline train --method actor-critic" in ac
    assert "not installable here" in next(line for line in table.splitlines()
                                          if "RTABMap" in line)
    saved = json.loads((tmp_path / "out" / "comparison.json").read_text())
    rows = {r["method"]: r for r in saved["rows"]}
    assert rows["ppo"]["summary"]["success"]["n"] == 2 and rows["actor-critic"]["summary"] is None
    assert rows["ppo"]["models"]["ppo"]["frames"] == 128
    assert (tmp_path / "out" / "curves.png").is_file() and "![learning curves]" in table
