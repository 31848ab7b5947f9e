"""Awkward meshes, generated here (no downloads): each imports and is drawn by ``show`` (in a
fallback colour where its colours are broken, said in one warning line), or is refused in one
line naming the file; never a traceback, never a map too large for memory."""

import base64
import json
import logging
import struct
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import scans
from helpers import one_line_error

from pano_dataset.cli import main
from pano_dataset.errors import PanoError
from pano_dataset.scenes import ImportOptions
from pano_dataset.scenes import imported as imp
from pano_dataset.scenes.imported import FALLBACK_RGB, load_mesh
from pano_dataset.sim.navmap import NavMap

ROOM = scans.room_quads(0, 0, 5, 4)
ROOM_GROUPS = {"floor": [ROOM["floor"]],
               "walls": [ROOM[k] for k in ("ceiling", "+x", "-x", "+y", "-y")]}
KD_MTL = "newmtl floor\nKd 0.8 0.2 0.2\nnewmtl walls\nKd 0.2 0.4 0.8\n"
RED, BLUE, WHITE = (204, 51, 51), (51, 102, 204), (255, 255, 255)  # KD_MTL's; glTF's default
SHOW = ["--resolution", "32", "--views", "1", "--renderer", "tiny"]


def write_obj(path: Path, groups: dict, header: str = "", materials: bool = True,
              uv: bool = False, tail: tuple = ()) -> Path:
    """An OBJ of named groups of ``scans.quad`` parts, each ``g NAME`` (and ``usemtl NAME``
    with ``materials``); ``uv``: a texture coordinate per vertex; ``tail``: lines to append."""
    lines, base = [header], 0
    for name, parts in groups.items():
        v, f = scans._merge(parts)
        lines += [f"v {x} {y} {z}" for x, y, z in v]
        lines += [f"vt {k % 2} {k // 2 % 2}" for k in range(len(v))] if uv else []
        lines += [f"g {name}"] + ([f"usemtl {name}"] if materials else [])
        lines += ["f " + " ".join(f"{i}/{i}" if uv else str(i) for i in face)
                  for face in f + base + 1]
        base += len(v)
    path.write_text("\n".join([*lines, *tail]) + "\n")
    return path


def ngons_obj(path: Path) -> Path:
    """The room with its floor one hexagon and every wall one quad."""
    floor = [(0, 0, 0), (2.5, 0, 0), (5, 0, 0), (5, 4, 0), (2.5, 4, 0), (0, 4, 0)]
    walls = np.concatenate([v for v, _ in ROOM_GROUPS["walls"]])
    lines = ["mtllib kd_only.mtl", *(f"v {x} {y} {z}" for x, y, z in [*floor, *walls]),
             "usemtl floor", "f 1 2 3 4 5 6", "usemtl walls"]
    lines += [f"f {k} {k + 1} {k + 2} {k + 3}" for k in range(7, 7 + len(walls), 4)]
    path.write_text("\n".join(lines) + "\n")
    return path


def empty_glb(path: Path) -> Path:
    """A valid GLB whose one node holds no mesh."""
    doc = json.dumps({"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
                      "nodes": [{"name": "empty"}]}).encode()
    doc += b" " * (-len(doc) % 4)
    path.write_bytes(struct.pack("<III", 0x46546C67, 2, 20 + len(doc))
                     + struct.pack("<II", len(doc), 0x4E4F534A) + doc)
    return path


