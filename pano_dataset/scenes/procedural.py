"""Procedural indoor floors: rooms joined by doors, corridors, furniture and textures.

A floor plan is a tiling of a rectangle into cells (rooms and corridors). Houses split the
rectangle recursively (binary space partition); office-like areas put rooms in bands on both
sides of corridors. Walls run along the cell boundaries, each cell drawing the half of the
wall that faces it in its own texture. The whole plan is scaled so that the floor inside the
walls matches the requested area, then furnished. Every random choice comes from a generator
seeded by the plan's name, so a name always gives the same scene.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .spec import Box, Door, Rect, Room, Scene
from .textures import Material

GENERATOR_VERSION = "pano-procedural-1"
WALL_T = 0.12  # wall thickness (m)
WALL_H = 2.6  # wall height (m)
DOOR_H = 2.1  # door opening height (m)
CORRIDOR_W = 2.0  # clear corridor width (m)
MIN_ROOM = 2.4  # smallest clear room side (m)
JAMB = 0.3  # wall left on each side of a door (m)
ROBOT_CHECK_RADIUS = 0.34  # radius kept passable inside rooms when placing furniture (m)
GOLDEN = 0.618033988749895


@dataclass(frozen=True)
class FloorPlanSpec:
    """What a procedural floor must be: floor area inside the walls, number of rooms
    (corridors not counted), outline aspect ratio and corridor layout."""

    name: str
    area: float
    rooms: int
    aspect: float = 1.3
    corridors: int = 0  # horizontal corridors; 0 = a house without corridors
    loop: bool = False  # offices: a vertical corridor at both ends instead of one

    @property
    def seed(self) -> int:
        digest = hashlib.sha256(f"{GENERATOR_VERSION}:{self.name}".encode()).digest()
        return int.from_bytes(digest[:8], "little")


@dataclass
class _Cell:
    rect: Rect
    kind: str  # room | corridor


# ----------------------------------------------------------------------------- layout


def _house_cells(spec: FloorPlanSpec, scale: float) -> list[_Cell]:
    rng = np.random.default_rng(spec.seed)
    w, h = scale * math.sqrt(spec.aspect), scale / math.sqrt(spec.aspect)
    leaves: list[Rect] = [(0.0, 0.0, w, h)]
    while len(leaves) < spec.rooms:
        i = max(range(len(leaves)), key=lambda k: _area(leaves[k]))
        x0, y0, x1, y1 = leaves.pop(i)
        along_x = (x1 - x0) >= (y1 - y0)
        length = (x1 - x0) if along_x else (y1 - y0)
        lo = min(0.5, (MIN_ROOM + WALL_T) / length)
        f = float(np.clip(rng.uniform(0.36, 0.64), lo, 1.0 - lo))
        if along_x:
            xs = x0 + f * (x1 - x0)
            leaves[i:i] = [(x0, y0, xs, y1), (xs, y0, x1, y1)]
        else:
            ys = y0 + f * (y1 - y0)
            leaves[i:i] = [(x0, y0, x1, ys), (x0, ys, x1, y1)]
    return [_Cell(r, "room") for r in leaves]


def _office_cells(spec: FloorPlanSpec, scale: float) -> list[_Cell]:
    """Bands of rooms on both sides of each horizontal corridor, joined by vertical ones."""
    rng = np.random.default_rng(spec.seed)
    k = spec.corridors
    cw = CORRIDOR_W + WALL_T  # cell width of a corridor
    depth = scale  # cell depth of a band of rooms
    height = 2 * k * depth + k * cw
    width = spec.aspect * height
    n_vertical = 2 if spec.loop else 1
    xl, xr = cw, width - (cw if spec.loop else 0.0)

    ys = [0.0]
    kinds = []
    for _ in range(k):
        for kind, d in (("room", depth), ("corridor", cw), ("room", depth)):
            ys.append(ys[-1] + d)
            kinds.append(kind)
    bands = [i for i, kind in enumerate(kinds) if kind == "room"]
    per_band = [spec.rooms // len(bands)] * len(bands)
    for j in range(spec.rooms - sum(per_band)):
        per_band[j] += 1

    cells = [_Cell((0.0, 0.0, cw, height), "corridor")]
    if n_vertical == 2:
        cells.append(_Cell((xr, 0.0, width, height), "corridor"))
    n = 0
    for i, kind in enumerate(kinds):
        y0, y1 = ys[i], ys[i + 1]
        if kind == "corridor":
            cells.append(_Cell((xl, y0, xr, y1), "corridor"))
            continue
        count = per_band[n]
        n += 1
        weights = 0.7 + 0.6 * rng.random(count)
        edges = xl + np.concatenate([[0.0], np.cumsum(weights) / weights.sum()]) * (xr - xl)
        edges[-1] = xr
        cells += [_Cell((float(edges[j]), y0, float(edges[j + 1]), y1), "room")
                  for j in range(count)]
    return cells


def _area(r: Rect) -> float:
    return (r[2] - r[0]) * (r[3] - r[1])


def _interior(r: Rect) -> Rect:
    t = WALL_T / 2
    return (r[0] + t, r[1] + t, r[2] - t, r[3] - t)


def _shared_edge(a: Rect, b: Rect) -> tuple[str, float, float, float] | None:
    """The wall line two touching cells share: (axis, line coordinate, lo, hi), or None."""
    eps = 1e-9
    for line_a, line_b, axis in ((a[2], b[0], "y"), (a[0], b[2], "y"),
                                 (a[3], b[1], "x"), (a[1], b[3], "x")):
        if abs(line_a - line_b) < eps:
            lo, hi = (max(a[1], b[1]), min(a[3], b[3])) if axis == "y" else (
                max(a[0], b[0]), min(a[2], b[2]))
            if hi - lo > eps:
                return axis, line_a, lo, hi
    return None


def _door_width(rng: np.random.Generator) -> float:
    """Doors are 0.8-1.3 m wide; about a third are narrow (0.8-1.0 m)."""
    return float(rng.uniform(0.8, 1.0) if rng.random() < 0.35 else rng.uniform(1.0, 1.3))


def _doors(spec: FloorPlanSpec, cells: list[_Cell]) -> list[Door]:
    rng = np.random.default_rng(spec.seed + 1)
    pairs = []
    for i in range(len(cells)):
        for j in range(i + 1, len(cells)):
            edge = _shared_edge(cells[i].rect, cells[j].rect)
            if edge is not None:
                pairs.append((i, j, edge))
    chosen: list[tuple[int, int, tuple, float | None]] = []  # width None = open passage
    if spec.corridors == 0:
        # a random spanning tree over the rooms, plus a few extra doors for loops
        parent = list(range(len(cells)))

        def find(a: int) -> int:
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        order = rng.permutation(len(pairs))
        extra = rng.random(len(pairs))
        for k in order:
            i, j, edge = pairs[k]
            width = _door_width(rng)
            if edge[3] - edge[2] < width + 2 * JAMB + WALL_T:
                continue
            if find(i) != find(j):
                parent[find(i)] = find(j)
                chosen.append((i, j, edge, width))
            elif extra[k] < 0.2:
                chosen.append((i, j, edge, width))
    else:
        for i, j, edge in pairs:
            kinds = {cells[i].kind, cells[j].kind}
            u, width = rng.random(), _door_width(rng)
            fits = edge[3] - edge[2] >= width + 2 * JAMB + WALL_T
            if kinds == {"corridor"}:
                chosen.append((i, j, edge, None))
            elif kinds == {"room", "corridor"}:
                horizontal = edge[0] == "x"  # rooms meet their band's corridor on an x-wall
                if fits and (horizontal or u < 0.3):
                    chosen.append((i, j, edge, width))
            elif fits and u < 0.15:
                chosen.append((i, j, edge, width))

    doors = []
    for i, j, (axis, line, lo, hi), width in chosen:
        passage = width is None
        if passage:
            width, center = hi - lo - WALL_T, (lo + hi) / 2
        else:
            margin = JAMB + WALL_T / 2 + width / 2
            center = float(rng.uniform(lo + margin, hi - margin))
        xy = (center, line) if axis == "x" else (line, center)
        doors.append(Door(xy, width, axis, (i, j), WALL_T, passage=passage))
    return doors


def _layout(spec: FloorPlanSpec, scale: float) -> tuple[list[_Cell], list[Door]]:
    cells = (_office_cells if spec.corridors else _house_cells)(spec, scale)
    return cells, _doors(spec, cells)


def _floor_area(cells: list[_Cell], doors: list[Door]) -> float:
    return sum(_area(_interior(c.rect)) for c in cells) + sum(d.width * WALL_T for d in doors)


def _fit_scale(spec: FloorPlanSpec) -> float:
    """The plan scale whose floor area inside the walls equals the requested area."""
    lo, hi = 0.5, 200.0
    for _ in range(60):
        mid = (lo + hi) / 2
        if _floor_area(*_layout(spec, mid)) < spec.area:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


# ----------------------------------------------------------------------------- geometry


class _Builder:
    """Collects materials and boxes while a scene is assembled."""

    def __init__(self) -> None:
        self.materials: list[Material] = []
        self.boxes: list[Box] = []

    def material(self, name: str, pattern: str, hue: float, rng: np.random.Generator) -> int:
        self.materials.append(Material(name, pattern, float(hue) % 1.0,
                                       int(rng.integers(0, 2**31))))
        return len(self.materials) - 1

    def box(self, lo, hi, material: int, kind: str, period: float, faces: str) -> None:
        self.boxes.append(Box(tuple(map(float, lo)), tuple(map(float, hi)), material, kind,
                              period, faces))


def _gaps(doors: list[Door], axis: str, line: float) -> list[tuple[float, float]]:
    out = []
    for d in doors:
        if d.axis != axis:
            continue
        c_line = d.center[1] if axis == "x" else d.center[0]
        if abs(c_line - line) < 1e-9:
            c = d.center[0] if axis == "x" else d.center[1]
            out.append((c - d.width / 2, c + d.width / 2))
    return out


def _subtract(lo: float, hi: float, gaps: list[tuple[float, float]]) -> list[tuple[float, float]]:
    pieces = [(lo, hi)]
    for g0, g1 in gaps:
        pieces = [q for a, b in pieces for q in ((a, min(b, g0)), (max(a, g1), b))
                  if q[1] - q[0] > 1e-6]
    return pieces


def _walls(b: _Builder, cells: list[_Cell], doors: list[Door], wall_mat: list[int]) -> None:
    """Each cell draws the inner half of the walls around it, with gaps for the doors."""
    t = WALL_T / 2
    for c, mat in zip(cells, wall_mat, strict=True):
        x0, y0, x1, y1 = c.rect
        for axis, line, lo, hi, inward in (("x", y0, x0, x1, +1), ("x", y1, x0, x1, -1),
                                           ("y", x0, y0, y1, +1), ("y", x1, y0, y1, -1)):
            inner = line + inward * t
            for a, z in _subtract(lo, hi, _gaps(doors, axis, line)):
                if axis == "x":
                    lo3, hi3 = (a, min(line, inner), 0.0), (z, max(line, inner), WALL_H)
                    faces = "+x-x" + ("+y" if inward > 0 else "-y")
                else:
                    lo3, hi3 = (min(line, inner), a, 0.0), (max(line, inner), z, WALL_H)
                    faces = "+y-y" + ("+x" if inward > 0 else "-x")
                b.box(lo3, hi3, mat, "wall", 1.3, faces)
    for d in doors:
        if d.passage:
            continue
        mat = wall_mat[d.rooms[0]]
        cx, cy = d.center
        if d.axis == "x":
            lo3, hi3 = (cx - d.width / 2, cy - t, DOOR_H), (cx + d.width / 2, cy + t, WALL_H)
        else:
            lo3, hi3 = (cx - t, cy - d.width / 2, DOOR_H), (cx + t, cy + d.width / 2, WALL_H)
        b.box(lo3, hi3, mat, "lintel", 1.3, "+x-x+y-y-z")


# Furniture kinds: (length along the wall, depth into the room, height, pattern, legs)
_FURNITURE = {
    "cabinet": ((0.6, 1.6), (0.4, 0.6), (0.8, 1.0), "wood", False),
    "shelf": ((0.8, 1.8), (0.3, 0.45), (1.6, 2.0), "wood", False),
    "sofa": ((1.4, 2.2), (0.8, 0.95), (0.75, 0.9), "fabric", False),
    "bed": ((1.4, 1.8), (1.9, 2.1), (0.5, 0.6), "fabric", False),
    "desk": ((1.0, 1.6), (0.6, 0.8), (0.72, 0.76), "wood", True),
}


def _passable(interior: Rect, footprints: list[Rect], entries: list[tuple[float, float]]) -> bool:
    """True when, on a 5 cm grid, a robot can reach every door of the room from every other and
    the region that joins them holds most of the room's free floor."""
    res = 0.05
    x0, y0, x1, y1 = interior
    nx, ny = int(round((x1 - x0) / res)), int(round((y1 - y0) / res))
    free = np.ones((ny + 2, nx + 2), bool)
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    for fx0, fy0, fx1, fy1 in footprints:
        i0, i1 = int((fy0 - y0) / res) + 1, int(math.ceil((fy1 - y0) / res)) + 1
        j0, j1 = int((fx0 - x0) / res) + 1, int(math.ceil((fx1 - x0) / res)) + 1
        free[max(i0, 0):i1, max(j0, 0):j1] = False
    ok = ndimage.distance_transform_edt(free) * res > ROBOT_CHECK_RADIUS
    labels, _ = ndimage.label(ok)
    ids = set()
    for ex, ey in entries:
        i = min(max(int((ey - y0) / res) + 1, 0), ny + 1)
        j = min(max(int((ex - x0) / res) + 1, 0), nx + 1)
        ids.add(labels[i, j])
    if len(ids) != 1 or 0 in ids:
        return False
    (lab,) = ids
    return (labels == lab).sum() >= 0.5 * ok.sum()


