"""Turn a scene's boxes into one textured triangle mesh (OBJ + MTL + atlas PNG) on disk.

One mesh with one atlas texture is what keeps TinyRenderer fast: its cost grows with every
body in the scene. OBJ files are what both pybullet renderers (TinyRenderer and EGL) load with
their textures. Files are written under a cache folder keyed by the scene hash, atomically.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..atomic import atomic_write
from ..paths import cache_dir
from .spec import Scene
from .textures import build_atlas

# face -> (normal axis, normal sign, (u axis, u sign), (v axis, v sign)); u x v = normal
_FACES = {
    "+x": (0, 1, (1, 1), (2, 1)), "-x": (0, -1, (1, -1), (2, 1)),
    "+y": (1, 1, (0, -1), (2, 1)), "-y": (1, -1, (0, 1), (2, 1)),
    "+z": (2, 1, (0, 1), (1, 1)), "-z": (2, -1, (1, 1), (0, 1)),
}
_NORMALS = list(_FACES)


def _split(length: float, period: float) -> list[tuple[float, float]]:
    """Cut [0, length] into pieces of at most ``period`` (period <= 0: one stretched piece)."""
    if period <= 0:
        return [(0.0, length)]
    n = max(1, math.ceil(length / period - 1e-6))
    return [(k * period, min((k + 1) * period, length)) for k in range(n)]


def scene_mesh(scene: Scene, rects: np.ndarray) -> tuple[np.ndarray, ...]:
    """Triangles of the visible box faces, textured from the atlas rectangles ``rects``.

    Returns vertices (N, 3), UVs into the atlas (N, 2), a normal index per vertex (N,) into
    ``_NORMALS`` and triangles (M, 3).
    """
    verts, uvs, normals, tris = [], [], [], []
    for box in scene.boxes:
        lo, hi = np.array(box.lo), np.array(box.hi)
        u0, v0, u1, v1 = rects[box.material]
        for k in range(0, len(box.faces), 2):
            name = box.faces[k:k + 2]
            n_axis, n_sign, (ua, us), (va, vs) = _FACES[name]
            origin = np.empty(3)
            origin[n_axis] = hi[n_axis] if n_sign > 0 else lo[n_axis]
            origin[ua] = lo[ua] if us > 0 else hi[ua]
            origin[va] = lo[va] if vs > 0 else hi[va]
            du, dv = np.zeros(3), np.zeros(3)
            du[ua], dv[va] = us, vs
            len_u, len_v = hi[ua] - lo[ua], hi[va] - lo[va]
            if len_u <= 0 or len_v <= 0:
                continue
            pu = box.period if box.period > 0 else len_u
            pv = box.period if box.period > 0 else len_v
            for s0, s1 in _split(len_u, box.period):
                for t0, t1 in _split(len_v, box.period):
                    base = len(verts)
                    for s, t in ((s0, t0), (s1, t0), (s1, t1), (s0, t1)):
                        verts.append(origin + s * du + t * dv)
                        fu = (s - s0) / pu
                        fv = (t - t0) / pv
                        uvs.append((u0 + fu * (u1 - u0), v0 + fv * (v1 - v0)))
                        normals.append(_NORMALS.index(name))
                    tris += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return (np.array(verts, np.float64).reshape(-1, 3), np.array(uvs, np.float64).reshape(-1, 2),
            np.array(normals, np.int64), np.array(tris, np.int64).reshape(-1, 3))


def write_png(path: Path, rgb: np.ndarray) -> None:
    """An RGB uint8 image as PNG, atomically."""
    import cv2

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    assert ok
    atomic_write(path, lambda tmp: Path(tmp).write_bytes(buf.tobytes()))


def export_obj(scene: Scene, folder: Path | None = None) -> Path:
    """Write (or reuse) ``scene.obj`` with its MTL and atlas texture; returns the OBJ path."""
    if folder is None:
        folder = cache_dir() / "scenes" / f"{scene.name}-{scene.sha256[:16]}"
    folder = Path(folder)
    obj = folder / "scene.obj"
    if obj.exists():
        return obj
    folder.mkdir(parents=True, exist_ok=True)
    atlas, rects = build_atlas(scene.materials)
    verts, uvs, normal_idx, tris = scene_mesh(scene, rects)

    write_png(folder / "atlas.png", atlas)
    atomic_write(folder / "scene.mtl", lambda tmp: Path(tmp).write_text(
        "newmtl atlas\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nmap_Kd atlas.png\n"))

    def write_obj(tmp: str) -> None:
        normal_rows = []
        for name in _NORMALS:
            n = np.zeros(3)
            n[_FACES[name][0]] = _FACES[name][1]
            normal_rows.append(n)
        with open(tmp, "w") as f:
            f.write(f"# pano scene {scene.name} {scene.sha256}\nmtllib scene.mtl\no scene\n")
            f.write("".join(f"v {x:.5f} {y:.5f} {z:.5f}\n" for x, y, z in verts))
            f.write("".join(f"vt {u:.6f} {v:.6f}\n" for u, v in uvs))
            f.write("".join(f"vn {x:.0f} {y:.0f} {z:.0f}\n" for x, y, z in normal_rows))
            f.write("usemtl atlas\n")
            n1 = normal_idx + 1
            f.write("".join(
                f"f {a + 1}/{a + 1}/{n1[a]} {b + 1}/{b + 1}/{n1[b]} {c + 1}/{c + 1}/{n1[c]}\n"
                for a, b, c in tris))

    atomic_write(obj, write_obj)
    return obj
