"""``pano-dataset show PATH``: pictures of built datasets, read from their files alone.

Per environment found under PATH: the map with the trajectories (train and test goals
marked), autoencoder views and pair locations; panorama strips; a grid of labelled pairs; a
grid of autoencoder views; the build's rejection statistics and episode lengths; and a
Markdown summary (the ``info`` table and the rejections). Nothing needs the scene or the
simulator, so it works on a copy of the roots on any machine.
"""

from __future__ import annotations

import collections
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..errors import PanoError
from ..expert.pairs import PAIR_KINDS
from ..format.manifest import EPISODES, read_manifest
from .info import describe, find_roots, table

SPLIT_COLOURS = {"train": "tab:blue", "test": "tab:orange"}
PAIR_COLOURS = {"positive": "tab:green", "hard_negative": "tab:red", "easy_negative": "0.45"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _episodes(root: Path):
    return pq.read_table(root / EPISODES).to_pandas()


def _frames(root: Path, columns: list[str], episodes: list[int] | None = None) -> pa.Table:
    """Columns of the frames of ``episodes`` (all when None), in order."""
    filters = None if episodes is None else [("episode_index", "in", list(episodes))]
    return pa.concat_tables(pq.read_table(p, columns=columns, filters=filters)
                            for p in sorted((root / "data").rglob("*.parquet")))


def _vectors(t: pa.Table, name: str) -> np.ndarray:
    values = np.stack(t[name].to_numpy(zero_copy_only=False)).astype(np.float64)
    return values.reshape(len(values), -1)


def _rgb(t: pa.Table) -> list[np.ndarray]:
    import cv2

    return [cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
            for b in t["observation.images.rgb"].combine_chunks().field("bytes").to_pylist()]


def _depth(t: pa.Table) -> np.ndarray:
    d = t["observation.depth"].combine_chunks()
    if isinstance(d.type, pa.ExtensionType):
        d = d.storage
    n = len(t)
    return np.asarray(d.flatten().flatten().flatten()).reshape(n, -1)


def _map(root: Path) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """The root's navigation map picture and its extent in metres, read as every ROS
    map_server map is (``scenes.rosmap``)."""
    from ..scenes.rosmap import classify, read_yaml

    path = root / "pano" / "scene" / "navmap.yaml"
    fields = read_yaml(path)
    free = classify(path, fields)[0][::-1]  # row 0 at the top, as imshow draws it
    res, (x0, y0) = fields["resolution"], fields["origin"]
    h, w = free.shape
    picture = np.where(free[..., None], (245, 245, 240), (40, 40, 40)).astype(np.uint8)
    return picture, (x0, x0 + w * res, y0, y0 + h * res)


def _dot(n: int) -> float:
    """Marker area for ``n`` points: visible when few, not a blot when many."""
    return float(np.clip(3000 / max(n, 1), 1.5, 12))


def _goals(roots: dict[str, Path]):
    for kind in ("panoramas", "trajectories", "goal_pairs"):
        if kind in roots:
            rows = _episodes(roots[kind])
            return rows.drop_duplicates("goal_index").set_index("goal_index").sort_index()
    return None


def plot_map(env: str, roots: dict[str, Path], out: Path) -> Path:
    """The map with every trajectory (by split), the goals (train dots, test stars), the
    autoencoder views and the pair locations (by kind)."""
    plt = _plt()
    picture, extent = _map(next(iter(roots.values())))
    panels = [k for k in ("trajectories", "autoencoder", "goal_pairs") if k in roots] or ["map"]
    aspect = (extent[1] - extent[0]) / max(extent[3] - extent[2], 1e-9)
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels) * min(1.8, aspect), 6.5),
                             dpi=110, squeeze=False)
    goals = _goals(roots)
    for ax, panel in zip(axes[0], panels, strict=True):
        ax.imshow(picture, extent=extent, interpolation="nearest")
        if panel == "trajectories":
            t = _frames(roots[panel], ["observation.state", "episode_index"])
            xy, ep = _vectors(t, "observation.state")[:, :2], t["episode_index"].to_numpy()
            rows = _episodes(roots[panel])
            cuts = np.flatnonzero(np.diff(ep)) + 1
            for e, seg in zip(np.unique(ep), np.split(xy, cuts), strict=True):
                ax.plot(seg[:, 0], seg[:, 1], lw=0.6, alpha=0.5,
                        color=SPLIT_COLOURS[rows["split"][e]])
            ax.set_title(f"{len(rows):,} trajectories (blue train, orange test)", fontsize=9)
        elif panel == "autoencoder":
            xy = _vectors(_frames(roots[panel], ["observation.state"]), "observation.state")
            ax.scatter(xy[:, 0], xy[:, 1], s=_dot(len(xy)), color="tab:purple", alpha=0.5, lw=0)
            ax.set_title(f"{len(xy):,} autoencoder views", fontsize=9)
        elif panel == "goal_pairs":
            t = _frames(roots[panel], ["observation.state", "pair.kind"])
            xy, kind = _vectors(t, "observation.state"), _vectors(t, "pair.kind")[:, 0]
            for k, name in enumerate(PAIR_KINDS):
                sel = kind == k
                ax.scatter(xy[sel, 0], xy[sel, 1], s=_dot(len(xy)), lw=0, alpha=0.6,
                           color=PAIR_COLOURS[name], label=name.replace("_", " "))
            ax.legend(loc="upper right", fontsize=7, markerscale=4)
            ax.set_title(f"{len(xy):,} goal-pair views by kind", fontsize=9)
        if goals is not None:
            for split, marker in (("train", "o"), ("test", "*")):
                g = goals[goals["split"] == split]
                ax.scatter(g["goal_x"], g["goal_y"], marker=marker, s=70 if marker == "*" else 14,
                           color="black" if split == "train" else "gold", edgecolors="black",
                           linewidths=0.5, zorder=3, label=f"{split} goals ({len(g)})")
            if panel != "goal_pairs":
                ax.legend(loc="upper right", fontsize=7)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.suptitle(f"{env}: goals and data on the navigation map", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / f"{env}-map.png")