def _furnish(b: _Builder, rng: np.random.Generator, cell: _Cell, cell_doors: list[Door],
             mats: tuple[int, int], picture_mats: list[int], house: bool) -> None:
    interior = _interior(cell.rect)
    x0, y0, x1, y1 = interior
    # a point just inside the room in front of each door: these must stay mutually reachable
    entries = []
    for d in cell_doors:
        cx, cy = d.center
        if d.axis == "x":
            entries.append((cx, cy + (0.45 if cy < (y0 + y1) / 2 else -0.45)))
        else:
            entries.append((cx + (0.45 if cx < (x0 + x1) / 2 else -0.45), cy))
    if len(entries) < 2:
        entries.append(((x0 + x1) / 2, (y0 + y1) / 2))
    footprints: list[Rect] = []
    placed: list[tuple[str, Rect, float]] = []  # side, footprint, height
    kinds = ["cabinet", "shelf", "sofa", "desk"] + (["bed"] if house else [])
    n_items = int(np.clip(round(_area(interior) / 7.0 + rng.uniform(-0.5, 1.5)), 1, 7))
    for _ in range(n_items * 6):
        if len(placed) >= n_items:
            break
        kind = kinds[int(rng.integers(len(kinds)))]
        (l0, l1), (d0, d1), (h0, h1), pattern, legs = _FURNITURE[kind]
        length, depth, height = rng.uniform(l0, l1), rng.uniform(d0, d1), rng.uniform(h0, h1)
        side = "SNWE"[int(rng.integers(4))]
        span = (x1 - x0) if side in "SN" else (y1 - y0)
        if length > span - 0.1 or depth > 0.45 * ((y1 - y0) if side in "SN" else (x1 - x0)):
            continue
        s = rng.uniform(0.02, span - length - 0.02)
        if side == "S":
            fp = (x0 + s, y0 + 0.01, x0 + s + length, y0 + 0.01 + depth)
        elif side == "N":
            fp = (x0 + s, y1 - 0.01 - depth, x0 + s + length, y1 - 0.01)
        elif side == "W":
            fp = (x0 + 0.01, y0 + s, x0 + 0.01 + depth, y0 + s + length)
        else:
            fp = (x1 - 0.01 - depth, y0 + s, x1 - 0.01, y0 + s + length)
        if any(_overlap(fp, q, 0.05) for q in footprints):
            continue
        if not _passable(interior, footprints + [fp], entries):
            continue
        footprints.append(fp)
        placed.append((side, fp, height))
        mat = mats[0] if pattern == "wood" else mats[1]
        _furniture_boxes(b, fp, height, mat, legs)
    # a table in the middle of a large room, if it leaves the room passable
    cx0, cy0 = x0 + 1.6, y0 + 1.6
    cx1, cy1 = x1 - 1.6, y1 - 1.6
    if cx1 - cx0 > 0.8 and cy1 - cy0 > 0.8 and rng.random() < 0.7:
        w = min(cx1 - cx0, rng.uniform(0.9, 2.4))
        hgt = min(cy1 - cy0, rng.uniform(0.8, 1.4))
        fx, fy = rng.uniform(cx0, cx1 - w), rng.uniform(cy0, cy1 - hgt)
        fp = (fx, fy, fx + w, fy + hgt)
        if not any(_overlap(fp, q, 0.05) for q in footprints) and _passable(
                interior, footprints + [fp], entries):
            footprints.append(fp)
            _furniture_boxes(b, fp, rng.uniform(0.72, 0.78), mats[0], True)
    _hang_pictures(b, rng, interior, cell_doors, placed, picture_mats)


