"""Training reports: the metrics against small examples worked by hand, their refusals of
mismatched input, and that each figure is a readable PNG written without leftovers."""

import math

import numpy as np
import pytest
from matplotlib import image

from pano_policy.training import figures
from pano_policy.training.metrics import (
    binary_report,
    classification_report,
    markdown_table,
    psnr,
)

ACTIONS = ["forward", "left", "right", "stop"]
KINDS = ["positive", "hard_negative", "easy_negative"]


def test_classification_report_matches_the_hand_count():
    labels = np.array([0, 0, 0, 1, 1, 2, 2, 2, 2])
    predictions = np.array([0, 0, 1, 1, 2, 2, 2, 0, 0])
    report = classification_report(labels, predictions, ACTIONS)
    assert report["confusion"] == [[2, 1, 0, 0], [0, 1, 1, 0], [2, 0, 2, 0], [0, 0, 0, 0]]
    assert all(type(v) is int for row in report["confusion"] for v in row)
    assert report["count"] == 9
    assert report["accuracy"] == pytest.approx(5 / 9)
    per = report["per_class"]
    assert per["forward"] == pytest.approx({"precision": 2 / 4, "recall": 2 / 3, "support": 3})
    assert per["left"] == pytest.approx({"precision": 1 / 2, "recall": 1 / 2, "support": 2})
    assert per["right"] == pytest.approx({"precision": 2 / 3, "recall": 2 / 4, "support": 4})
    # never true, never predicted: both ratios undefined, reported as 0.0
    assert per["stop"] == {"precision": 0.0, "recall": 0.0, "support": 0}


def test_classification_report_undefined_recall_is_zero_not_nan():
    report = classification_report(np.array([0, 0]), np.array([0, 1]), ["a", "b"])
    assert report["accuracy"] == 0.5
    assert report["per_class"]["a"] == {"precision": 1.0, "recall": 0.5, "support": 2}
    assert report["per_class"]["b"] == {"precision": 0.0, "recall": 0.0, "support": 0}


def _pairs():
    labels = np.array([1, 1, 1, 1, 0, 0, 0, 0, 0])
    probabilities = np.array([0.9, 0.8, 0.4, 0.5, 0.6, 0.2, 0.05, 0.1, 0.3])
    kinds = np.array([0, 0, 0, 0, 1, 1, 1, 2, 2])
    return labels, probabilities, kinds


def test_binary_report_matches_the_hand_count():
    report = binary_report(*_pairs(), KINDS)
    # predicted 1: 0.9, 0.8, 0.6 (0.5 is not above the threshold)
    assert report["count"] == 9
    assert report["threshold"] == 0.5
    assert report["accuracy"] == pytest.approx(6 / 9)
    assert report["precision"] == pytest.approx(2 / 3)
    assert report["recall"] == pytest.approx(2 / 4)
    by_kind = report["by_kind"]
    assert list(by_kind) == KINDS
    assert by_kind["positive"] == pytest.approx({"accuracy": 2 / 4, "count": 4})
    assert by_kind["hard_negative"] == pytest.approx({"accuracy": 2 / 3, "count": 3})
    assert by_kind["easy_negative"] == pytest.approx({"accuracy": 1.0, "count": 2})


def test_binary_report_threshold_and_absent_kinds():
    report = binary_report(*_pairs(), KINDS, threshold=0.45)
    assert report["accuracy"] == pytest.approx(7 / 9)
    assert report["precision"] == pytest.approx(3 / 4)
    assert report["recall"] == pytest.approx(3 / 4)
    assert report["by_kind"]["positive"] == pytest.approx({"accuracy": 3 / 4, "count": 4})

    only_negatives = binary_report(np.zeros(2), np.array([0.1, 0.2]), np.array([2, 2]), KINDS)
    assert only_negatives["by_kind"]["positive"] == {"accuracy": None, "count": 0}
    assert only_negatives["by_kind"]["hard_negative"] == {"accuracy": None, "count": 0}
    assert only_negatives["by_kind"]["easy_negative"] == {"accuracy": 1.0, "count": 2}
    # nothing predicted and nothing true: precision and recall undefined, reported as 0.0
    assert only_negatives["precision"] == 0.0 and only_negatives["recall"] == 0.0


def test_psnr():
    assert psnr(0.01) == 20.0
    assert psnr(0.0) == math.inf
    assert psnr(255**2 * 0.001, peak=255) == pytest.approx(30.0)
    with pytest.raises(ValueError, match="mse"):
        psnr(-1.0)