def plot_panoramas(env: str, root: Path, out: Path, per_split: int = 3) -> Path:
    """8-view strips of the first goals of each split."""
    plt = _plt()
    rows = _episodes(root)
    picks = [g for split in ("train", "test")
             for g in rows.index[rows["split"] == split][:per_split]]
    t = _frames(root, ["observation.images.rgb", "episode_index"], picks)
    images, ep = _rgb(t), t["episode_index"].to_numpy()
    fig, axes = plt.subplots(len(picks), 8, figsize=(12, 1.6 * len(picks)), dpi=110,
                             squeeze=False)
    for r, g in enumerate(picks):
        views = [images[k] for k in np.flatnonzero(ep == g)]
        for v, ax in enumerate(axes[r]):
            ax.imshow(views[v])
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(f"view {v} (+{45 * v}°)", fontsize=8)
        axes[r][0].set_ylabel(f"goal {g}\n{rows['split'][g]}", fontsize=8)
    fig.suptitle(f"{env}: goal panoramas (first {per_split} train and test goals)", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / f"{env}-panoramas.png")


def plot_pairs(env: str, pairs: Path, panoramas: Path | None, out: Path, per_kind: int = 4
               ) -> Path:
    """Labelled pairs: the goal's panorama view nearest the current view's heading (when the
    panoramas root is there) beside the current view, with kind, label and distance;
    ``per_kind`` pairs of each kind."""
    plt = _plt()
    index = _frames(pairs, ["pair.kind", "episode_index", "frame_index"])  # small columns
    kind = _vectors(index, "pair.kind")[:, 0].astype(int)
    picks = [int(k) for name in range(len(PAIR_KINDS))
             for k in np.flatnonzero(kind == name)[:per_kind]]
    wanted = [(index["episode_index"][k].as_py(), index["frame_index"][k].as_py())
              for k in picks]
    t = _frames(pairs, ["observation.images.rgb", "observation.state", "goal.pose",
                        "goal.index", "episode_index", "frame_index"],
                sorted({e for e, _ in wanted}))
    where = {key: k for k, key in enumerate(zip(t["episode_index"].to_pylist(),
                                                t["frame_index"].to_pylist(), strict=True))}
    sub = t.take([where[key] for key in wanted])
    current, state, goal = _rgb(sub), _vectors(sub, "observation.state"), _vectors(sub, "goal.pose")
    goal_index = _vectors(sub, "goal.index")[:, 0].astype(int)
    goal_views = {}
    if panoramas is not None:
        p = _frames(panoramas, ["observation.images.rgb", "goal.index", "view.index"],
                    sorted(set(goal_index)))
        for img, g, v in zip(_rgb(p), _vectors(p, "goal.index")[:, 0],
                             _vectors(p, "view.index")[:, 0], strict=True):
            goal_views[int(g), int(v)] = img
    cols = 4
    n_rows = math.ceil(len(picks) / (cols // 2))
    fig, axes = plt.subplots(n_rows, cols, figsize=(2.2 * cols, 2.4 * n_rows), dpi=110,
                             squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for k in range(len(picks)):
        r, c = divmod(k, cols // 2)
        d = math.hypot(*(state[k, :2] - goal[k, :2]))
        name = PAIR_KINDS[kind[picks[k]]]
        a_goal, a_cur = axes[r][2 * c], axes[r][2 * c + 1]
        view = round((state[k, 2] - goal[k, 2]) / (math.pi / 4)) % 8  # nearest heading
        if (goal_index[k], view) in goal_views:
            a_goal.imshow(goal_views[goal_index[k], view])
        a_goal.set_title(f"goal {goal_index[k]}, view {view}", fontsize=7)
        a_cur.imshow(current[k])
        a_cur.set_title(f"{name.replace('_', ' ')} (label {int(name == 'positive')})\n"
                        f"{d:.2f} m from the goal", fontsize=7, color=PAIR_COLOURS[name])
    fig.suptitle(f"{env}: goal pairs (the goal's view nearest in heading | the current view)",
                 fontsize=10)
    fig.tight_layout()
    return _save(fig, out / f"{env}-pairs.png")


def plot_views(env: str, root: Path, out: Path, n: int = 12) -> Path:
    """The first ``n`` autoencoder views, RGB above depth."""
    plt = _plt()
    t = _frames(root, ["observation.images.rgb", "observation.depth", "episode_index"], [0])
    t = t.slice(0, n)
    images, depth = _rgb(t), _depth(t)
    cols = min(6, len(images))
    rows = math.ceil(len(images) / cols)
    fig, axes = plt.subplots(2 * rows, cols, figsize=(1.9 * cols, 3.8 * rows), dpi=110,
                             squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    side = images[0].shape[0]
    for k, (img, d) in enumerate(zip(images, depth, strict=True)):
        r, c = divmod(k, cols)
        axes[2 * r][c].imshow(img)
        axes[2 * r + 1][c].imshow(d.reshape(side, side), cmap="viridis", vmin=0, vmax=6000)
    fig.suptitle(f"{env}: autoencoder views (RGB, depth 0-6 m)", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / f"{env}-autoencoder.png")


def plot_statistics(env: str, roots: dict[str, Path], out: Path) -> Path:
    """Rejected candidates by reason per kind, and the episode lengths of the trajectories."""
    plt = _plt()
    manifests = {k: read_manifest(r) or {} for k, r in roots.items()}
    rejected = {k: m.get("counts", {}).get("rejections", {}) for k, m in manifests.items()}
    panels = [k for k, v in rejected.items() if v] + (["lengths"] if "trajectories" in roots
                                                      else [])
    fig, axes = plt.subplots(1, max(1, len(panels)), figsize=(5.5 * max(1, len(panels)), 3.8),
                             dpi=110, squeeze=False)
    if not panels:
        axes[0][0].text(0.5, 0.5, "no candidate was rejected", ha="center", va="center")
        axes[0][0].axis("off")
    for ax, panel in zip(axes[0], panels, strict=False):
        if panel == "lengths":
            rows = _episodes(roots["trajectories"])
            ax.hist(rows["num_frames"], bins=30, color="tab:blue")
            ax.set_xlabel("frames per trajectory")
            ax.set_title(f"trajectories: median {rows['num_frames'].median():.0f} frames, "
                         f"end error p95 {100 * rows['end_error'].quantile(0.95):.1f} cm",
                         fontsize=9)
            continue
        reasons = sorted(rejected[panel].items(), key=lambda kv: -kv[1])
        ax.barh([r for r, _ in reasons][::-1], [v for _, v in reasons][::-1], color="tab:gray")
        ax.set_xlabel("rejected candidates")
        ax.tick_params(axis="y", labelsize=7)
        ax.set_title(f"{panel}: {sum(v for _, v in reasons):,} rejected", fontsize=9)
    fig.suptitle(f"{env}: what the build rejected", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / f"{env}-statistics.png")


def summary_markdown(env: str, roots: dict[str, Path], out: Path) -> Path:
    """The ``info`` table and every kind's rejections, as Markdown."""
    lines = [f"# {env}", "", table([describe(r) for r in roots.values()]), ""]
    for kind, root in roots.items():
        counts = (read_manifest(root) or {}).get("counts", {})
        reasons = counts.get("rejections") or {}
        if reasons:
            lines += [f"## {kind}: rejected candidates", "", "| reason | count |", "|---|---|",
                      *(f"| {r} | {v:,} |" for r, v in sorted(reasons.items())), ""]
    path = out / f"{env}-summary.md"
    path.write_text("\n".join(lines))
    return path


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    _plt().close(fig)
    return path


def show_dataset(path: Path, out: Path | None = None) -> list[Path]:
    """Every picture of every environment built under ``path`` (a root or a folder of
    roots), written to ``out`` (default: ``<env>-show/``, the first env's name)."""
    by_env: dict[str, dict[str, Path]] = collections.defaultdict(dict)
    for root in find_roots(path):
        m = read_manifest(root)
        if m is None:
            raise PanoError(f"{root}: no pano/manifest.json: not a finished pano build")
        by_env[m["env"]][m["kind"]] = root
    out = out or Path(f"{min(by_env)}-show")
    written = []
    for env, roots in sorted(by_env.items()):
        written.append(plot_map(env, roots, out))
        if "panoramas" in roots:
            written.append(plot_panoramas(env, roots["panoramas"], out))
        if "goal_pairs" in roots:
            written.append(plot_pairs(env, roots["goal_pairs"], roots.get("panoramas"), out))
        if "autoencoder" in roots:
            written.append(plot_views(env, roots["autoencoder"], out))
        written.append(plot_statistics(env, roots, out))
        written.append(summary_markdown(env, roots, out))
    return written