def _overlap(a: Rect, b: Rect, margin: float) -> bool:
    return (a[0] < b[2] + margin and b[0] < a[2] + margin and a[1] < b[3] + margin
            and b[1] < a[3] + margin)


def _furniture_boxes(b: _Builder, fp: Rect, height: float, mat: int, legs: bool) -> None:
    x0, y0, x1, y1 = fp
    if not legs:
        b.box((x0, y0, 0.0), (x1, y1, height), mat, "furniture", 0.8, "+x-x+y-y+z")
        return
    top = 0.04
    b.box((x0, y0, height - top), (x1, y1, height), mat, "furniture", 0.8, "+x-x+y-y+z-z")
    leg = 0.05
    for lx, ly in ((x0, y0), (x1 - leg, y0), (x0, y1 - leg), (x1 - leg, y1 - leg)):
        b.box((lx, ly, 0.0), (lx + leg, ly + leg, height - top), mat, "furniture", 0.8,
              "+x-x+y-y")


def _hang_pictures(b: _Builder, rng: np.random.Generator, interior: Rect, doors: list[Door],
                   placed: list[tuple[str, Rect, float]], mats: list[int]) -> None:
    """Pictures on the walls above the robot's height band, clear of doors and tall furniture."""
    x0, y0, x1, y1 = interior
    for mat in mats:
        for _ in range(10):
            side = "SNWE"[int(rng.integers(4))]
            span = (x1 - x0) if side in "SN" else (y1 - y0)
            w, h = rng.uniform(0.5, 1.2), rng.uniform(0.4, 0.8)
            if w > span - 0.4:
                continue
            s = rng.uniform(0.2, span - w - 0.2)
            a0 = (x0 if side in "SN" else y0) + s
            a1 = a0 + w
            z0 = rng.uniform(1.3, 1.55)
            clash = False
            for d in doors:
                c = d.center[0] if d.axis == "x" else d.center[1]
                on_side = (d.axis == "x") == (side in "SN") and abs(
                    (d.center[1] if d.axis == "x" else d.center[0])
                    - {"S": y0, "N": y1, "W": x0, "E": x1}[side]) < WALL_T
                if on_side and a0 < c + d.width / 2 + 0.1 and c - d.width / 2 - 0.1 < a1:
                    clash = True
            for fside, fp, fh in placed:
                lo_, hi_ = (fp[0], fp[2]) if side in "SN" else (fp[1], fp[3])
                if fside == side and fh > z0 - 0.05 and a0 < hi_ and lo_ < a1:
                    clash = True
            if clash:
                continue
            t = 0.02
            if side == "S":
                lo3, hi3, faces = (a0, y0, z0), (a1, y0 + t, z0 + h), "+x-x+y+z-z"
            elif side == "N":
                lo3, hi3, faces = (a0, y1 - t, z0), (a1, y1, z0 + h), "+x-x-y+z-z"
            elif side == "W":
                lo3, hi3, faces = (x0, a0, z0), (x0 + t, a1, z0 + h), "+x+y-y+z-z"
            else:
                lo3, hi3, faces = (x1 - t, a0, z0), (x1, a1, z0 + h), "-x+y-y+z-z"
            b.box(lo3, hi3, mat, "picture", max(w, h), faces)
            break


