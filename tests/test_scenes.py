import json
import subprocess
import sys

import numpy as np
import pytest

from pano_dataset.errors import PanoError
from pano_dataset.scenes import BUILTIN, load_scene
from pano_dataset.scenes.procedural import WALL_T, generate
from pano_dataset.sim.navmap import NavMap

PAPER = {"house2": (66, 6), "house1": (89, 10), "house17": (220, 14), "area2": (1031, 31),
         "area1": (786, 40)}


@pytest.mark.parametrize("name", list(PAPER))
def test_builtin_sizes_match_the_paper(name):
    scene = load_scene(name)
    area, rooms = PAPER[name]
    assert scene.room_count == rooms
    assert abs(scene.floor_area - area) <= 0.1 * area
    widths = [d.width for d in scene.doors if not d.passage]
    assert min(widths) >= 0.8 - 1e-9 and max(widths) <= 1.3 + 1e-9
    assert any(w < 1.0 for w in widths), "some doors must be narrow (0.8-1.0 m)"
    corridors = [r for r in scene.rooms if r.kind == "corridor"]
    assert bool(corridors) == name.startswith("area")


def test_floor_area_agrees_with_the_geometry(house2):
    """The analytic area equals the rasterized floor not under a wall (furniture counts)."""
    res = 0.01
    x0, y0, x1, y1 = house2.bounds
    w, h = round((x1 - x0) / res), round((y1 - y0) / res)
    xs = x0 + (np.arange(w) + 0.5) * res
    ys = y0 + (np.arange(h) + 0.5) * res
    under_wall = np.zeros((h, w), bool)
    for b in house2.boxes:
        if b.kind == "wall":
            under_wall |= ((ys[:, None] > b.lo[1]) & (ys[:, None] < b.hi[1])
                           & (xs[None, :] > b.lo[0]) & (xs[None, :] < b.hi[0]))
    measured = (~under_wall).sum() * res * res
    assert measured == pytest.approx(house2.floor_area, rel=0.01)
    assert WALL_T > 0


def test_generation_is_deterministic_across_processes():
    code = ("from pano_dataset.scenes import load_scene; import json; "
            "print(json.dumps({n: load_scene(n).sha256 for n in ['house2', 'area1']}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    other = json.loads(out.stdout)
    assert other == {n: generate(BUILTIN[n]).sha256 for n in ["house2", "area1"]}
    assert other["house2"] != other["area1"]


def test_rooms_have_distinct_textures(house2):
    from pano_dataset.scenes.textures import render_tile

    walls = {m.name: render_tile(m) for m in house2.materials if m.name.endswith("/wall")}
    floors = {m.name: render_tile(m) for m in house2.materials if m.name.endswith("/floor")}
    for group in (walls, floors):
        tiles = list(group.values())
        assert len(tiles) == len(house2.rooms)
        for i in range(len(tiles)):
            for j in range(i + 1, len(tiles)):
                assert np.abs(tiles[i].astype(int) - tiles[j].astype(int)).mean() > 3


@pytest.mark.parametrize("name", list(PAPER))
def test_every_room_is_reachable(name):
    scene = load_scene(name)
    navmap = NavMap.from_scene(scene)
    for room in scene.rooms:
        x0, y0, x1, y1 = room.interior
        i0, j0 = navmap.to_cell(x0, y0)
        i1, j1 = navmap.to_cell(x1, y1)
        assert navmap.free[i0:i1, j0:j1].any(), f"{room.name} is cut off in {name}"


def test_unknown_env_lists_known_ones():
    with pytest.raises(PanoError, match="known envs: house2, house1, house17, area2, area1"):
        load_scene("house3")
