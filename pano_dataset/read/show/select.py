"""What ``pano-dataset show PATH`` pictures, read from the roots alone.

Reads the built roots (parquet through pyarrow, the manifests, the navigation map) and returns
plain data — dataclasses of numpy arrays and small lists — saying what each picture shows:
which poses, which split, which panorama views and which way each faces, which pairs and which
goal view goes with each. ``draw`` turns it into pictures without reading anything, so the
selection can be tested against the files and the drawing only has to look right.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ...errors import PanoError
from ...expert.pairs import PAIR_KINDS
from ...format.features import (
    DEPTH,
    GOAL_INDEX,
    GOAL_POSE,
    PAIR_KIND,
    REWARD,
    RGB,
    STATE,
    VIEW_INDEX,
    decode_depth,
    decode_rgb,
)
from ...format.manifest import EPISODES, read_manifest
from ...sim.simulator import PANORAMA_VIEWS
from ..info import describe, find_roots

STEP = 2 * math.pi / PANORAMA_VIEWS


@dataclass
class NavPicture:
    """The navigation map: free cells (row 0 at the top, as an image is drawn) and the
    extent ``(x0, x1, y0, y1)`` in metres."""

    free: np.ndarray  # bool (H, W)
    extent: tuple[float, float, float, float]


@dataclass
class Goals:
    """Every goal: its index (the panoramas root's episode), location and split."""

    index: np.ndarray  # int (n,)
    xy: np.ndarray  # float (n, 2), metres
    splits: list[str]


@dataclass
class Trajectories:
    """Every trajectory: its episode, split, poses (``observation.state`` in frame order) and
    the distance from its last pose to the goal."""

    episodes: np.ndarray  # int (n,)
    splits: list[str]
    poses: list[np.ndarray]  # per episode, float (frames, 3) [x, y, yaw]
    end_errors: np.ndarray  # float (n,), metres


@dataclass
class PairViews:
    """Every goal-pair frame's pose and kind (index into ``PAIR_KINDS``)."""

    poses: np.ndarray  # float (n, 3)
    kinds: np.ndarray  # int (n,)


@dataclass
class Panorama:
    """One goal's 8 views in view order, with the heading each faces."""

    goal: int
    split: str
    views: np.ndarray  # int (8,), the stored view.index
    headings: np.ndarray  # float (8,), radians, the views' observation.state yaw
    images: np.ndarray  # uint8 (8, H, W, 3)


@dataclass
class Pair:
    """One goal pair: the current view and the goal's panorama view nearest it in heading."""

    episode: int
    frame: int
    kind: str  # a PAIR_KINDS name
    label: int  # the stored label: 1 at the goal
    pose: np.ndarray  # float (3,), the current view's pose
    distance: float  # metres from the goal location
    goal: int
    goal_view: int  # the goal's view nearest in heading to the current view
    image: np.ndarray  # uint8 (H, W, 3), the current view
    goal_image: np.ndarray | None  # the goal view, None without the panoramas root


@dataclass
class Views:
    """Autoencoder views: where they are in the root, their poses, RGB and depth."""

    episodes: np.ndarray  # int (n,)
    frames: np.ndarray  # int (n,), frame_index within the episode
    poses: np.ndarray  # float (n, 3)
    images: np.ndarray  # uint8 (n, H, W, 3)
    depth: np.ndarray  # uint16 (n, H, W), millimetres


@dataclass
class Selection:
    """Everything the pictures of one environment show; a field is None when its kind was not
    built."""

    env: str
    navmap: NavPicture
    goals: Goals | None
    trajectories: Trajectories | None
    autoencoder: np.ndarray | None  # float (n, 3), every autoencoder view's pose
    pair_views: PairViews | None
    panoramas: list[Panorama] | None
    pairs: list[Pair] | None
    views: Views | None
    rejections: dict[str, dict[str, int]]  # kind -> reason -> rejected candidates
    info: list[dict]  # ``info.describe`` of each root


def _episodes(root: Path) -> dict[str, np.ndarray]:
    """The root's episode table (``pano/episodes.parquet``), column by column."""
    t = pq.read_table(root / EPISODES)
    return {name: t[name].to_numpy(zero_copy_only=False) for name in t.column_names}


def _frames(root: Path, columns: list[str], where: list[tuple] | None = None) -> pa.Table:
    """Columns of the frames matching the pyarrow filter ``where`` (all when None), in the
    data files' order."""
    return pa.concat_tables(pq.read_table(p, columns=columns, filters=where)
                            for p in sorted((root / "data").rglob("*.parquet")))


def _in_episodes(episodes) -> list[tuple]:
    return [("episode_index", "in", [int(e) for e in episodes])]


def _vectors(t: pa.Table, name: str) -> np.ndarray:
    values = np.stack(t[name].to_numpy(zero_copy_only=False)).astype(np.float64)
    return values.reshape(len(values), -1)


def _ints(t: pa.Table, name: str) -> np.ndarray:
    """A shape-(1,) int feature (or an index column) as an int array."""
    return _vectors(t, name)[:, 0].astype(np.int64)


def _rgb(t: pa.Table) -> np.ndarray:
    return np.stack([decode_rgb(b) for b in t[RGB].combine_chunks().field("bytes").to_pylist()])


def _depth(t: pa.Table) -> np.ndarray:
    return np.stack([decode_depth(b) for b in t[DEPTH].combine_chunks().field("bytes").to_pylist()])


def navmap(root: Path) -> NavPicture:
    """The root's navigation map, read as every ROS map_server map is (``scenes.rosmap``)."""
    from ...scenes.rosmap import classify, read_yaml

    path = root / "pano" / "scene" / "navmap.yaml"
    fields = read_yaml(path)
    free = classify(path, fields)[0][::-1]
    res, (x0, y0) = fields["resolution"], fields["origin"]
    h, w = free.shape
    return NavPicture(free, (x0, x0 + w * res, y0, y0 + h * res))


def goals(roots: dict[str, Path]) -> Goals | None:
    """The goals, from the first of the kinds that record them."""
    for kind in ("panoramas", "trajectories", "goal_pairs"):
        if kind in roots:
            rows = _episodes(roots[kind])
            index, first = np.unique(rows["goal_index"], return_index=True)
            return Goals(index.astype(np.int64),
                         np.stack([rows["goal_x"][first], rows["goal_y"][first]], axis=1),
                         [str(s) for s in rows["split"][first]])
    return None


def trajectories(root: Path) -> Trajectories:
    """Every trajectory's poses, in episode order, with its split and end error."""
    t = _frames(root, [STATE, "episode_index", "frame_index"])
    ep = _ints(t, "episode_index")
    order = np.lexsort((_ints(t, "frame_index"), ep))
    states, ep = _vectors(t, STATE)[order], ep[order]
    episodes, starts = np.unique(ep, return_index=True)
    rows = _episodes(root)
    row = {int(e): k for k, e in enumerate(rows["episode_index"])}
    at = [row[int(e)] for e in episodes]
    return Trajectories(episodes, [str(rows["split"][k]) for k in at],
                        np.split(states, starts[1:]), rows["end_error"][at].astype(np.float64))


def poses(root: Path) -> np.ndarray:
    """Every frame's pose (``observation.state``), in the data files' order."""
    return _vectors(_frames(root, [STATE]), STATE)


def pair_views(root: Path) -> PairViews:
    """Every goal-pair frame's pose and kind."""
    t = _frames(root, [STATE, PAIR_KIND])
    return PairViews(_vectors(t, STATE), _ints(t, PAIR_KIND))


def panoramas(root: Path, per_split: int = 3) -> list[Panorama]:
    """The 8 views of the first ``per_split`` goals of each split, in view order."""
    rows = _episodes(root)
    picks = [(int(e), split) for split in ("train", "test")
             for e in rows["episode_index"][rows["split"] == split][:per_split]]
    t = _frames(root, [RGB, STATE, VIEW_INDEX,
                       "episode_index"], _in_episodes(g for g, _ in picks))
    ep, view, yaw, images = (_ints(t, "episode_index"), _ints(t, VIEW_INDEX),
                             _vectors(t, STATE)[:, 2], _rgb(t))
    strips = []
    for g, split in picks:
        rows_g = np.flatnonzero(ep == g)
        rows_g = rows_g[np.argsort(view[rows_g])]
        strips.append(Panorama(g, split, view[rows_g], yaw[rows_g], images[rows_g]))
    return strips


def nearest_view(yaw: float, view0_yaw: float) -> int:
    """The panorama view (view k faces ``view0_yaw + k x 45 deg``) nearest in heading to
    ``yaw``."""
    return round((yaw - view0_yaw) / STEP) % PANORAMA_VIEWS


def pairs(root: Path, panoramas_root: Path | None, per_kind: int = 4) -> list[Pair]:
    """The first ``per_kind`` pairs of each kind, each with the goal's view nearest in heading
    (its image read from the panoramas root when there is one)."""
    index = _frames(root, [PAIR_KIND, "episode_index", "frame_index"])  # small columns
    kind = _ints(index, PAIR_KIND)
    picks = [int(k) for name in range(len(PAIR_KINDS))
             for k in np.flatnonzero(kind == name)[:per_kind]]
    wanted = [(index["episode_index"][k].as_py(), index["frame_index"][k].as_py())
              for k in picks]
    t = _frames(root, [RGB, STATE, GOAL_POSE, GOAL_INDEX,
                       REWARD, PAIR_KIND, "episode_index", "frame_index"],
                _in_episodes(sorted({e for e, _ in wanted})))
    where = {key: k for k, key in enumerate(zip(t["episode_index"].to_pylist(),
                                                t["frame_index"].to_pylist(), strict=True))}
    t = t.take([where[key] for key in wanted])
    state, goal_pose = _vectors(t, STATE), _vectors(t, GOAL_POSE)
    goal, label, kind = _ints(t, GOAL_INDEX), _ints(t, REWARD), _ints(t, PAIR_KIND)
    goal_view = [nearest_view(s[2], g[2]) for s, g in zip(state, goal_pose, strict=True)]
    goal_images: dict[tuple[int, int], np.ndarray] = {}
    if panoramas_root is not None:
        p = _frames(panoramas_root, [RGB, GOAL_INDEX, VIEW_INDEX],
                    _in_episodes(sorted(set(goal.tolist()))))
        goal_images = {(g, v): img for g, v, img in zip(
            _ints(p, GOAL_INDEX).tolist(), _ints(p, VIEW_INDEX).tolist(), _rgb(p),
            strict=True)}
    images = _rgb(t)
    return [Pair(e, f, PAIR_KINDS[kind[k]], int(label[k]), state[k],
                 math.hypot(*(state[k, :2] - goal_pose[k, :2])), int(goal[k]), goal_view[k],
                 images[k], goal_images.get((int(goal[k]), goal_view[k])))
            for k, (e, f) in enumerate(wanted)]


def views(root: Path, n: int = 12) -> Views:
    """The first ``n`` views of the autoencoder root's first episode."""
    first = int(_episodes(root)["episode_index"].min())
    t = _frames(root, [RGB, DEPTH, STATE,
                       "episode_index", "frame_index"],
                [("episode_index", "=", first), ("frame_index", "<", n)])
    t = t.take(np.argsort(_ints(t, "frame_index"), kind="stable"))
    images = _rgb(t)
    return Views(_ints(t, "episode_index"), _ints(t, "frame_index"),
                 _vectors(t, STATE), images, _depth(t))


def rejections(roots: dict[str, Path]) -> dict[str, dict[str, int]]:
    """Each kind's rejected candidates by reason, for the kinds that rejected any."""
    out = {}
    for kind, root in roots.items():
        reasons = ((read_manifest(root) or {}).get("counts", {}).get("rejections")) or {}
        if reasons:
            out[kind] = dict(reasons)
    return out


def select(env: str, roots: dict[str, Path]) -> Selection:
    """What the pictures of ``env`` show, from its roots (kind -> root)."""
    traj, pano = roots.get("trajectories"), roots.get("panoramas")
    auto, pair = roots.get("autoencoder"), roots.get("goal_pairs")
    return Selection(
        env=env, navmap=navmap(next(iter(roots.values()))), goals=goals(roots),
        trajectories=trajectories(traj) if traj else None,
        autoencoder=poses(auto) if auto else None,
        pair_views=pair_views(pair) if pair else None,
        panoramas=panoramas(pano) if pano else None,
        pairs=pairs(pair, pano) if pair else None,
        views=views(auto) if auto else None,
        rejections=rejections(roots), info=[describe(r) for r in roots.values()])


def environments(path: Path) -> dict[str, dict[str, Path]]:
    """The roots under ``path`` (a root or a folder of roots) by environment, then kind."""
    by_env: dict[str, dict[str, Path]] = collections.defaultdict(dict)
    for root in find_roots(path):
        m = read_manifest(root)
        if m is None:
            raise PanoError(f"{root}: no pano/manifest.json: not a finished pano build")
        by_env[m["env"]][m["kind"]] = root
    return dict(sorted(by_env.items()))
