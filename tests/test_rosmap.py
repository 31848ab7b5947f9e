"""ROS map_server maps as envs: trinary classification, extrusion, regions, bad input."""

import json

import cv2
import numpy as np
import pytest
import scans

from pano_dataset.build.kinds import KINDS
from pano_dataset.cli import main
from pano_dataset.scenes import ImportOptions
from pano_dataset.scenes.rosmap import classify, load_rosmap, read_yaml
from pano_dataset.sim.navmap import NavMap
from pano_dataset.sim.pose import Pose2D
from pano_dataset.sim.simulator import Simulator

# scans.ros_map: 7 m x 5 m at 5 cm, origin (-1, -2); inner wall at x = 2.4..2.6 with a door
# at y = -0.2..1.0; unknown corner x = 4.5..5.8, y = 1.5..2.8; occupied box x 0..0.5, y -1..-0.5
LEFT, RIGHT = (0.5, 1.5), (4.0, -1.0)


@pytest.fixture(scope="module")
def map_yaml(tmp_path_factory):
    return scans.ros_map(tmp_path_factory.mktemp("ros"))


@pytest.fixture(scope="module")
def scene(map_yaml):
    return load_rosmap(map_yaml, ImportOptions(), "map")


@pytest.fixture(scope="module")
def navmap(scene):
    return NavMap.from_scene(scene)


@pytest.mark.parametrize("suffix,negate", [(".pgm", False), (".png", False), (".png", True),
                                           (".pgm", True)])
def test_trinary_classification_pgm_png_negate(tmp_path, map_yaml, suffix, negate):
    free0, occ0 = classify(map_yaml, read_yaml(map_yaml))
    other = scans.ros_map(tmp_path, suffix=suffix, negate=negate)
    free, occ = classify(other, read_yaml(other))
    np.testing.assert_array_equal(free, free0)
    np.testing.assert_array_equal(occ, occ0)
    assert free.sum() == 11096 and occ.sum() == 2228 and (~free & ~occ).sum() == 26 * 26


def test_unknown_occupied_and_free_cells_in_the_map(navmap):
    assert navmap.is_free(*LEFT) and navmap.is_free(*RIGHT)
    assert not navmap.is_free(5.1, 2.2)  # unknown corner: not free
    assert not navmap.is_free(0.25, -0.75)  # the occupied box
    assert not navmap.is_free(-3.0, 0.0)  # outside the map
    assert navmap.geodesic(LEFT, RIGHT) > np.hypot(RIGHT[0] - LEFT[0], RIGHT[1] - LEFT[1])


def test_walls_are_extruded_to_the_wall_height(map_yaml, scene):
    walls = [b for b in scene.boxes if b.kind == "wall"]
    assert walls and all(b.hi[2] == 2.5 for b in walls)
    high = load_rosmap(map_yaml, ImportOptions(wall_height=3.2), "map")
    assert {b.hi[2] for b in high.boxes if b.kind == "wall"} == {3.2}
    assert high.sha256 != scene.sha256
    assert scene.source["files"].keys() == {"map.yaml", "map.pgm"}


def test_textures_vary_by_region_so_views_differ(scene):
    def wall_material(x, y):
        return {b.material for b in scene.boxes if b.kind == "wall"
                and b.lo[0] - 0.05 <= x <= b.hi[0] + 0.05 and b.lo[1] - 0.05 <= y <= b.hi[1] + 0.05}

    assert wall_material(-0.9, 1.5) != wall_material(5.9, -1.0)  # the two rooms' outer walls
    with Simulator(scene, resolution=32, renderer="tiny") as sim:
        a, b = sim.render(Pose2D(*LEFT, np.pi)), sim.render(Pose2D(*RIGHT, 0.0))
    assert np.abs(a.rgb.astype(int) - b.rgb.astype(int)).mean() > 10