def test_markdown_table():
    rows = [{"model": "policy", "accuracy": 0.123456, "count": 12}, {"model": "a|b"}]
    lines = ["| model | accuracy | count |", "|---|---|---|", "| policy | 0.1235 | 12 |"]
    lines.append("| a\\|b |  |  |")
    assert markdown_table(rows, ["model", "accuracy", "count"]) == "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: classification_report(np.array([0, 1]), np.array([0]), ["a", "b"]), "lengths"),
        (lambda: classification_report(np.array([0, 2]), np.array([0, 1]), ["a", "b"]), "range"),
        (lambda: classification_report(np.array([0.0]), np.array([0]), ["a"]), "integer"),
        (lambda: classification_report(np.array([], int), np.array([], int), ["a"]), "empty"),
        (lambda: binary_report(np.array([0, 1]), np.array([0.3]), np.array([0, 1]), KINDS),
         "lengths"),
        (lambda: binary_report(np.array([0, 1]), np.array([0.3, 0.6]), np.array([0]), KINDS),
         "lengths"),
        (lambda: binary_report(np.array([0, 2]), np.array([0.3, 0.6]), np.array([0, 1]), KINDS),
         "0 or 1"),
        (lambda: binary_report(np.array([0, 1]), np.array([0.3, 1.6]), np.array([0, 1]), KINDS),
         r"\[0, 1\]"),
        (lambda: binary_report(np.array([0, 1]), np.array([0.3, 0.6]), np.array([0, 3]), KINDS),
         "range"),
        (lambda: markdown_table([], []), "columns"),
    ],
)  # fmt: skip
def test_bad_input_is_refused(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def _written(tmp_path, path):
    """The PNG at ``path``, checked to be the only file the figure left in ``tmp_path``."""
    assert sorted(p for p in tmp_path.rglob("*") if p.is_file()) == [path]
    picture = image.imread(path)
    assert picture.ndim == 3 and min(picture.shape[:2]) >= 100
    assert picture.std() > 0  # something was drawn
    return picture


@pytest.mark.parametrize("with_accuracy", [False, True])
def test_training_curve(tmp_path, with_accuracy):
    history = [
        {"epoch": e, "train_loss": 1.0 / e, "test_loss": 1.0 / e + 0.1 * (e == 3)}
        for e in range(1, 6)
    ]
    if with_accuracy:
        for h in history:
            h["test_accuracy"] = 0.5 + 0.05 * h["epoch"]
    path = tmp_path / "out" / "curve.png"
    assert figures.training_curve(history, path, "policy") == path
    _written(tmp_path, path)


def test_training_curve_refuses_partial_accuracy(tmp_path):
    history = [
        {"epoch": 1, "train_loss": 1.0, "test_loss": 1.0, "test_accuracy": 0.5},
        {"epoch": 2, "train_loss": 0.5, "test_loss": 0.6},
    ]
    with pytest.raises(ValueError, match="test_accuracy"):
        figures.training_curve(history, tmp_path / "curve.png", "policy")
    with pytest.raises(ValueError, match="test_loss"):
        figures.training_curve([{"epoch": 1, "train_loss": 1.0}], tmp_path / "c.png", "policy")
    assert list(tmp_path.iterdir()) == []


def test_compare_curves(tmp_path):
    def history(top):
        return [{"epoch": e, "test_accuracy": top - 0.1 / e, "test_loss": 1.0 / e}
                for e in range(1, 6)]

    path = tmp_path / "curves.png"
    series = {"1,400 trajectories": history(0.85), "7,000 trajectories": history(0.88)}
    assert figures.compare_curves(series, "test_accuracy", path, "policy") == path
    _written(tmp_path, path)
    with pytest.raises(ValueError, match="no models"):
        figures.compare_curves({}, "test_accuracy", tmp_path / "none.png", "policy")
    with pytest.raises(ValueError, match="b: not every epoch"):
        figures.compare_curves({"a": history(0.8), "b": [{"epoch": 1}]}, "test_accuracy",
                               tmp_path / "bad.png", "policy")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curves.png"]


def test_reconstruction_grid(tmp_path):
    rng = np.random.default_rng(0)
    originals = rng.random((3, 4, 16, 16))
    reconstructions = np.clip(originals + rng.normal(0, 0.1, originals.shape), -0.2, 1.2)
    path = tmp_path / "grid.png"
    assert figures.reconstruction_grid(originals, reconstructions, path, "autoencoder") == path
    picture = _written(tmp_path, path)
    assert picture.shape[0] > picture.shape[1]  # four rows of three columns: taller than wide
    with pytest.raises(ValueError, match="shape"):
        figures.reconstruction_grid(originals, reconstructions[:2], path, "autoencoder")
    with pytest.raises(ValueError, match="N, 4, H, W"):
        figures.reconstruction_grid(originals[:, :3], reconstructions[:, :3], path, "x")


def test_confusion_figure(tmp_path):
    labels, predictions = np.array([0, 0, 1, 2, 2]), np.array([0, 1, 1, 2, 0])
    matrix = classification_report(labels, predictions, ACTIONS)["confusion"]
    path = tmp_path / "confusion.png"
    assert figures.confusion_figure(matrix, ACTIONS, path, "policy") == path
    _written(tmp_path, path)
    with pytest.raises(ValueError, match="shape"):
        figures.confusion_figure(matrix, ACTIONS[:3], path, "policy")
