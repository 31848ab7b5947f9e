"""``pano-dataset show PATH``: pictures of built datasets, read from their files alone.

Per environment found under PATH: the map with the trajectories (train and test goals
marked), autoencoder views and pair locations; panorama strips; a grid of labelled pairs; a
grid of autoencoder views; the build's rejection statistics and episode lengths; and a
Markdown summary (the ``info`` table and the rejections). Nothing needs the scene or the
simulator, so it works on a copy of the roots on any machine.

Two steps: ``select`` reads the roots into plain data (what is shown, tested against the
files) and ``draw`` draws that data (matplotlib, reads nothing).
"""

from __future__ import annotations

from pathlib import Path

from . import draw, select


def show_dataset(path: Path, out: Path | None = None) -> list[Path]:
    """Every picture of every environment built under ``path`` (a root or a folder of
    roots), written to ``out`` (default: ``<env>-show/``, the first env's name)."""
    envs = select.environments(path)
    out = out or Path(f"{next(iter(envs))}-show")
    return [p for env, roots in envs.items() for p in draw.draw(select.select(env, roots), out)]
