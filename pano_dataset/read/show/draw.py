"""The pictures of ``pano-dataset show PATH``, drawn from a ``select.Selection`` alone.

matplotlib only: every value drawn was chosen (and is tested) in ``select``; nothing here reads
a file. Each function writes one file into ``out`` and returns its path.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ...expert.pairs import PAIR_KINDS
from ..info import table

if TYPE_CHECKING:  # annotations only: drawing needs neither pyarrow nor the roots
    from .select import Selection

SPLIT_COLOURS = {"train": "tab:blue", "test": "tab:orange"}
PAIR_COLOURS = {"positive": "tab:green", "hard_negative": "tab:red", "easy_negative": "0.45"}
FREE, BLOCKED = (245, 245, 240), (40, 40, 40)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    _plt().close(fig)
    return path


def _dot(n: int) -> float:
    """Marker area for ``n`` points: visible when few, not a blot when many."""
    return float(np.clip(3000 / max(n, 1), 1.5, 12))


def _bare(ax) -> None:
    ax.set_xticks([])
    ax.set_yticks([])


def draw_map(sel: Selection, out: Path) -> Path:
    """The map with every trajectory (by split), the goals (train dots, test stars), the
    autoencoder views and the pair views (by kind), one panel per kind present."""
    plt = _plt()
    picture = np.where(sel.navmap.free[..., None], FREE, BLOCKED).astype(np.uint8)
    extent = sel.navmap.extent
    layers = {"trajectories": sel.trajectories, "autoencoder": sel.autoencoder,
              "goal_pairs": sel.pair_views}
    panels = [k for k, v in layers.items() if v is not None] or ["map"]
    aspect = (extent[1] - extent[0]) / max(extent[3] - extent[2], 1e-9)
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels) * min(1.8, aspect), 6.5),
                             dpi=110, squeeze=False)
    for ax, panel in zip(axes[0], panels, strict=True):
        ax.imshow(picture, extent=extent, interpolation="nearest")
        if panel == "trajectories":
            tr = sel.trajectories
            for poses, split in zip(tr.poses, tr.splits, strict=True):
                ax.plot(poses[:, 0], poses[:, 1], lw=0.6, alpha=0.5, color=SPLIT_COLOURS[split])
            ax.set_title(f"{len(tr.poses):,} trajectories (blue train, orange test)", fontsize=9)
        elif panel == "autoencoder":
            xy = sel.autoencoder
            ax.scatter(xy[:, 0], xy[:, 1], s=_dot(len(xy)), color="tab:purple", alpha=0.5, lw=0)
            ax.set_title(f"{len(xy):,} autoencoder views", fontsize=9)
        elif panel == "goal_pairs":
            xy, kinds = sel.pair_views.poses, sel.pair_views.kinds
            for k, name in enumerate(PAIR_KINDS):
                at = kinds == k
                ax.scatter(xy[at, 0], xy[at, 1], s=_dot(len(xy)), lw=0, alpha=0.6,
                           color=PAIR_COLOURS[name], label=name.replace("_", " "))
            ax.legend(loc="upper right", fontsize=7, markerscale=4)
            ax.set_title(f"{len(xy):,} goal-pair views by kind", fontsize=9)
        if sel.goals is not None:
            splits = np.array(sel.goals.splits)
            for split, marker in (("train", "o"), ("test", "*")):
                g = sel.goals.xy[splits == split]
                ax.scatter(g[:, 0], g[:, 1], marker=marker, s=70 if marker == "*" else 14,
                           color="black" if split == "train" else "gold", edgecolors="black",
                           linewidths=0.5, zorder=3, label=f"{split} goals ({len(g)})")
            if panel != "goal_pairs":
                ax.legend(loc="upper right", fontsize=7)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.suptitle(f"{sel.env}: goals and data on the navigation map", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / f"{sel.env}-map.png")


def draw_panoramas(sel: Selection, out: Path) -> Path:
    """One strip per selected goal: its views in view order, each titled with its heading
    relative to view 0."""
    plt = _plt()
    strips = sel.panoramas
    cols = max(len(p.views) for p in strips)
    fig, axes = plt.subplots(len(strips), cols, figsize=(1.5 * cols, 1.6 * len(strips)), dpi=110,
                             squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for r, p in enumerate(strips):
        turn = np.rint(np.degrees(p.headings - p.headings[0]) % 360).astype(int) % 360
        for c, (view, image) in enumerate(zip(p.views, p.images, strict=True)):
            ax = axes[r][c]
            ax.axis("on")
            _bare(ax)
            ax.imshow(image)
            ax.set_title(f"view {view} (+{turn[c]}°)", fontsize=7)
        axes[r][0].set_ylabel(f"goal {p.goal}\n{p.split}", fontsize=8)
    fig.suptitle(f"{sel.env}: goal panoramas (first train and test goals)", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / f"{sel.env}-panoramas.png")


def draw_pairs(sel: Selection, out: Path) -> Path:
    """Labelled pairs: the goal's view nearest in heading beside the current view, with kind,
    label and distance."""
    plt = _plt()
    cols = 4
    n_rows = max(1, math.ceil(len(sel.pairs) / (cols // 2)))
    fig, axes = plt.subplots(n_rows, cols, figsize=(2.2 * cols, 2.4 * n_rows), dpi=110,
                             squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for k, pair in enumerate(sel.pairs):
        r, c = divmod(k, cols // 2)
        a_goal, a_cur = axes[r][2 * c], axes[r][2 * c + 1]
        if pair.goal_image is not None:
            a_goal.imshow(pair.goal_image)
        a_goal.set_title(f"goal {pair.goal}, view {pair.goal_view}", fontsize=7)
        a_cur.imshow(pair.image)
        a_cur.set_title(f"{pair.kind.replace('_', ' ')} (label {pair.label})\n"
                        f"{pair.distance:.2f} m from the goal", fontsize=7,
                        color=PAIR_COLOURS[pair.kind])
    fig.suptitle(f"{sel.env}: goal pairs (the goal's view nearest in heading | the current view)",
                 fontsize=10)
    fig.tight_layout()
    return _save(fig, out / f"{sel.env}-pairs.png")


def draw_views(sel: Selection, out: Path) -> Path:
    """The selected autoencoder views, RGB above depth (0-6 m)."""
    plt = _plt()
    v = sel.views
    cols = max(1, min(6, len(v.images)))
    rows = max(1, math.ceil(len(v.images) / cols))
    fig, axes = plt.subplots(2 * rows, cols, figsize=(1.9 * cols, 3.8 * rows), dpi=110,
                             squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for k, (image, depth) in enumerate(zip(v.images, v.depth, strict=True)):
        r, c = divmod(k, cols)
        axes[2 * r][c].imshow(image)
        axes[2 * r + 1][c].imshow(depth, cmap="viridis", vmin=0, vmax=6000)
    fig.suptitle(f"{sel.env}: autoencoder views (RGB, depth 0-6 m)", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / f"{sel.env}-autoencoder.png")


def draw_statistics(sel: Selection, out: Path) -> Path:
    """Rejected candidates by reason per kind, and the trajectories' lengths."""
    plt = _plt()
    panels = list(sel.rejections) + (["lengths"] if sel.trajectories is not None else [])
    fig, axes = plt.subplots(1, max(1, len(panels)), figsize=(5.5 * max(1, len(panels)), 3.8),
                             dpi=110, squeeze=False)
    if not panels:
        axes[0][0].text(0.5, 0.5, "no candidate was rejected", ha="center", va="center")
        axes[0][0].axis("off")
    for ax, panel in zip(axes[0], panels, strict=False):
        if panel == "lengths":
            tr = sel.trajectories
            lengths = [len(p) for p in tr.poses]
            ax.hist(lengths, bins=30, color="tab:blue")
            ax.set_xlabel("frames per trajectory")
            ax.set_title(f"trajectories: median {np.median(lengths):.0f} frames, end error p95 "
                         f"{100 * np.quantile(tr.end_errors, 0.95):.1f} cm", fontsize=9)
            continue
        reasons = sorted(sel.rejections[panel].items(), key=lambda kv: -kv[1])
        ax.barh([r for r, _ in reasons][::-1], [v for _, v in reasons][::-1], color="tab:gray")
        ax.set_xlabel("rejected candidates")
        ax.tick_params(axis="y", labelsize=7)
        ax.set_title(f"{panel}: {sum(v for _, v in reasons):,} rejected", fontsize=9)
    fig.suptitle(f"{sel.env}: what the build rejected", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / f"{sel.env}-statistics.png")


def write_summary(sel: Selection, out: Path) -> Path:
    """The ``info`` table and every kind's rejections, as Markdown."""
    lines = [f"# {sel.env}", "", table(sel.info), ""]
    for kind, reasons in sel.rejections.items():
        lines += [f"## {kind}: rejected candidates", "", "| reason | count |", "|---|---|",
                  *(f"| {r} | {v:,} |" for r, v in sorted(reasons.items())), ""]
    path = out / f"{sel.env}-summary.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    return path


def draw(sel: Selection, out: Path) -> list[Path]:
    """Every picture of one environment, and its summary: the map, the panoramas, pairs and
    autoencoder views where those kinds were built, the statistics and the Markdown."""
    written = [draw_map(sel, out)]
    if sel.panoramas:
        written.append(draw_panoramas(sel, out))
    if sel.pairs:
        written.append(draw_pairs(sel, out))
    if sel.views is not None and len(sel.views.images):
        written.append(draw_views(sel, out))
    written += [draw_statistics(sel, out), write_summary(sel, out)]
    return written