def instanced_gltf(path: Path) -> Path:
    """A y-up glTF: an 8 m x 4 m floor and one 0.6 m box mesh that two child nodes of a
    translated parent place at (2, 2) and (6, 2) (x, y in the scene, z up)."""
    meshes = [scans.quad((0, 0, 0), (8, 0, 0), (8, 4, 0), (0, 4, 0)),
              scans._merge(scans.pillar(-0.3, -0.3, 0.3, 0.3))]
    blob, views, accessors, prims = b"", [], [], []
    for k, (v, f) in enumerate(meshes):
        y_up = np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1).astype(np.float32)
        for data, target, kind, component in ((y_up, 34962, "VEC3", 5126),
                                              (f.astype(np.uint32).ravel(), 34963, "SCALAR",
                                               5125)):
            views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": data.nbytes,
                          "target": target})
            accessors.append({"bufferView": len(views) - 1, "componentType": component,
                              "count": len(data), "type": kind}
                             | ({"min": y_up.min(0).tolist(), "max": y_up.max(0).tolist()}
                                if kind == "VEC3" else {}))
            blob += data.tobytes()
        prims.append({"primitives": [{"attributes": {"POSITION": len(accessors) - 2},
                                      "indices": len(accessors) - 1, "material": k}]})
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0, 1]}],
           "nodes": [{"mesh": 0}, {"translation": [0, 0, -2], "children": [2, 3]},
                     {"mesh": 1, "translation": [2, 0, 0]}, {"mesh": 1, "translation": [6, 0, 0]}],
           "meshes": prims, "accessors": accessors, "bufferViews": views,
           "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.2, 0.2, 1]}}, {}],
           "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64,"
                        + base64.b64encode(blob).decode()}]}
    path.write_text(json.dumps(doc))
    return path


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Path:
    import trimesh

    d = tmp_path_factory.mktemp("foreign")
    (d / "kd_only.mtl").write_text(KD_MTL)
    write_obj(d / "kd_only.obj", ROOM_GROUPS, "mtllib kd_only.mtl")
    write_obj(d / "groups.obj", ROOM_GROUPS, materials=False)
    (d / "no_kd.mtl").write_text("newmtl floor\nKd 0.8 0.2 0.2\nnewmtl walls\nKa 1 1 1\nNs 10\n")
    write_obj(d / "no_kd.obj", ROOM_GROUPS, "mtllib no_kd.mtl")
    write_obj(d / "missing_mtl.obj", ROOM_GROUPS, "mtllib gone.mtl")
    png = cv2.imencode(".png", np.full((8, 8, 3), 90, np.uint8))[1]
    for name, image in (("missing_texture", None), ("garbage_texture", b"not a png" * 9),
                        ("truncated_texture", png.tobytes()[:len(png) // 2])):
        if image is not None:
            (d / f"{name}.png").write_bytes(image)
        (d / f"{name}.mtl").write_text(KD_MTL.replace("Kd 0.8 0.2 0.2\n",
                                                      f"Kd 0.8 0.2 0.2\nmap_Kd {name}.png\n"))
        write_obj(d / f"{name}.obj", ROOM_GROUPS, f"mtllib {name}.mtl", uv=True)
    ngons_obj(d / "ngons.obj")
    write_obj(d / "degenerate.obj", ROOM_GROUPS, "mtllib kd_only.mtl", tail=(
        "v nan 0 0", "v 1 1 2.4", "v 2 2 2.4", "v 3 3 2.4",  # vertices 25 to 28
        "f 1 1 2", "f 26 27 28", "f 1 2 25"))  # repeated vertex, collinear, NaN
    (d / "outdoor.mtl").write_text("newmtl ground\nKd 0.3 0.5 0.2\n")
    write_obj(d / "outdoor.obj", {"ground": [scans.quad((-60, -60, 0), (60, -60, 0),
                                                        (60, 60, 0), (-60, 60, 0))]},
              "mtllib outdoor.mtl")
    write_obj(d / "no_floor.obj", {"walls": ROOM_GROUPS["walls"]}, "mtllib kd_only.mtl")
    write_obj(d / "bad_index.obj", ROOM_GROUPS, "mtllib kd_only.mtl", tail=("f 1 2 99",))
    trimesh.PointCloud(np.random.default_rng(0).uniform(0, 5, (500, 3))).export(d / "cloud.ply")
    empty_glb(d / "empty.glb")
    instanced_gltf(d / "instanced.gltf")
    return d


@pytest.fixture(autouse=True)
def _fresh_warnings(monkeypatch):
    """Every test sees the import warnings, whichever test converted the file first."""
    monkeypatch.setattr(imp, "_warned", set())


def texels(scene) -> set[tuple[int, int, int]]:
    """The colours the scene's bodies are drawn in: their textures' texels (but the unused,
    black ones)."""
    colours = set()
    for body in scene.bodies:
        png = body.obj.with_suffix(".mtl").read_text().split("map_Kd ")[1].strip()
        rgb = cv2.imread(str(body.obj.parent / png))[..., ::-1].reshape(-1, 3)
        colours |= {tuple(int(c) for c in t) for t in np.unique(rgb, axis=0)}
    return colours - {(0, 0, 0)}


FALLBACK = tuple(FALLBACK_RGB)
IMPORTED = [  # file, what its warning line says (None: no warning), the colours it is drawn in
    ("kd_only.obj", None, {RED, BLUE}),  # trimesh's face colours raised TypeError here
    ("groups.obj", ["1 of 1 meshes", "no material or colour"], {FALLBACK}),
    ("no_kd.obj", ["1 of 2 meshes", "material 'walls' has no Kd"], {RED, FALLBACK}),
    ("missing_mtl.obj", ["no material or colour (MTL gone.mtl not found)"], {FALLBACK}),
    ("missing_texture.obj", ["1 of 2 meshes", "texture 'missing_texture.png' missing or not "
                             "decodable: drawn in its material's colour"], {RED, BLUE}),
    ("garbage_texture.obj", ["texture 'garbage_texture.png' missing or not decodable"],
     {RED, BLUE}),
    ("truncated_texture.obj", ["2 of 2 meshes", "materials not readable (OSError: image file "
                               "is truncated"], {FALLBACK}),
    ("ngons.obj", None, {RED, BLUE}),
    ("degenerate.obj", ["1 triangle(s) with non-finite vertices dropped"], {RED, BLUE}),
    ("instanced.gltf", None, {(204, 51, 51), WHITE}),
]


@pytest.mark.parametrize("name,warning,colours", IMPORTED, ids=[c[0] for c in IMPORTED])
def test_imports_and_is_drawn(corpus, tmp_path, caplog, name, warning, colours):
    path, out = corpus / name, tmp_path / "x.png"
    up = ["--up-axis", "y"] if name.endswith(".gltf") else []
    with caplog.at_level(logging.WARNING):
        assert main(["show", "--env", str(path), *up, "--out", str(out), *SHOW]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    lines = [r.getMessage() for r in caplog.records if r.name.startswith("pano_dataset")]
    if warning is None:
        assert lines == []
    else:
        assert len(lines) == 1 and lines[0].startswith(f"{path}: "), lines
        assert all(needle in lines[0] for needle in warning), lines[0]
    scene = load_mesh(path, ImportOptions(up_axis="y" if up else "z"), "x")
    assert texels(scene) == colours


def test_ngons_and_degenerate_faces(corpus):
    ngons = load_mesh(corpus / "ngons.obj", ImportOptions(), "x")
    assert len(ngons.triangles) == 4 + 5 * 2 and ngons.floor.area == pytest.approx(20.0)
    degenerate = load_mesh(corpus / "degenerate.obj", ImportOptions(), "x")
    assert len(degenerate.triangles) == 12 + 2 and np.isfinite(degenerate.triangles).all()


def test_every_instance_of_a_gltf_mesh_is_in_the_map(corpus):
    scene = load_mesh(corpus / "instanced.gltf", ImportOptions(up_axis="y"), "x")
    assert len(scene.triangles) == 2 + 2 * 10 and scene.floor.area == pytest.approx(32.0)
    navmap = NavMap.from_scene(scene)
    for x in (2.0, 6.0):
        assert navmap.blocked[navmap.to_cell(x, 2.0)] and not navmap.is_free(x, 2.0)
    assert navmap.is_free(4.0, 2.0)


REFUSED = [
    ("outdoor.obj", "its 1 cm navigation map would be 12,100 x 12,100 = 146M cells, about "
     "15 GB, over pano's budget of 8 GB", "crop the scene"),
    ("no_floor.obj", "no floor found"),
    ("cloud.ply", "the mesh has no triangles (a point cloud of 500 points: reconstruct"),
    ("empty.glb", "the mesh has no triangles"),
    ("bad_index.obj", "cannot read this mesh (IndexError: "),
]


@pytest.mark.parametrize("name,needles", [(c[0], c[1:]) for c in REFUSED],
                         ids=[c[0] for c in REFUSED])
def test_is_refused_in_one_line(corpus, tmp_path, capsys, monkeypatch, name, needles):
    def rasterize(*args):
        raise AssertionError("refused only after drawing its map")

    monkeypatch.setattr(imp.MeshScene, "_rasterize_band", rasterize)
    one_line_error(capsys, ["show", "--env", str(corpus / name), "--out", str(tmp_path / "x.png"),
                            *SHOW], f"{corpus / name}: ", *needles)


def test_debug_raises_what_failed_with_its_traceback(corpus, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("PANO_DEBUG", "0")  # --debug sets it to 1; restored after the test
    show = ["show", "--out", str(tmp_path / "x.png"), *SHOW, "--env"]
    junk = tmp_path / "junk.glb"
    junk.write_bytes(b"glTF" + bytes(40))
    one_line_error(capsys, [*show, str(junk)], "junk.glb: cannot read this mesh")
    with pytest.raises(Exception) as refused:
        main(["--debug", *show, str(junk)])
    assert not isinstance(refused.value, PanoError)
    with pytest.raises(OSError, match="truncated"):  # a fallback too, even after it is cached
        main(["--debug", *show, str(corpus / "truncated_texture.obj")])


def test_the_command_line_warns_in_one_line(corpus, tmp_path):
    path = corpus / "no_kd.obj"
    run = subprocess.run([sys.executable, "-m", "pano_dataset.cli", "show", "--env", str(path),
                          "--out", str(tmp_path / "x.png"), *SHOW],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    lines = [ln for ln in run.stderr.splitlines() if not ln.startswith("pybullet build time")]
    assert lines == [
        f"{path}: 1 of 2 meshes drawn in a flat fallback colour (RGB {FALLBACK_RGB} unless said "
        "otherwise): material 'walls' has no Kd"]