def test_navmap_and_collisions_agree(scene, navmap):
    with Simulator(scene, resolution=16, renderer="tiny") as sim:
        poses = navmap.sample_poses(np.random.default_rng(0), 1000)
        assert not [p for p in poses if sim.collides(p)]
        i0, j0 = navmap.to_cell(-1.0, -2.0)  # the map's extent
        i1, j1 = navmap.to_cell(6.0, 3.0)
        sub = navmap.clearance[i0:i1, j0:j1]
        ii, jj = np.nonzero(sub < sim.robot.radius - 0.02)
        pick = np.random.default_rng(1).choice(len(ii), 1000, replace=False)
        xs, ys = navmap.to_world(ii[pick] + i0, jj[pick] + j0)
        assert sim.collides(Pose2D(5.1, 2.2))  # deep in the unknown corner
        misses = [(x, y) for x, y in zip(xs, ys, strict=True) if not sim.collides(Pose2D(x, y))]
        assert not misses, misses[:3]


def test_show_and_tiny_build_on_a_map(map_yaml, tmp_path, capsys):
    assert main(["show", "--env", str(map_yaml), "--out", str(tmp_path / "m.png"),
                 "--resolution", "32", "--views", "2", "--renderer", "tiny"]) == 0
    assert "ROS map, 140x100 cells of 0.05 m" in capsys.readouterr().out
    out = tmp_path / "out"
    assert main(["build", "--env", str(map_yaml), "--preset", "tiny", "--workers", "1",
                 "--out", str(out)]) == 0
    for kind in KINDS:  # every kind, as on the built-ins
        m = json.loads((out / f"map-{kind}" / "pano" / "manifest.json").read_text())
        assert m["env"] == "map" and m["scene_source"]["format"] == "ros-map"
        assert m["scene_source"]["path"] == str(map_yaml) and m["scene_source"]["license"] is None
        assert "license: unknown" in (out / f"map-{kind}" / "README.md").read_text()
    assert json.loads((out / "map-trajectories" / "pano" / "manifest.json").read_text())[
        "counts"]["episodes"] == 8
    assert main(["verify", str(out)]) == 0


def _error(capsys, path, *needles):
    assert main(["show", "--env", str(path), "--views", "1", "--resolution", "16",
                 "--out", str(path.parent / "x.png")]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "Traceback" not in err[0], err
    assert str(path) in err[0] or path.name in err[0]
    for needle in needles:
        assert needle in err[0], err[0]


@pytest.mark.parametrize("fields,needle", [
    ({"resolution": -0.05}, "'resolution' must be positive"),
    ({"resolution": "fine"}, "'resolution' must be a number"),
    ({"origin": "[1, 2, 3, 4]"}, "'origin' must be [x, y, yaw]"),
    ({"negate": 2}, "'negate' must be 0 or 1"),
    ({"occupied_thresh": 0.1}, "free_thresh 0.196 must be below occupied_thresh 0.1"),
    ({"free_thresh": 1.5}, "'free_thresh' must be a number in [0, 1]"),
    ({"mode": "raw"}, "mode 'raw' is not supported"),
    ({"image": "elsewhere.pgm"}, "image elsewhere.pgm not found"),
])
def test_invalid_fields_are_one_line_errors(tmp_path, capsys, fields, needle):
    _error(capsys, scans.ros_map(tmp_path, **fields), needle)


def test_bad_maps_are_one_line_errors(tmp_path, capsys):
    _error(capsys, tmp_path / "none.yaml", "none.yaml: no such file")
    (tmp_path / "list.yaml").write_text("- a\n- b\n")
    _error(capsys, tmp_path / "list.yaml", "not a map_server map")
    (tmp_path / "half.yaml").write_text("image: m.pgm\nresolution: 0.05\n")
    _error(capsys, tmp_path / "half.yaml", "missing field 'origin'")
    (tmp_path / "bad.yaml").write_text("image: [unclosed\n")
    _error(capsys, tmp_path / "bad.yaml", "not valid YAML")
    broken = scans.ros_map(tmp_path / "broken")
    (broken.parent / "map.pgm").write_bytes(b"P5 garbage")
    _error(capsys, broken, "cannot read image map.pgm")
    dark = scans.ros_map(tmp_path / "dark")
    cv2.imwrite(str(dark.parent / "map.pgm"), np.zeros((40, 40), np.uint8))
    _error(capsys, dark, "the map has no free cell")
    narrow = scans.ros_map(tmp_path / "narrow")
    img = np.zeros((60, 60), np.uint8)
    img[10:50, 28:33] = 254  # a 25 cm corridor: the 56 cm robot fits nowhere
    cv2.imwrite(str(narrow.parent / "map.pgm"), img)
    _error(capsys, narrow, "fits in only 0.00 m²")
