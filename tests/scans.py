"""Small generated environments for the import tests: mesh scans and ROS maps."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

FLOOR_RGB = (200, 60, 40)
WALL_RGB = (40, 80, 210)
# vertex-coloured room: the wall facing +x, -x, +y, -y
SIDE_RGB = {"+x": (220, 40, 40), "-x": (40, 200, 40), "+y": (40, 40, 220), "-y": (220, 200, 40)}


def quad(a, b, c, d) -> tuple[np.ndarray, np.ndarray]:
    """Two triangles a-b-c, a-c-d (counter-clockwise seen from the front)."""
    return np.array([a, b, c, d], float), np.array([[0, 1, 2], [0, 2, 3]])


def room_quads(x0, y0, x1, y1, z0=0.0, h=2.5) -> dict[str, tuple]:
    """Floor, ceiling and four walls of a box room, all facing inwards. Wall keys name the
    direction the robot looks to see them."""
    z1 = z0 + h
    return {
        "floor": quad((x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0)),
        "ceiling": quad((x0, y0, z1), (x0, y1, z1), (x1, y1, z1), (x1, y0, z1)),
        "+x": quad((x1, y1, z0), (x1, y0, z0), (x1, y0, z1), (x1, y1, z1)),
        "-x": quad((x0, y0, z0), (x0, y1, z0), (x0, y1, z1), (x0, y0, z1)),
        "+y": quad((x0, y1, z0), (x1, y1, z0), (x1, y1, z1), (x0, y1, z1)),
        "-y": quad((x1, y0, z0), (x0, y0, z0), (x0, y0, z1), (x1, y0, z1)),
    }


def pillar(x0, y0, x1, y1, h=1.0) -> list[tuple]:
    """The four sides and top of a box standing on the floor, facing outwards."""
    return [quad((x0, y0, 0), (x1, y0, 0), (x1, y0, h), (x0, y0, h)),
            quad((x1, y0, 0), (x1, y1, 0), (x1, y1, h), (x1, y0, h)),
            quad((x1, y1, 0), (x0, y1, 0), (x0, y1, h), (x1, y1, h)),
            quad((x0, y1, 0), (x0, y0, 0), (x0, y0, h), (x0, y1, h)),
            quad((x0, y0, h), (x1, y0, h), (x1, y1, h), (x0, y1, h))]


def _merge(parts: list[tuple]) -> tuple[np.ndarray, np.ndarray]:
    verts, faces, n = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + n)
        n += len(v)
    return np.concatenate(verts), np.concatenate(faces)


def textured_obj(folder: Path) -> Path:
    """A 5 m x 4 m room with a 0.6 m pillar at (3.5, 2): floor in one textured material,
    walls, ceiling and pillar in another (8x8 PNG textures of one colour each)."""
    folder.mkdir(parents=True, exist_ok=True)
    q = room_quads(0, 0, 5, 4)
    groups = {"floor": [q["floor"]],
              "wall": [q[k] for k in ("ceiling", "+x", "-x", "+y", "-y")]
              + pillar(3.2, 1.7, 3.8, 2.3)}
    for name, rgb in (("floor", FLOOR_RGB), ("wall", WALL_RGB)):
        cv2.imwrite(str(folder / f"{name}.png"), np.full((8, 8, 3), rgb[::-1], np.uint8))
    (folder / "room.mtl").write_text("".join(
        f"newmtl {n}\nKa 1 1 1\nKd 1 1 1\nmap_Kd {n}.png\n" for n in groups))
    lines, base = ["mtllib room.mtl"], 0
    for name, parts in groups.items():
        v, f = _merge(parts)
        lines += [f"v {x} {y} {z}" for x, y, z in v]
        lines += ["vt 0.25 0.25", "vt 0.75 0.25", "vt 0.75 0.75", "vt 0.25 0.75"] * (len(v) // 4)
        lines.append(f"usemtl {name}")
        lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in f + base + 1]
        base += len(v)
    path = folder / "room.obj"
    path.write_text("\n".join(lines) + "\n")
    return path


def coloured_ply(folder: Path) -> Path:
    """A 5 m x 4 m room with vertex colours: each wall its own colour, floor grey."""
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    q = room_quads(0, 0, 5, 4)
    colours = {"floor": (128, 128, 128), "ceiling": (230, 230, 230), **SIDE_RGB}
    v, f = _merge([q[k] for k in colours])
    rgb = np.repeat(np.array(list(colours.values()), np.uint8), 4, axis=0)
    mesh = trimesh.Trimesh(v, f, vertex_colors=np.c_[rgb, np.full(len(rgb), 255)],
                           process=False)
    path = folder / "mesh.ply"
    mesh.export(path)
    return path


def two_storey_glb(folder: Path) -> Path:
    """Two storeys, y up (as Habitat / Matterport GLB): a 4 m x 4 m room at height 0 and a
    6 m x 3 m room above it at 3 m, in face colours."""
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    scene = trimesh.Scene()
    for k, (x1, y1, z0, rgb) in enumerate(((4, 4, 0.0, (200, 120, 60)),
                                           (6, 3, 3.0, (60, 160, 200)))):
        q = room_quads(0, 0, x1, y1, z0, h=2.6)
        v, f = _merge(list(q.values()))
        v = np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1)  # z up -> y up
        mesh = trimesh.Trimesh(v, f, face_colors=np.tile([*rgb, 255], (len(f), 1)),
                               process=False)
        scene.add_geometry(mesh, node_name=f"storey{k}")
    path = folder / "house.glb"
    scene.export(path)
    return path


def ros_map(folder: Path, suffix: str = ".pgm", negate: bool = False, name: str = "map",
            **fields) -> Path:
    """A 7 m x 5 m map at 5 cm: outer walls, an inner wall with a 1.2 m door, an unknown
    corner (grey) and an occupied box; ``negate`` writes inverted values and says so."""
    img = np.full((100, 140), 254, np.uint8)  # row 0 = the top (max y)
    img[:4], img[-4:], img[:, :4], img[:, -4:] = 0, 0, 0, 0
    img[:, 68:72] = 0
    img[40:64, 68:72] = 254  # the door
    img[4:30, 110:136] = 205  # unknown corner
    img[70:80, 20:30] = 0  # a box
    if negate:
        img = 255 - img
    return write_ros_map(folder, img, name, suffix, negate=negate, **fields)


def write_ros_map(folder: Path, img: np.ndarray, name: str = "map", suffix: str = ".pgm",
                  resolution: float = 0.05, negate: bool = False, **fields) -> Path:
    """``img`` (row 0 = the top) as ``<name><suffix>`` and its map_server YAML, origin (-1, -2)."""
    folder.mkdir(parents=True, exist_ok=True)
    image = folder / f"{name}{suffix}"
    cv2.imwrite(str(image), img)
    doc = {"image": image.name, "resolution": resolution, "origin": [-1.0, -2.0, 0.0],
           "negate": int(negate), "occupied_thresh": 0.65, "free_thresh": 0.196, **fields}
    path = folder / f"{name}.yaml"
    path.write_text("".join(f"{k}: {v}\n" for k, v in doc.items()))
    return path


def apartment_map(folder: Path, hall: float = 1.7) -> Path:
    """A furnished apartment like a user's scan, at 0.02 m/px: four rooms (5.2 m and 4.4 m by
    3.6 m) and a ``hall`` (m, square, empty) in the first one's corner, all joined by 0.4 m
    doors; the rooms are packed with 0.4 m furniture 0.4 m apart. About 54 m² of open floor,
    yet the 0.56 m robot fits only in the hall: about 1.2 m² for its centre."""
    px = 0.02
    wall, door, piece, pitch = 5, 20, 20, 40  # pixels: 0.1 m walls, 0.4 m doors and pieces
    widths, room_h = (6 * pitch + piece, 5 * pitch + piece), 4 * pitch + piece  # 0.4 m aisles
    img = np.zeros((2 * room_h + 3 * wall, sum(widths) + 3 * wall), np.uint8)
    side = round(hall / px)
    for r in range(2):
        for c in range(2):
            i, j = wall + r * (room_h + wall), wall + c * (widths[0] + wall)
            img[i:i + room_h, j:j + widths[c]] = 254
            for a in range(piece, room_h - piece, pitch):
                for b in range(piece, widths[c] - piece, pitch):
                    if r or c or a >= side + wall or b >= side + wall:  # none in the hall
                        img[i + a:i + a + piece, j + b:j + b + piece] = 0
    img[wall + side:2 * wall + side, wall:2 * wall + side] = 0  # the hall's walls
    img[wall:2 * wall + side, wall + side:2 * wall + side] = 0
    img[wall + side:2 * wall + side, wall + side // 2:wall + side // 2 + door] = 254  # its door
    mid_i, mid_j = wall + room_h, wall + widths[0]  # the inner walls' first pixels
    for b in (wall + widths[0] // 2, mid_j + wall + widths[1] // 2):
        img[mid_i:mid_i + wall, b:b + door] = 254  # doors through the horizontal wall
    for a in (wall + room_h // 2, mid_i + wall + room_h // 2):
        img[a:a + door, mid_j:mid_j + wall] = 254  # and through the vertical one
    return write_ros_map(folder, img, "apartment", resolution=px)
