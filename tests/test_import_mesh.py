"""Mesh scans as envs: textured OBJ, vertex-coloured PLY, a two-storey y-up GLB."""

import importlib.util
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import scans
from helpers import one_line_error

from pano_dataset.build.kinds import KINDS
from pano_dataset.cli import main
from pano_dataset.errors import PanoError
from pano_dataset.scenes import ImportOptions, open_env
from pano_dataset.scenes import imported as imp
from pano_dataset.scenes.imported import load_mesh
from pano_dataset.sim.navmap import NavMap
from pano_dataset.sim.pose import Pose2D
from pano_dataset.sim.simulator import Simulator


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("scans")
    return {"obj": scans.textured_obj(d / "obj"), "ply": scans.coloured_ply(d / "ply"),
            "glb": scans.two_storey_glb(d / "glb")}


@pytest.fixture(scope="module")
def room(files):
    return load_mesh(files["obj"], ImportOptions(), "room")


def centre(frame, k=3):
    n = frame.rgb.shape[0]
    return frame.rgb[n // 2 - k:n // 2 + k, n // 2 - k:n // 2 + k].reshape(-1, 3).mean(0)


def assert_colour(rendered, source):
    """Same chromaticity as the source colour, darker or equal by the lighting only."""
    rendered, source = np.asarray(rendered, float), np.asarray(source, float)
    np.testing.assert_allclose(rendered / rendered.sum(), source / source.sum(), atol=0.03)
    assert 0.4 <= rendered.sum() / source.sum() <= 1.05


def test_textured_obj_is_a_body_per_material_in_its_colours(room):
    assert len(room.bodies) == 2 and len(room.triangles) == 22
    assert all("map_Kd texture-" in b.obj.with_suffix(".mtl").read_text() for b in room.bodies)
    assert [f.z for f in room.floors] == [0.0] and room.floor.area == pytest.approx(20.0)
    with Simulator(room, resolution=32, renderer="tiny") as sim:
        wall = sim.render(Pose2D(1.5, 2.0, math.pi))  # facing the x = 0 wall
        assert_colour(centre(wall), scans.WALL_RGB)
        assert centre(wall, 1).sum() > 0 and wall.depth[16, 16] == pytest.approx(1500, abs=30)
        assert_colour(wall.rgb[-2:, 12:20].reshape(-1, 3).mean(0), scans.FLOOR_RGB)


def test_textured_glb_pbr_materials_render_their_textures(files, tmp_path):
    import trimesh

    glb = tmp_path / "room.glb"
    trimesh.load(files["obj"], force="scene").export(glb)  # PBR baseColorTexture materials
    scene = load_mesh(glb, ImportOptions(), "room")
    assert len(scene.bodies) == 2  # each with its own texture, not baked colours
    assert all("map_Kd texture-" in b.obj.with_suffix(".mtl").read_text() for b in scene.bodies)
    with Simulator(scene, resolution=32, renderer="tiny") as sim:
        wall = sim.render(Pose2D(1.5, 2.0, math.pi))
    assert_colour(centre(wall), scans.WALL_RGB)
    assert_colour(wall.rgb[-2:, 12:20].reshape(-1, 3).mean(0), scans.FLOOR_RGB)


def test_vertex_colours_are_baked_into_the_texture(files):
    scene = load_mesh(files["ply"], ImportOptions(), "mesh")
    yaws = {"+x": 0.0, "+y": math.pi / 2, "-x": math.pi, "-y": -math.pi / 2}
    with Simulator(scene, resolution=32, renderer="tiny") as sim:
        for side, yaw in yaws.items():
            assert_colour(centre(sim.render(Pose2D(2.5, 2.0, yaw))), scans.SIDE_RGB[side])


def test_two_storey_glb_floors_up_axis_and_choice(files):
    glb = files["glb"]
    z_up = load_mesh(glb, ImportOptions(), "house")  # read with the wrong up axis
    assert [round(f.z, 3) for f in z_up.floors] != [0.0, 3.0]
    upper = load_mesh(glb, ImportOptions(up_axis="y", floor=1), "house")
    assert [round(f.z, 3) for f in upper.floors] == [0.0, 3.0]
    assert [round(f.area, 3) for f in upper.floors] == [16.0, 18.0]
    lower = load_mesh(glb, ImportOptions(up_axis="y"), "house")
    by_range = load_mesh(glb, ImportOptions(up_axis="y", floor_range=(2.5, 3.5)), "house")
    assert by_range.floor == upper.floor and by_range.sha256 == upper.sha256 != lower.sha256
    robot_room = 2 * (0.28 + 0.02)
    for scene, (w, d) in ((lower, (4, 4)), (upper, (6, 3))):
        free = NavMap.from_scene(scene).free_area
        assert free == pytest.approx((w - robot_room) * (d - robot_room), rel=0.03)
    with Simulator(upper, resolution=32, renderer="tiny") as sim:  # the upper storey's floor
        floor = sim.render(Pose2D(3.0, 1.5, 0.0)).rgb[-2:].reshape(-1, 3).mean(0)
    assert_colour(floor, (60, 160, 200))
    with pytest.raises(PanoError, match=r"house\.glb: no floor 2; floors found: 0: z = 0\.00"):
        load_mesh(glb, ImportOptions(up_axis="y", floor=2), "house")
    with pytest.raises(PanoError, match=r"house\.glb: no floor between z = 5\.0 and 6\.0 m"):
        load_mesh(glb, ImportOptions(up_axis="y", floor_range=(5.0, 6.0)), "house")


def test_scene_hash_covers_the_files_and_options_not_the_place_or_name(files, room, tmp_path):
    copy = shutil.copytree(files["obj"].parent, tmp_path / "copy",
                           ignore=shutil.ignore_patterns(".pano-cache"))
    moved = load_mesh(copy / "room.obj", ImportOptions(), "other-name")
    assert moved.sha256 == room.sha256
    assert load_mesh(copy / "room.obj", ImportOptions(scale=2.0), "r").sha256 != room.sha256
    assert set(room.source["files"]) == {"room.obj", "room.mtl", "floor.png", "wall.png"}
    (copy / "wall.png").write_bytes((copy / "floor.png").read_bytes())  # another texture
    assert load_mesh(copy / "room.obj", ImportOptions(), "r").sha256 != room.sha256


def test_conversion_is_cached_beside_the_scan(files, room):
    cache = room.bodies[0].obj.parent
    assert cache.parent == files["obj"].parent / ".pano-cache"
    meta = (cache / "meta.json").stat().st_mtime_ns
    again = load_mesh(files["obj"], ImportOptions(), "room")
    assert (cache / "meta.json").stat().st_mtime_ns == meta and again.sha256 == room.sha256
    assert not list(cache.glob("*.partial"))


def test_navmap_and_collisions_agree(room):
    navmap = NavMap.from_scene(room)
    r = 0.28
    with Simulator(room, resolution=16, renderer="tiny") as sim:
        poses = navmap.sample_poses(np.random.default_rng(0), 1000)
        assert not [p for p in poses if sim.collides(p)]
        ii, jj = np.nonzero(navmap.clearance < r - 0.02)
        pick = np.random.default_rng(1).choice(len(ii), 1000, replace=False)
        xs, ys = navmap.to_world(ii[pick], jj[pick])
        assert all(sim.collides(Pose2D(x, y)) for x, y in zip(xs, ys, strict=True))
        assert sim.collides(Pose2D(3.5, 2.0)) and not navmap.is_free(3.5, 2.0)  # the pillar
        assert sim.collides(Pose2D(7.0, 2.0))  # off the floor
    assert navmap.is_free(1.5, 2.0) and not navmap.is_free(3.5, 2.0)


def test_large_materials_are_tiled_and_culling_changes_no_pixel(files, monkeypatch, tmp_path):
    monkeypatch.setattr(imp, "MAX_FACES", 4)
    copy = shutil.copytree(files["obj"].parent, tmp_path / "tiled",
                           ignore=shutil.ignore_patterns(".pano-cache"))
    scene = load_mesh(copy / "room.obj", ImportOptions(), "room")
    assert len(scene.bodies) >= 6
    pose = Pose2D(1.2, 1.3, 0.4)
    hidden = 0
    with Simulator(scene, resolution=32, renderer="tiny") as sim:
        assert sim.culling
        culled = sim.panorama(pose)
        hidden = max(hidden, int((~sim._shown).sum()))
        sim.culling = False
        sim._show(np.ones(len(scene.bodies), bool))
        for a, b in zip(culled, sim.panorama(pose), strict=True):
            np.testing.assert_array_equal(a.rgb, b.rgb)
            np.testing.assert_array_equal(a.depth, b.depth)
    assert hidden > 0


def test_chunks_stay_below_pybullets_vertex_cap():
    tris = np.random.default_rng(0).uniform(0, 9, (150_000, 3, 3))
    chunks = imp._chunks(tris)
    assert max(len(c) for c in chunks) * 3 < 131_072
    np.testing.assert_array_equal(np.sort(np.concatenate(chunks)), np.arange(len(tris)))


def test_show_lists_the_floors(files, tmp_path, capsys):
    out = tmp_path / "house.png"
    assert main(["show", "--env", str(files["glb"]), "--up-axis", "y", "--floor", "1",
                 "--out", str(out), "--resolution", "32", "--views", "2",
                 "--renderer", "tiny"]) == 0
    text = capsys.readouterr().out
    assert "floor 0: z = 0.00 m, 16.0 m²" in text and "floor 1: z = 3.00 m, 18.0 m² level  <-" \
        in text and f"source {files['glb']}" in text
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_tiny_build_on_a_scan(files, tmp_path):
    out = tmp_path / "out"
    assert main(["build", "--env", str(files["ply"]), "--name", "replica-room", "--preset",
                 "tiny", "--workers", "1", "--out", str(out), "--license", "CC-BY-4.0"]) == 0
    for kind in KINDS:  # every kind, as on the built-ins
        m = json.loads((out / f"replica-room-{kind}" / "pano" / "manifest.json").read_text())
        card = (out / f"replica-room-{kind}" / "README.md").read_text()
        assert card.startswith("---\nlicense: cc-by-4.0\n") and str(files["ply"]) in card
        src = m["scene_source"]
        assert src["path"] == str(files["ply"]) and src["format"] == "ply"
        assert src["license"] == "CC-BY-4.0" and src["files"] == {"mesh.ply": src["files"][
            "mesh.ply"]} and len(src["sha256"]) == 64
        assert m["scene_sha256"] == open_env(str(files["ply"])).sha256
    assert m["counts"]["positives"] == 16  # the last kind: goal pairs
    assert main(["verify", str(out)]) == 0


def test_bad_meshes_are_one_line_errors_naming_the_file(files, tmp_path, capsys):
    show = ["show", "--out", str(tmp_path / "x.png"), "--resolution", "16", "--views", "1"]
    one_line_error(capsys, [*show, "--env", str(tmp_path / "gone.obj")], "gone.obj: no such file")
    (tmp_path / "junk.glb").write_bytes(b"not a glb at all" * 10)
    one_line_error(capsys, [*show, "--env", str(tmp_path / "junk.glb")],
                    "junk.glb: cannot read this mesh")
    (tmp_path / "empty.obj").write_text("# nothing\nv 0 0 0\n")
    one_line_error(capsys, [*show, "--env", str(tmp_path / "empty.obj")],
                    "empty.obj: the mesh has no triangles")
    (tmp_path / "wall.obj").write_text("v 0 0 0\nv 3 0 0\nv 3 0 2\nv 0 0 2\nf 1 2 3\nf 1 3 4\n")
    one_line_error(capsys, [*show, "--env", str(tmp_path / "wall.obj")],
                    "wall.obj: no floor found", "--up-axis y")
    (tmp_path / "closet.obj").write_text("v 0 0 0\nv 1.2 0 0\nv 1.2 1 0\nv 0 1 0\nf 1 2 3\n"
                                         "f 1 3 4\n")
    one_line_error(capsys, [*show, "--env", str(tmp_path / "closet.obj")],
                    "closet.obj: a robot of 0.56 m diameter fits in only")
    one_line_error(capsys, [*show, "--env", str(files["obj"]), "--floor", "1.5:2.2"],
                    "room.obj: no floor between z = 1.5 and 2.2 m")
    one_line_error(capsys, [*show, "--env", str(files["obj"]), "--floor", "up"],
                    "--floor must be a storey index")
    one_line_error(capsys, [*show, "--env", "house2", "--up-axis", "y"],
                    "apply to imported files only")
    one_line_error(capsys, [*show, "--env", str(files["obj"]), "--scale", "0"],
                    "--scale must be a positive number")


def test_egl_draws_the_baked_colours_too(files):
    scene = load_mesh(files["ply"], ImportOptions(), "mesh")
    try:
        egl = Simulator(scene, resolution=32, renderer="egl")
    except PanoError as exc:
        pytest.skip(str(exc))
    with egl:
        assert not egl.culling
        for side, yaw in {"+x": 0.0, "+y": math.pi / 2}.items():
            assert_colour(centre(egl.render(Pose2D(2.5, 2.0, yaw))), scans.SIDE_RGB[side])


@pytest.mark.slow
def test_a_scan_of_340k_triangles_imports_chunked_and_renders_the_same_culled(tmp_path):
    spec = importlib.util.spec_from_file_location(
        "bench_import", Path(__file__).parent.parent / "pipelines" / "bench_import.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    assert bench.synthetic_scan(tmp_path / "scan.ply", cell=0.05) > 300_000
    scene = load_mesh(tmp_path / "scan.ply", ImportOptions(), "scan")
    sizes = [b.obj.read_text().count("\nf ") for b in scene.bodies]
    assert sum(sizes) == len(scene.triangles) and max(sizes) <= imp.MAX_FACES
    navmap = NavMap.from_scene(scene)
    assert navmap.free_area > 60  # the four rooms, joined by their doors
    with Simulator(scene, resolution=32, renderer="tiny") as sim:
        poses = navmap.sample_poses(np.random.default_rng(0), 300)
        assert not [p for p in poses if sim.collides(p)]
        culled = sim.panorama(poses[0])
        sim.culling = False
        sim._show(np.ones(len(scene.bodies), bool))
        for a, b in zip(culled, sim.panorama(poses[0]), strict=True):
            np.testing.assert_array_equal(a.rgb, b.rgb)


@pytest.mark.parametrize("path,name", [("hm3d/00800-TEEsavR23oF/TEEsavR23oF.basis.glb",
                                        "TEEsavR23oF"), ("replica/room_0/mesh.ply", "mesh"),
                                       ("scans/my scan (1).obj", "my-scan-1"),
                                       ("maps/lab.v2.yaml", "lab.v2")])
def test_dataset_names_are_sanitized_stems(path, name):
    from pano_dataset.scenes import env_name

    assert env_name(path) == name
    assert env_name(path, "room-0") == "room-0"
    with pytest.raises(PanoError, match="invalid --name"):
        env_name(path, "a/b")
