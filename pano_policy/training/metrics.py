"""Numbers that report a trained network: classification and goal-checker reports, PSNR, and
Markdown tables of them.

numpy only (no torch), so a report is computed from saved predictions anywhere. Every report is
a plain dict of Python numbers (JSON-ready), and undefined ratios are 0.0 or None, never NaN.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def _indices(name: str, values: np.ndarray, size: int, what: str) -> np.ndarray:
    """``values`` as a 1-D int64 array, checked to be indices in ``range(size)``."""
    values = np.asarray(values)
    if values.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {values.shape}")
    if values.size and not np.issubdtype(values.dtype, np.integer):
        raise ValueError(f"{name} must hold integer {what} indices, got dtype {values.dtype}")
    values = values.astype(np.int64)
    bad = (values < 0) | (values >= size)
    if bad.any():
        raise ValueError(f"{name} holds {values[bad][0]}, outside range({size}) of the {what}s")
    return values


def _same_length(**arrays: np.ndarray) -> int:
    """The common length of ``arrays``, which must be non-empty and equal."""
    lengths = {name: len(a) for name, a in arrays.items()}
    if len(set(lengths.values())) != 1:
        raise ValueError(f"lengths differ: {lengths}")
    count = next(iter(lengths.values()))
    if count == 0:
        raise ValueError("nothing to report: the arrays are empty")
    return count


def _ratio(num: int, den: int) -> float:
    return num / den if den else 0.0


def classification_report(
    labels: np.ndarray, predictions: np.ndarray, class_names: Sequence[str]
) -> dict:
    """Accuracy, the confusion matrix (rows: true class, columns: predicted) and each class's
    precision, recall and support, for class indices in ``range(len(class_names))``."""
    n = len(class_names)
    if n == 0:
        raise ValueError("class_names is empty")
    labels = _indices("labels", labels, n, "class")
    predictions = _indices("predictions", predictions, n, "class")
    count = _same_length(labels=labels, predictions=predictions)
    confusion = np.zeros((n, n), dtype=np.int64)
    np.add.at(confusion, (labels, predictions), 1)
    correct = np.diag(confusion)
    support, predicted = confusion.sum(axis=1), confusion.sum(axis=0)
    per_class = {
        name: {
            "precision": _ratio(int(correct[i]), int(predicted[i])),
            "recall": _ratio(int(correct[i]), int(support[i])),
            "support": int(support[i]),
        }
        for i, name in enumerate(class_names)
    }
    return {
        "accuracy": int(correct.sum()) / count,
        "count": count,
        "confusion": confusion.tolist(),
        "per_class": per_class,
    }


def binary_report(
    labels: np.ndarray,
    probabilities: np.ndarray,
    kinds: np.ndarray,
    kind_names: Sequence[str],
    threshold: float = 0.5,
) -> dict:
    """The goal checker's accuracy, precision and recall of label 1 (predicted where
    ``probabilities > threshold``), and its accuracy on each kind of pair, so a weak kind
    (say hard negatives) shows even when the overall accuracy is high. A kind absent from the
    data has count 0 and accuracy None."""
    labels = np.asarray(labels)
    probabilities = np.asarray(probabilities, dtype=np.float64)
    if labels.ndim != 1 or probabilities.ndim != 1:
        raise ValueError(
            f"labels and probabilities must be 1-D, got shapes {labels.shape} "
            f"and {probabilities.shape}"
        )
    if not np.isin(labels, (0, 1)).all():
        raise ValueError("labels must be 0 or 1")
    if not ((probabilities >= 0) & (probabilities <= 1)).all():
        raise ValueError("probabilities must lie in [0, 1] (and not be NaN)")
    kinds = _indices("kinds", kinds, len(kind_names), "kind")
    count = _same_length(labels=labels, probabilities=probabilities, kinds=kinds)
    truth = labels.astype(bool)
    predicted = probabilities > threshold
    right = predicted == truth
    true_pos = int((predicted & truth).sum())
    by_kind = {}
    for i, name in enumerate(kind_names):
        mine = kinds == i
        n = int(mine.sum())
        by_kind[name] = {"accuracy": int(right[mine].sum()) / n if n else None, "count": n}
    return {
        "accuracy": int(right.sum()) / count,
        "precision": _ratio(true_pos, int(predicted.sum())),
        "recall": _ratio(true_pos, int(truth.sum())),
        "count": count,
        "threshold": float(threshold),
        "by_kind": by_kind,
    }


def psnr(mse: float, peak: float = 1.0) -> float:
    """Peak signal-to-noise ratio in dB of a mean squared error on values in ``[0, peak]``
    (how reconstructions are usually compared); inf for a perfect one."""
    if not mse >= 0:
        raise ValueError(f"mse must be >= 0, got {mse}")
    if not peak > 0:
        raise ValueError(f"peak must be > 0, got {peak}")
    if mse == 0:
        return math.inf
    return 10 * math.log10(peak**2 / mse)


def _cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, float | np.floating):
        return f"{value:.4f}"
    return str(value).replace("|", "\\|").replace("\n", " ")


def markdown_table(rows: list[dict], columns: Sequence[str]) -> str:
    """A GitHub Markdown table of ``rows`` with one column per key in ``columns`` (floats to 4
    decimals; a missing key or None is an empty cell)."""
    if not columns:
        raise ValueError("columns is empty")
    lines = [
        "| " + " | ".join(_cell(c) for c in columns) + " |",
        "|" + "---|" * len(columns),
    ]
    lines += ["| " + " | ".join(_cell(row.get(c)) for c in columns) + " |" for row in rows]
    return "\n".join(lines) + "\n"
