"""Figures that report training: loss and accuracy curves (of one model, or several side by
side), autoencoder reconstructions (laid out as in the paper) and a policy's confusion matrix.

matplotlib (Agg) is imported when a figure is drawn, so importing this module costs nothing.
Each function writes one PNG atomically (``pano_dataset.atomic``), so a killed run never leaves
a half-written figure under the final name, and returns its path.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pano_dataset.atomic import atomic_write

ROWS = ("original RGB", "reconstructed RGB", "original depth", "reconstructed depth")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | os.PathLike) -> Path:
    """Write ``fig`` as a PNG at ``path`` through a temporary file, and close it."""
    path = Path(path)
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"))
    finally:
        _plt().close(fig)
    return path


def training_curve(history: list[dict], path: str | os.PathLike, title: str) -> Path:
    """Train and test loss per epoch (log scale when all positive) and, when every epoch has
    ``test_accuracy``, the accuracy on a right axis; the best epoch (highest test accuracy, or
    else least test loss) is marked."""
    if not history:
        raise ValueError("history is empty")
    for key in ("epoch", "train_loss", "test_loss"):
        missing = [i for i, h in enumerate(history) if key not in h]
        if missing:
            raise ValueError(f"history entries {missing} have no {key!r}")
    with_accuracy = sum("test_accuracy" in h for h in history)
    if with_accuracy not in (0, len(history)):
        raise ValueError("test_accuracy must be in every history entry or in none")
    epochs = [h["epoch"] for h in history]
    train = np.array([h["train_loss"] for h in history], dtype=np.float64)
    test = np.array([h["test_loss"] for h in history], dtype=np.float64)
    accuracy = (
        np.array([h["test_accuracy"] for h in history], dtype=np.float64) if with_accuracy else None
    )
    best = int(np.argmax(accuracy)) if accuracy is not None else int(np.argmin(test))

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    ax.plot(epochs, train, "o-", color="tab:blue", markersize=3, label="train loss")
    ax.plot(epochs, test, "o-", color="tab:orange", markersize=3, label="test loss")
    if (train > 0).all() and (test > 0).all():
        ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss")
    ax.grid(alpha=0.3)
    handles = ax.get_legend_handles_labels()[0]
    top = ax  # the axis drawn last, which holds the legend so no line covers it
    if accuracy is not None:
        right = top = ax.twinx()
        right.plot(epochs, accuracy, "s-", color="tab:green", markersize=3, label="test accuracy")
        right.plot(epochs[best], accuracy[best], "*", color="tab:red", markersize=14)
        right.set_ylabel("test accuracy")
        handles += right.get_legend_handles_labels()[0]
        what = f"accuracy {accuracy[best]:.4f}"
    else:
        ax.plot(epochs[best], test[best], "*", color="tab:red", markersize=14)
        what = f"test loss {test[best]:.4g}"
    handles.append(
        ax.axvline(
            epochs[best],
            color="tab:red",
            linestyle="--",
            linewidth=1,
            label=f"best: epoch {epochs[best]} ({what})",
        )
    )
    top.legend(handles=handles, loc="best", fontsize="small")
    ax.set_title(title)
    return _save(fig, path)


def compare_curves(series: dict[str, list[dict]], metric: str, path: str | os.PathLike,
                   title: str) -> Path:
    """One line per model of ``metric`` (a history key, e.g. ``test_accuracy``) per epoch,
    each best epoch starred (the highest, or the least for a loss): how trainings on other data
    or settings compare."""
    if not series:
        raise ValueError("no models to draw")
    for label, history in series.items():
        if not history or any(metric not in h or "epoch" not in h for h in history):
            raise ValueError(f"{label}: not every epoch of its history has {metric!r}")
    pick = np.argmin if "loss" in metric or "mse" in metric else np.argmax
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4 + 0.25 * len(series)), layout="constrained")
    for label, history in series.items():
        epochs = [h["epoch"] for h in history]
        values = np.array([h[metric] for h in history], dtype=np.float64)
        best = int(pick(values))
        (line,) = ax.plot(epochs, values, "o-", markersize=3,
                          label=f"{label}: {values[best]:.4g} at epoch {epochs[best]}")
        ax.plot(epochs[best], values[best], "*", color=line.get_color(), markersize=14)
    ax.set_xlabel("epoch")
    ax.set_ylabel(metric.replace("_", " "))
    ax.grid(alpha=0.3)
    fig.legend(loc="outside lower center", fontsize="small")  # below: long labels cover no line
    ax.set_title(title)
    return _save(fig, path)


def reconstruction_grid(
    originals: np.ndarray, reconstructions: np.ndarray, path: str | os.PathLike, title: str
) -> Path:
    """N autoencoder inputs and outputs, one per column: original RGB above reconstructed RGB,
    then original depth above reconstructed depth (viridis). Arrays are (N, 4, H, W) in [0, 1]:
    RGB and depth scaled to [0, 1]; values outside are clipped for display."""
    originals, reconstructions = np.asarray(originals), np.asarray(reconstructions)
    if originals.ndim != 4 or originals.shape[1] != 4:
        raise ValueError(f"originals must be (N, 4, H, W), got shape {originals.shape}")
    if reconstructions.shape != originals.shape:
        raise ValueError(
            f"reconstructions have shape {reconstructions.shape}, originals {originals.shape}"
        )
    n = len(originals)
    if n == 0:
        raise ValueError("no images to draw")
    pictures = [np.clip(a.astype(np.float64), 0, 1) for a in (originals, reconstructions)]
    rows = [
        pictures[0][:, :3].transpose(0, 2, 3, 1),
        pictures[1][:, :3].transpose(0, 2, 3, 1),
        pictures[0][:, 3],
        pictures[1][:, 3],
    ]

    plt = _plt()
    height, width = originals.shape[2:]
    size = 1.6
    fig, axes = plt.subplots(
        len(ROWS),
        n,
        squeeze=False,
        layout="constrained",
        figsize=(1.2 + size * n * width / max(height, width), 0.5 + size * len(ROWS)),
    )
    for r, (label, images) in enumerate(zip(ROWS, rows, strict=True)):
        for c in range(n):
            ax = axes[r, c]
            if images.ndim == 4:
                ax.imshow(images[c], interpolation="nearest")
            else:
                ax.imshow(images[c], cmap="viridis", vmin=0, vmax=1, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
        axes[r, 0].set_ylabel(label, fontsize="small")
    fig.suptitle(title)
    return _save(fig, path)


def confusion_figure(
    matrix: Sequence[Sequence[int]], class_names: Sequence[str], path: str | os.PathLike, title: str
) -> Path:
    """A heatmap of the confusion matrix, rows the expert's action and columns the predicted
    one, coloured by the row-normalised fraction (recall per action) and labelled with the count
    and that fraction in each cell."""
    counts = np.asarray(matrix, dtype=np.int64)
    n = len(class_names)
    if counts.shape != (n, n):
        raise ValueError(f"matrix has shape {counts.shape}, expected ({n}, {n}) for the classes")
    totals = counts.sum(axis=1, keepdims=True)
    fractions = np.divide(counts, totals, out=np.zeros(counts.shape), where=totals > 0)

    plt = _plt()
    side = 1.2 + 0.9 * n
    fig, ax = plt.subplots(figsize=(side + 1.2, side), layout="constrained")
    image = ax.imshow(fractions, cmap="Blues", vmin=0, vmax=1)
    fig.colorbar(image, ax=ax, label="fraction of the expert action's row")
    for i in range(n):
        for j in range(n):
            ax.text(
                j,
                i,
                f"{counts[i, j]}\n{fractions[i, j]:.2f}",
                ha="center",
                va="center",
                fontsize="small",
                color="white" if fractions[i, j] > 0.5 else "black",
            )
    ax.set_xticks(range(n), class_names, rotation=30, ha="right")
    ax.set_yticks(range(n), class_names)
    ax.set_xlabel("predicted action")
    ax.set_ylabel("expert action")
    ax.set_title(title)
    return _save(fig, path)
