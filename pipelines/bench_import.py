"""Benchmark: importing and rendering a large mesh scan.

    python pipelines/bench_import.py [--cell 0.04] [--frames 100] [--out DIR]

Writes a synthetic scan-like PLY (a 4-room house, 12 m x 9 m, every surface cut into
triangles of ``--cell`` metres with per-vertex colour noise, as a scanner's mesh; about 380K
triangles at the default), then reports: import time on first load (trimesh read, colours
baked, chunked OBJ bodies written) and from the cache; the navigation map's build time;
render frames/s at 128² through ``Simulator.render`` next to the raw pybullet
``getCameraImage`` cost of the same scene in the same run, next to a bare textured room
(the cheapest real scene) and, where pybullet manages it, the whole scan as one body.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from pano_dataset.scenes.imported import MAX_FACES, load_mesh
from pano_dataset.scenes.sources import ImportOptions
from pano_dataset.sim.navmap import NavMap
from pano_dataset.sim.robot import RobotConfig
from pano_dataset.sim.simulator import FAR, NEAR, Simulator

RESOLUTION = 128


def _grid(origin, u, v, nu: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """A rectangle ``origin + [0, 1] u + [0, 1] v`` cut into nu x nv quads (two triangles
    each, counter-clockwise seen from the side u x v points to)."""
    a, b = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1), indexing="ij")
    verts = np.asarray(origin) + a.reshape(-1, 1) * u + b.reshape(-1, 1) * v
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    q = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    return verts, np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])


def synthetic_scan(path: Path, cell: float = 0.04, seed: int = 0) -> int:
    """Write the scan-like PLY; returns its triangle count."""
    import trimesh

    rng = np.random.default_rng(seed)
    w, d, h = 12.0, 9.0, 2.6
    parts = []

    def surface(origin, u, v, rgb):
        u, v = np.asarray(u, float), np.asarray(v, float)
        nu = max(1, round(np.linalg.norm(u) / cell))
        nv = max(1, round(np.linalg.norm(v) / cell))
        verts, faces = _grid(origin, u, v, nu, nv)
        noise = rng.normal(0, 12, (len(verts), 1)) + rng.normal(0, 4, (len(verts), 3))
        parts.append((verts, faces, np.clip(np.asarray(rgb) + noise, 0, 255)))

    surface((0, 0, 0), (w, 0, 0), (0, d, 0), (150, 110, 80))  # floor, up
    surface((0, 0, h), (0, d, 0), (w, 0, 0), (235, 235, 230))  # ceiling, down
    # outer walls, facing in
    surface((0, 0, 0), (0, 0, h), (w, 0, 0), (200, 190, 160))
    surface((w, d, 0), (0, 0, h), (-w, 0, 0), (160, 190, 200))
    surface((0, d, 0), (0, 0, h), (0, -d, 0), (190, 160, 200))
    surface((w, 0, 0), (0, 0, h), (0, d, 0), (170, 200, 160))
    # inner walls on x = w/2 and y = d/2 (two faces 10 cm apart, facing out of the wall, and
    # jambs at the doors): a 1.2 m door into every room
    x, y = w / 2, d / 2
    a, b = (210, 170, 120), (120, 170, 210)
    for y0, y1 in ((0, d / 4 - 0.6), (d / 4 + 0.6, 3 * d / 4 - 0.6), (3 * d / 4 + 0.6, d)):
        surface((x - 0.05, y1, 0), (0, y0 - y1, 0), (0, 0, h), a)  # faces -x
        surface((x + 0.05, y0, 0), (0, y1 - y0, 0), (0, 0, h), a)  # faces +x
        if y0 > 0:
            surface((x - 0.05, y0, 0), (0.1, 0, 0), (0, 0, h), a)  # faces -y
        if y1 < d:
            surface((x + 0.05, y1, 0), (-0.1, 0, 0), (0, 0, h), a)  # faces +y
    for x0, x1 in ((0, w / 4 - 0.6), (w / 4 + 0.6, x - 0.05), (x + 0.05, 3 * w / 4 - 0.6),
                   (3 * w / 4 + 0.6, w)):
        surface((x0, y - 0.05, 0), (x1 - x0, 0, 0), (0, 0, h), b)  # faces -y
        surface((x1, y + 0.05, 0), (x0 - x1, 0, 0), (0, 0, h), b)  # faces +y
        if x0 in (w / 4 + 0.6, 3 * w / 4 + 0.6):
            surface((x0, y + 0.05, 0), (0, -0.1, 0), (0, 0, h), b)  # faces -x
        if x1 in (w / 4 - 0.6, 3 * w / 4 - 0.6):
            surface((x1, y - 0.05, 0), (0, 0.1, 0), (0, 0, h), b)  # faces +x
    # furniture: a box in each room (sides facing out, top up)
    for cx, cy in ((2.5, 2.0), (9.0, 2.5), (3.0, 7.0), (9.5, 6.5)):
        sx, sy, sz = 1.2, 0.7, 0.8
        x0, y0 = cx - sx / 2, cy - sy / 2
        rgb = rng.integers(60, 200, 3)
        surface((x0, y0, sz), (sx, 0, 0), (0, sy, 0), rgb)
        surface((x0, y0, 0), (sx, 0, 0), (0, 0, sz), rgb)
        surface((x0 + sx, y0 + sy, 0), (-sx, 0, 0), (0, 0, sz), rgb)
        surface((x0, y0 + sy, 0), (0, -sy, 0), (0, 0, sz), rgb)
        surface((x0 + sx, y0, 0), (0, sy, 0), (0, 0, sz), rgb)
    verts, faces, colours, n = [], [], [], 0
    for v, f, c in parts:
        verts.append(v)
        faces.append(f + n)
        colours.append(c)
        n += len(v)
    rgb = np.concatenate(colours).astype(np.uint8)
    mesh = trimesh.Trimesh(np.concatenate(verts), np.concatenate(faces),
                           vertex_colors=np.c_[rgb, np.full(len(rgb), 255, np.uint8)],
                           process=False)
    mesh.export(path)
    return len(mesh.faces)


def _poses(navmap: NavMap, n: int):
    return navmap.sample_poses(np.random.default_rng(0), n)


def render_fps(sim: Simulator, poses) -> float:
    """Frames/s of ``Simulator.render`` (RGB + depth in millimetres)."""
    sim.render(poses[0])
    t0 = time.perf_counter()
    for p in poses:
        sim.render(p)
    return len(poses) / (time.perf_counter() - t0)


def raw_fps(sim: Simulator, poses) -> float:
    """Frames/s of the bare ``getCameraImage`` calls on the same client, every body drawn."""
    import pybullet

    sim._show(np.ones(len(sim._bodies), bool))
    proj = sim._p.computeProjectionMatrixFOV(sim.robot.fov_deg, 1.0, NEAR, FAR)
    h = sim.robot.camera_height
    views = [sim._p.computeViewMatrix([p.x, p.y, h], [p.x + math.cos(p.yaw),
                                                      p.y + math.sin(p.yaw), h], [0, 0, 1])
             for p in poses]
    t0 = time.perf_counter()
    for view in views:
        sim._p.getCameraImage(RESOLUTION, RESOLUTION, view, proj,
                              renderer=pybullet.ER_TINY_RENDERER,
                              flags=pybullet.ER_NO_SEGMENTATION_MASK, shadow=0)
    return len(poses) / (time.perf_counter() - t0)


def one_body_fps(scene, poses) -> str:
    """The whole scan as one OBJ body (no chunks): frames/s, or how pybullet failed."""
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

    from pano_dataset.scenes.imported import _bake, _write_body

    folder = Path(scene.source["cache"]) / "one-body"
    folder.mkdir(exist_ok=True)
    tris = scene.triangles.astype(np.float64)
    tris[..., 2] -= scene.floor.z
    image, uvs = _bake(np.full((len(tris), 3), 128, np.uint8))
    from pano_dataset.scenes.mesh import write_png

    write_png(folder / "one.png", image)
    obj = folder / _write_body(folder, 0, tris, uvs, "one.png")["obj"]
    p = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        shape = p.createVisualShape(pybullet.GEOM_MESH, fileName=str(obj))
        if shape < 0:
            return "createVisualShape failed"
        p.createMultiBody(0, -1, shape)
        proj = p.computeProjectionMatrixFOV(90, 1.0, NEAR, FAR)
        views = [p.computeViewMatrix([q.x, q.y, 1.05], [q.x + math.cos(q.yaw),
                                                        q.y + math.sin(q.yaw), 1.05], [0, 0, 1])
                 for q in poses]
        t0 = time.perf_counter()
        for view in views:
            p.getCameraImage(RESOLUTION, RESOLUTION, view, proj,
                             renderer=pybullet.ER_TINY_RENDERER,
                             flags=pybullet.ER_NO_SEGMENTATION_MASK, shadow=0)
        return f"{len(poses) / (time.perf_counter() - t0):.0f} frames/s"
    except pybullet.error as exc:
        return f"pybullet error: {exc}"
    finally:
        p.disconnect()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cell", type=float, default=0.04, help="triangle size (m)")
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--out", help="folder for the scan and its cache (default: a temp dir)")
    args = parser.parse_args()
    folder = Path(args.out or tempfile.mkdtemp(prefix="pano-bench-import-"))
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "scan.ply"

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, renderer tiny, {RESOLUTION}²")
    t0 = time.perf_counter()
    faces = synthetic_scan(path, args.cell)
    print(f"scan: {faces:,} triangles, {path.stat().st_size / 2**20:.1f} MiB PLY "
          f"(written in {time.perf_counter() - t0:.1f} s)")
    t0 = time.perf_counter()
    scene = load_mesh(path, ImportOptions(), "scan")
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    scene = load_mesh(path, ImportOptions(), "scan")
    cached = time.perf_counter() - t0
    print(f"import: first load {first:.2f} s, cached {cached:.2f} s; "
          f"{len(scene.bodies)} bodies of at most {MAX_FACES:,} triangles")
    t0 = time.perf_counter()
    navmap = NavMap.from_scene(scene, RobotConfig())
    print(f"navmap: {time.perf_counter() - t0:.2f} s, {navmap.free_area:.0f} m² free")
    poses = _poses(navmap, args.frames)
    t0 = time.perf_counter()
    with Simulator(scene, resolution=RESOLUTION, renderer="tiny") as sim:
        load = time.perf_counter() - t0
        culled = render_fps(sim, poses)
        shown = np.mean([sim._in_view([p.x, p.y, sim.robot.camera_height], p.yaw).mean()
                         for p in poses])
        raw = raw_fps(sim, poses)
        sim.culling = False
        full = render_fps(sim, poses)
    print(f"simulator: bodies loaded in {load:.2f} s")
    print(f"render {RESOLUTION}²: Simulator.render {culled:.1f} frames/s (frustum culling, "
          f"{100 * shown:.0f}% of bodies drawn on average); without culling {full:.1f}; "
          f"raw getCameraImage of the whole scene {raw:.1f}")
    from bench_render import bare_room

    with Simulator(bare_room(), resolution=RESOLUTION, renderer="tiny") as sim:
        bare = render_fps(sim, _poses(NavMap.from_scene(sim.scene), args.frames))
    print(f"bare textured room (1 body, 12 triangles): {bare:.0f} frames/s")
    print(f"whole scan as one body: {one_body_fps(scene, poses)}")


if __name__ == "__main__":
    main()