def generate(spec: FloorPlanSpec) -> Scene:
    """Build the scene a floor plan spec describes (deterministic in the spec)."""
    scale = _fit_scale(spec)
    cells, doors = _layout(spec, scale)
    rng = np.random.default_rng(spec.seed + 2)
    b = _Builder()
    hue0 = rng.random()
    ceiling = b.material("ceiling", "ceiling", 0.0, rng)
    floor_mat, wall_mat, furniture_mats, picture_mats = [], [], [], []
    for i, c in enumerate(cells):
        hue = hue0 + i * GOLDEN
        label = f"{c.kind}{i}"
        if c.kind == "corridor":
            floor_mat.append(b.material(f"{label}/floor", "tiles", hue, rng))
            wall_mat.append(b.material(f"{label}/wall", "paint", hue, rng))
            furniture_mats.append((-1, -1))
            n_pics = 2
        else:
            floor_mat.append(b.material(f"{label}/floor", ("planks", "tiles", "carpet")[
                int(rng.integers(3))], hue, rng))
            wall_mat.append(b.material(f"{label}/wall", ("paint", "stripes", "wallpaper")[
                int(rng.integers(3))], hue + 0.05, rng))
            furniture_mats.append((b.material(f"{label}/wood", "wood", hue, rng),
                                   b.material(f"{label}/fabric", "fabric", hue + 0.33, rng)))
            n_pics = int(rng.integers(1, 4))
        picture_mats.append([b.material(f"{label}/picture{k}", "picture", rng.random(), rng)
                             for k in range(n_pics)])
    for c, m in zip(cells, floor_mat, strict=True):
        b.box((c.rect[0], c.rect[1], -0.05), (c.rect[2], c.rect[3], 0.0), m, "floor", 1.5, "+z")
    _walls(b, cells, doors, wall_mat)
    x_max = max(c.rect[2] for c in cells)
    y_max = max(c.rect[3] for c in cells)
    b.box((0.0, 0.0, WALL_H), (x_max, y_max, WALL_H + 0.05), ceiling, "ceiling", 3.0, "-z")
    for i, c in enumerate(cells):
        cell_doors = [d for d in doors if i in d.rooms]
        if c.kind == "corridor":
            _hang_pictures(b, rng, _interior(c.rect), cell_doors, [], picture_mats[i])
        else:
            _furnish(b, rng, c, cell_doors, furniture_mats[i], picture_mats[i],
                     house=spec.corridors == 0)

    rooms, n_room, n_corr = [], 0, 0
    for c in cells:
        if c.kind == "room":
            n_room += 1
            rooms.append(Room(f"room {n_room}", "room", _interior(c.rect)))
        else:
            n_corr += 1
            rooms.append(Room(f"corridor {n_corr}", "corridor", _interior(c.rect)))
    return Scene(
        name=spec.name, rooms=rooms, doors=doors, boxes=b.boxes, materials=b.materials,
        wall_height=WALL_H, bounds=(0.0, 0.0, x_max, y_max), generator=GENERATOR_VERSION,
        extra={"spec": {"area": spec.area, "rooms": spec.rooms, "aspect": spec.aspect,
                        "corridors": spec.corridors, "loop": spec.loop}},
    )
