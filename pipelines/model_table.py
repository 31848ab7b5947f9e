"""The test metrics of trained models beside the paper's, as a Markdown table.

    python pipelines/model_table.py ~/.cache/pano/models [more model roots ...]
    python pipelines/model_table.py ROOT_A ROOT_B --curves curves.png   # and their test curves

Reads every model folder (``metrics.json`` + ``training.json``) below the roots given and
prints one row per model: its datasets' goals and trajectories, the split, the test metric
(the autoencoder's MSE and PSNR, the policy's action accuracy beside always-forward, the goal
checker's accuracy, precision, recall and per-kind accuracy), the paper's figure for it, the
best epoch and the training time. ``--curves PNG`` draws the test accuracy per epoch of every
policy and goal checker among them (``--metric`` another history key) in one figure.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

PAPER = {"pano_nav": "0.91 (avg)", "pano_goal_checker": "0.95 (avg)", "pano_autoencoder": "—"}


def _label(row: dict) -> str:
    """A row's model name and the data it was trained on: two roots often hold the same name."""
    counts = [f"{row[key]:,} {key}" for key in ("goals", "trajectories") if row[key] != ""]
    return (f"{row['model']} ({', '.join([*counts, row['split'] + ' split'])}; "
            f"{row['lr']} learning rate)")


def _row(folder: Path) -> dict:
    metrics = json.loads((folder / "metrics.json").read_text())
    record = json.loads((folder / "training.json").read_text())
    test, history = metrics["test"], metrics["history"]
    data = record["datasets"]
    goals = data.get("panoramas", {}).get("episodes", "")
    traj = data.get("trajectories", {}).get("episodes", "")
    kind = record["type"]
    if kind == "pano_autoencoder":
        metric = f"MSE {test['test_mse']:.4f}, PSNR {test['test_psnr_db']:.1f} dB"
    elif kind == "pano_nav":
        metric = (f"accuracy **{test['test_accuracy']:.3f}** (always forward "
                  f"{test.get('always_forward', float('nan')):.3f})")
    else:
        k = test["by_kind"]
        metric = (f"accuracy **{test['test_accuracy']:.3f}**, precision "
                  f"{test['test_precision']:.3f}, recall {test['test_recall']:.3f} (positive "
                  f"{k['positive']['accuracy']:.3f}, hard neg. {k['hard_negative']['accuracy']:.3f}"
                  f", easy neg. {k['easy_negative']['accuracy']:.3f})")
    seconds = sum(h.get("seconds", 0) for h in history)
    return {"model": folder.name, "goals": goals, "trajectories": traj,
            "split": record["split"], "lr": record["schedule"].get("lr_schedule", "constant"),
            "test": metric, "paper": PAPER[kind],
            "best epoch": f"{test['best_epoch']} / {len(history)}",
            "time": f"{seconds / 60:.1f} min", "history": history}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("roots", nargs="+", type=Path)
    ap.add_argument("--curves", type=Path, help="also draw the models' test curves in this PNG")
    ap.add_argument("--metric", default="test_accuracy",
                    help="the history key --curves draws (default test_accuracy)")
    args = ap.parse_args()
    from pano_policy.training.metrics import markdown_table

    folders = sorted({m.parent for root in args.roots for m in root.rglob("metrics.json")
                      if (m.parent / "training.json").is_file()})
    rows = [_row(f) for f in folders]
    print(markdown_table(rows, ["model", "goals", "trajectories", "split", "test", "paper",
                                "best epoch", "time"]))
    if args.curves:
        from pano_policy.training import figures

        labels = [_label(row) for row in rows]
        series = {}
        for folder, label, row in zip(folders, labels, rows, strict=True):
            if all(args.metric in epoch for epoch in row["history"]):
                series[f"{label} [{folder}]" if labels.count(label) > 1 else label] = row["history"]
        if not series:
            raise SystemExit(f"model_table.py: no model's history has {args.metric!r}")
        title = args.metric.replace("_", " ") + " per epoch"
        print(f"wrote {figures.compare_curves(series, args.metric, args.curves, title)}")


if __name__ == "__main__":
    main()
