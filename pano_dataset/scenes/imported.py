"""Mesh scans (OBJ, GLB/glTF, PLY) as scenes: converted once into OBJ bodies TinyRenderer
draws as the scan looks, their floors detected, rasterized for the navigation map.

TinyRenderer ignores vertex colours, uses only a mesh's first material's texture and loads
OBJ files only; pybullet fails on meshes above 131,072 vertices. So every material becomes
its own body with its own texture, vertex and face colours are baked into a texture (one
texel per triangle), and a material with more than ``MAX_FACES`` triangles is cut into
spatial tiles of ``TILE`` metres (and those into chunks of at most ``MAX_FACES``). The
simulator skips the bodies outside the camera's view frustum. Bodies are written as OBJ +
MTL + PNG into a cache folder beside the scan, keyed by the hash of its files and the import
options (files written atomically, ``meta.json`` last).

Every trimesh call on the user's file is guarded: a file it cannot read is a one-line
``PanoError``; a colour, material or texture it cannot give makes the mesh flat-coloured
(``FALLBACK_RGB`` where no colour is known), said in one warning line per scene.
"""

from __future__ import annotations

import io
import json
import logging
import math
import warnings
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..atomic import atomic_write
from ..errors import PanoError
from ..hashing import files_sha256, json_sha256
from .mesh import write_png
from .sources import ImportOptions, cache_folder, caught, check_file, debug
from .spec import LOCAL, Occupancy, Rect

IMPORT_VERSION = "pano-mesh-1"
CACHE_VERSION = 2  # of the cache folder's layout (2: meta.json holds the import's warning)
FALLBACK_RGB = (102, 102, 102)  # a mesh whose file gives no usable colour (trimesh's default)
MAX_FACES = 40_000  # per body: 3 vertices per triangle stays below pybullet's 131,072
TILE = 2.0  # m: side of the spatial tiles a large material is cut into
UP_FACING = 0.87  # normal z of a surface the robot can stand on (within 30 degrees of level)
FLOOR_TOL = 0.05  # m: support surfaces this far above or below the floor level still carry it
MIN_FLOOR_AREA = 1.0  # m² of level surface that makes a floor
MIN_STOREY = 1.8  # m: levels closer than this to a larger one are furniture, not floors
BIN = 0.02  # m: height histogram bin of the floor detection
PAD = 0.5  # m of map around the floor

log = logging.getLogger(__name__)
_warned: set[Path] = set()  # the conversions whose warning this process has given


@dataclass(frozen=True)
class Floor:
    """A storey: the height of its floor surface and its level area."""

    z: float
    area: float


@dataclass(frozen=True)
class Body:
    """One visual body: its OBJ file and the corners of its bounding box (scan coordinates)."""

    obj: Path
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]


@dataclass
class MeshScene:
    """An imported mesh scan on one of its floors (the floor is moved to z = 0)."""

    name: str
    source: dict  # path, format, sha256 of the files, options
    floors: list[Floor]
    floor: Floor
    triangles: np.ndarray  # (F, 3, 3) float32: the scan with up axis and scale applied
    bodies: list[Body]
    bounds: Rect = (0.0, 0.0, 0.0, 0.0)
    rooms: list = field(default_factory=list)
    doors: list = field(default_factory=list)
    _occupancy: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        support = self.triangles[_support_mask(self._shifted())]
        if not len(support):
            raise PanoError(f"{self.source['path']}: no level floor surface at z = "
                            f"{self.floor.z:.2f} m")
        lo, hi = support[..., :2].min((0, 1)), support[..., :2].max((0, 1))
        self.bounds = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    def _shifted(self) -> np.ndarray:
        t = self.triangles.astype(np.float64)
        t[..., 2] -= self.floor.z
        return t

    @property
    def visual_offset(self) -> tuple[float, float, float]:
        """Where the bodies go so that the chosen floor is at z = 0."""
        return (0.0, 0.0, -self.floor.z)

    @property
    def sha256(self) -> str:
        """Covers the source files, the up axis, the scale and the floor (not the name)."""
        return json_sha256({"generator": IMPORT_VERSION, "sources": self.source["sha256"],
                       "up_axis": self.source["options"]["up_axis"],
                       "scale": self.source["options"]["scale"],
                       "floor_z": round(self.floor.z, 4)})

    @property
    def floor_area(self) -> float:
        return self.floor.area

    @property
    def caption(self) -> str:
        k = self.floors.index(self.floor) if self.floor in self.floors else "range"
        return (f"{self.name}: {len(self.triangles):,} triangles, floor {k} of "
                f"{len(self.floors)} at z = {self.floor.z:.2f} m ({self.floor.area:.0f} m² level)")

    def to_dict(self) -> dict:
        source = {k: v for k, v in self.source.items() if k not in LOCAL}
        return {"name": self.name, "generator": IMPORT_VERSION, "source": source,
                "floors": [[round(f.z, 4), round(f.area, 3)] for f in self.floors],
                "floor": [round(self.floor.z, 4), round(self.floor.area, 3)],
                "triangles": len(self.triangles), "bodies": len(self.bodies),
                "bounds": [round(v, 4) for v in self.bounds]}

    def occupancy(self, z_lo: float, z_hi: float, resolution: float) -> Occupancy:
        """Support: level surfaces within ``FLOOR_TOL`` of the floor (small holes closed);
        blocked: every other triangle's part inside the band ``z_lo < z < z_hi`` (computed
        once per band: the navigation map and the simulator's collisions share it)."""
        key = (z_lo, z_hi, resolution)
        if key not in self._occupancy:
            self._occupancy[key] = self._rasterize_band(z_lo, z_hi, resolution)
        return self._occupancy[key]

    def _rasterize_band(self, z_lo: float, z_hi: float, resolution: float) -> Occupancy:
        from scipy import ndimage

        t = self._shifted()
        support = _support_mask(t)
        x0, y0, x1, y1 = self.bounds
        origin = (x0 - PAD, y0 - PAD)
        shape = (int(math.ceil((y1 - y0 + 2 * PAD) / resolution)),
                 int(math.ceil((x1 - x0 + 2 * PAD) / resolution)))
        floor = _rasterize(list(t[support]), origin, resolution, shape)
        floor |= ndimage.binary_closing(floor, np.ones((3, 3), bool), iterations=2)
        zmin, zmax = t[..., 2].min(1), t[..., 2].max(1)
        band = ~support & (zmin < z_hi) & (zmax > z_lo)
        inside = band & (zmin >= z_lo) & (zmax <= z_hi)
        polygons = list(t[inside]) + [_clip(tri, z_lo, z_hi) for tri in t[band & ~inside]]
        blocked = _rasterize([p for p in polygons if len(p)], origin, resolution, shape)
        return Occupancy(origin, resolution, floor, blocked)


def _normals(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals and areas of triangles (F, 3, 3)."""
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    length = np.linalg.norm(n, axis=1)
    return n / np.maximum(length, 1e-12)[:, None], length / 2


def _support_mask(t: np.ndarray) -> np.ndarray:
    """Level, upward-facing triangles at the floor (z = 0 in ``t``)."""
    n, _ = _normals(t)
    return (n[:, 2] > UP_FACING) & (np.abs(t[..., 2]).max(1) <= FLOOR_TOL)


def _clip(tri: np.ndarray, z_lo: float, z_hi: float) -> np.ndarray:
    """The part of a triangle between two heights, as a polygon (Sutherland-Hodgman)."""
    poly = list(tri)
    for z, keep_above in ((z_lo, True), (z_hi, False)):
        out = []
        for a, b in zip(poly, poly[1:] + poly[:1], strict=True):
            a_in, b_in = (a[2] >= z) == keep_above, (b[2] >= z) == keep_above
            if a_in:
                out.append(a)
            if a_in != b_in:
                out.append(a + (b - a) * ((z - a[2]) / (b[2] - a[2])))
        poly = out
        if not poly:
            break
    return np.array(poly).reshape(-1, 3)


def _rasterize(polygons: list[np.ndarray], origin, resolution: float,
               shape: tuple[int, int]) -> np.ndarray:
    """Cells covered by the polygons' footprints (edges included, so walls seen edge-on
    still mark their line)."""
    import cv2

    grid = np.zeros(shape, np.uint8)
    scale = 16 / resolution  # cv2 fixed point with 4 fractional bits; pixel centres at .5
    o = np.array([origin[0] + resolution / 2, origin[1] + resolution / 2])
    for p in polygons:
        pts = np.rint((p[:, :2] - o) * scale).astype(np.int32)
        cv2.fillConvexPoly(grid, pts, 1, lineType=cv2.LINE_8, shift=4)
    return grid.astype(bool)


def _up_facing(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid heights and areas of the upward-facing triangles."""
    t = triangles.astype(np.float64)
    n, area = _normals(t)
    up = n[:, 2] > UP_FACING
    return t[up][..., 2].mean(1), area[up]


def _level_areas(z: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, float]:
    """Area within +-2 bins (+-4 cm) of every ``BIN`` bin of height, and bin 0's height."""
    lo = math.floor(z.min() / BIN)
    bins = np.bincount(np.floor(z / BIN).astype(np.int64) - lo, weights=a)
    return np.convolve(bins, np.ones(5), mode="same"), lo * BIN


def _level(z: np.ndarray, a: np.ndarray, k: int, base: float) -> Floor:
    """The floor at bin ``k``: area-weighted height and area within ``FLOOR_TOL``."""
    near = np.abs(z - (base + (k + 0.5) * BIN)) <= FLOOR_TOL
    return Floor(float(np.average(z[near], weights=a[near])), float(a[near].sum()))


def detect_floors(triangles: np.ndarray) -> list[Floor]:
    """Storeys from the area of upward-facing triangles by height: the largest levels of at
    least ``MIN_FLOOR_AREA``, each ``MIN_STOREY`` from a larger one, lowest first."""
    z, a = _up_facing(triangles)
    if not len(z):
        return []
    window, base = _level_areas(z, a)
    chosen: list[int] = []
    for k in np.argsort(-window, kind="stable"):
        if window[k] < MIN_FLOOR_AREA:
            break
        if all(abs(int(k) - c) * BIN >= MIN_STOREY for c in chosen):
            chosen.append(int(k))
    return [_level(z, a, k, base) for k in sorted(chosen)]


def floor_in_range(triangles: np.ndarray, lo: float, hi: float) -> Floor | None:
    """The level with the most upward-facing area between heights ``lo`` and ``hi``."""
    z, a = _up_facing(triangles)
    sel = (z >= lo) & (z <= hi)
    if a[sel].sum() < MIN_FLOOR_AREA:
        return None
    window, base = _level_areas(z[sel], a[sel])
    return _level(z[sel], a[sel], int(np.argmax(window)), base)


# ---------------------------------------------------------------------------- loading
def source_files(path: Path) -> list[Path]:
    """The scan and the files it refers to (an OBJ's MTL libraries and their textures, a
    glTF's buffers and images) that exist."""
    files = [path]
    suffix = path.suffix.lower()
    if suffix == ".obj":
        for mtl in _mtl_libraries(path):
            if mtl.is_file():
                files.append(mtl)
                files += [mtl.parent / ln.split()[-1] for ln in _lines(mtl)
                          if ln.startswith("map_") and len(ln.split()) > 1]
    elif suffix == ".gltf":
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError):
            doc = {}
        files += [path.parent / item["uri"] for key in ("buffers", "images")
                  for item in doc.get(key, []) if "uri" in item
                  and not item["uri"].startswith("data:")]
    return list(dict.fromkeys(f for f in files if f.is_file()))


def _lines(path: Path) -> list[str]:
    try:
        with open(path, errors="replace") as f:
            return [ln.strip() for ln in f]
    except OSError:
        return []


def _mtl_libraries(obj: Path) -> list[Path]:
    """The MTL files an OBJ names (``mtllib``), whether they exist or not."""
    return [obj.parent / ln.split(None, 1)[1].strip() for ln in _lines(obj)
            if ln.startswith("mtllib ") and len(ln.split(None, 1)) > 1]


@dataclass
class Mtl:
    """What an OBJ's MTL libraries say, to tell why a material lost its colour (trimesh gives
    a material without ``Kd`` its default grey and drops a texture it cannot read)."""

    kd: dict[str, bool] = field(default_factory=dict)  # material name: has a Kd colour
    texture: dict[str, str] = field(default_factory=dict)  # material name: its map_Kd file
    missing: list[str] = field(default_factory=list)  # libraries named but not found


def read_mtl(path: Path) -> Mtl:
    """The MTL facts of an OBJ (empty for other formats)."""
    mtl = Mtl()
    if path.suffix.lower() != ".obj":
        return mtl
    for library in _mtl_libraries(path):
        if not library.is_file():
            mtl.missing.append(library.name)
            continue
        name = None
        for line in _lines(library):
            key, _, value = line.partition(" ")
            key, value = key.lower(), value.strip()
            if key == "newmtl":
                name = value
                mtl.kd[name] = False
            elif name is not None and key == "kd":
                mtl.kd[name] = True
            elif name is not None and key == "map_kd" and value:
                mtl.texture[name] = value.split()[-1]
    return mtl


def load_mesh(path: Path, options: ImportOptions, name: str) -> MeshScene:
    """The scan at ``path`` on the floor the options pick, converted (or found in the cache)."""
    path = Path(path).absolute()
    check_file(path)
    files = source_files(path)
    sha, each = files_sha256(files, path.parent)
    key = json_sha256({"generator": IMPORT_VERSION, "cache": CACHE_VERSION, "sources": sha,
                       "up_axis": options.up_axis, "scale": options.scale})
    folder = cache_folder(path, key)
    meta_path = folder / "meta.json"
    if meta_path.is_file() and not debug():  # under debug, convert again to show what failed
        meta = json.loads(meta_path.read_text())
        triangles = np.load(folder / "triangles.npy")
    else:
        triangles, meta = _convert(path, options, folder)
    if meta["warning"] and folder not in _warned:  # once, however often the scene is opened
        _warned.add(folder)
        log.warning(meta["warning"])
    floors = [Floor(*f) for f in meta["floors"]]
    floor = _choose_floor(path, triangles, floors, options)
    source = {"path": str(path), "format": path.suffix.lower().lstrip("."), "sha256": sha,
              "files": each, "options": options.to_dict(), "cache": str(folder)}
    bodies = [Body(folder / b["obj"], tuple(b["lo"]), tuple(b["hi"])) for b in meta["bodies"]]
    return MeshScene(name, source, floors, floor, triangles, bodies)


def _choose_floor(path: Path, triangles: np.ndarray, floors: list[Floor],
                  options: ImportOptions) -> Floor:
    listing = ", ".join(f"{k}: z = {f.z:.2f} m ({f.area:.0f} m²)" for k, f in enumerate(floors))
    if options.floor_range is not None:
        lo, hi = options.floor_range
        floor = floor_in_range(triangles, lo, hi)
        if floor is None:
            raise PanoError(f"{path}: no floor between z = {lo} and {hi} m (floors found: "
                            f"{listing or 'none'})")
        return floor
    if not floors:
        raise PanoError(f"{path}: no floor found (no level upward-facing surface of "
                        f"{MIN_FLOOR_AREA:.0f} m² or more); with another up axis? "
                        "(--up-axis y for Habitat/Matterport GLB)")
    k = options.floor or 0
    if k >= len(floors):
        raise PanoError(f"{path}: no floor {k}; floors found: {listing}")
    return floors[k]


def _read(path: Path) -> tuple[list, str | None]:
    """The scan's triangle meshes with their transforms applied (trimesh; every instance of
    a mesh the scene graph places more than once), and why their materials were not read
    (None where they were): an OBJ or PLY whose materials fail is read again without them."""
    import trimesh

    def load(**kwargs) -> tuple[list, int]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            geometry = trimesh.load(str(path), force="scene", process=False, **kwargs).dump()
            meshes = [g for g in geometry if isinstance(g, trimesh.Trimesh) and len(g.faces)]
            points = sum(len(g.vertices) for g in geometry if isinstance(g, trimesh.PointCloud))
        return meshes, points

    unread = None
    try:
        meshes, points = load()
    except Exception as exc:  # trimesh raises many kinds on a bad file
        detail = caught(exc)
        refusal = PanoError(f"{path}: cannot read this mesh ({detail})")
        if path.suffix.lower() not in (".obj", ".ply"):  # trimesh skips materials of these
            raise refusal from None
        try:
            meshes, points = load(skip_materials=True)
        except Exception:  # the geometry fails too: the first failure says why
            raise refusal from None
        unread = f"materials not readable ({detail})"
    if not meshes:
        hint = (f" (a point cloud of {points:,} points: reconstruct a surface mesh from it "
                "first, e.g. by Poisson reconstruction)" if points else "")
        raise PanoError(f"{path}: the mesh has no triangles{hint}")
    return meshes, unread


def _transform(vertices: np.ndarray, options: ImportOptions) -> np.ndarray:
    v = np.asarray(vertices, np.float64)
    if options.up_axis == "y":  # y up (glTF, Habitat): (x, y, z) -> (x, -z, y)
        v = np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)
    return v * options.scale


def _look(mesh, mtl: Mtl, unread: str | None
          ) -> tuple[tuple[np.ndarray, np.ndarray] | None, np.ndarray | None, str | None]:
    """How a mesh is drawn: its texture (RGB image, UV per vertex), else a colour per
    triangle; and why it fell back to a flat colour (None where it did not). ``unread``: why
    the file was read without its materials (every mesh is then ``FALLBACK_RGB``)."""
    if unread:
        return None, _flat(FALLBACK_RGB, len(mesh.faces)), unread
    textured, lost = _texture(mesh, mtl)
    if textured is not None:
        return textured, None, None
    return None, *_face_colours(mesh, mtl, lost)


def _flat(rgb, n: int) -> np.ndarray:
    return np.tile(np.asarray(rgb, np.uint8)[:3], (n, 1))


def _texture(mesh, mtl: Mtl) -> tuple[tuple[np.ndarray, np.ndarray] | None, str | None]:
    """(RGB image, UV per vertex) of a textured mesh, else None; and why the texture its
    material names could not be used (None where it names none, or it could)."""
    from trimesh.visual import TextureVisuals

    try:
        visual = mesh.visual
        if not isinstance(visual, TextureVisuals):
            return None, None
        material, uv = visual.material, visual.uv
        image = getattr(material, "image", None) or getattr(material, "baseColorTexture", None)
        name = getattr(material, "name", None)
    except Exception as exc:
        return None, f"unreadable material ({caught(exc)})"
    texture = f"texture {mtl.texture[name]!r}" if name in mtl.texture else "its texture"
    if image is None:
        return None, f"{texture} missing or not decodable" if name in mtl.texture else None
    if uv is None or len(uv) != len(mesh.vertices):
        return None, f"{texture} has no UV coordinates"
    try:
        rgb = np.asarray(image.convert("RGB"))
    except Exception as exc:  # PIL decodes lazily: a truncated image fails here
        return None, f"{texture} not decodable ({caught(exc)})"
    return (rgb, np.asarray(uv, np.float64)), None


def _face_colours(mesh, mtl: Mtl, lost: str | None) -> tuple[np.ndarray, str | None]:
    """RGB per triangle of a mesh drawn without texture: its face or vertex colours, else its
    material's colour, else ``FALLBACK_RGB``; and why it fell back to a flat colour (``lost``:
    why its texture could not be used), None where it did not."""
    from trimesh.visual import TextureVisuals

    n = len(mesh.faces)
    try:
        visual = mesh.visual
        if isinstance(visual, TextureVisuals):
            material = visual.material
            name = getattr(material, "name", None)
        else:
            colours = np.asarray(visual.face_colors) if visual.defined else None
    except Exception as exc:
        return _flat(FALLBACK_RGB, n), f"unreadable colours ({caught(exc)})"
    if isinstance(visual, TextureVisuals):
        colour = _material_colour(material, mtl.kd.get(name, True))
        if colour is None:
            return _flat(FALLBACK_RGB, n), lost or f"material {name!r} has no Kd"
        return _flat(colour, n), lost and f"{lost}: drawn in its material's colour"
    if colours is None:
        missing = f" (MTL {', '.join(mtl.missing)} not found)" if mtl.missing else ""
        return _flat(FALLBACK_RGB, n), f"no material or colour{missing}"
    if colours.shape != (n, 4):
        return _flat(FALLBACK_RGB, n), f"{colours.shape} face colours for {n} faces"
    return colours[:, :3].astype(np.uint8), None


def _material_colour(material, has_kd: bool):
    """An OBJ material's ``Kd`` (None where its MTL gives none), a glTF material's base colour
    (glTF's default, white, where it gives none); None for other materials."""
    from trimesh.visual.material import PBRMaterial, SimpleMaterial

    if isinstance(material, SimpleMaterial):
        return material.diffuse if has_kd else None
    if isinstance(material, PBRMaterial):
        factor = material.baseColorFactor
        return (255, 255, 255) if factor is None else factor
    return None


def _convert(path: Path, options: ImportOptions, folder: Path) -> tuple[np.ndarray, dict]:
    """Write the bodies, the triangles and ``meta.json`` (last) into ``folder``."""
    meshes, unread = _read(path)
    mtl = read_mtl(path)
    folder.mkdir(parents=True, exist_ok=True)
    triangles, bodies = [], []
    baked_tris, baked_colours = [], []
    fallbacks, dropped = [], 0
    for mesh in meshes:
        v = _transform(mesh.vertices, options)
        faces = np.asarray(mesh.faces, np.int64)
        finite = np.isfinite(v[faces]).all((1, 2))
        dropped += int((~finite).sum())
        faces = faces[finite]
        if not len(faces):
            continue
        tris = v[faces]
        triangles.append(tris.astype(np.float32))
        textured, colours, why = _look(mesh, mtl, unread)
        fallbacks += [why] if why else []
        if textured is None:
            baked_tris.append(tris)
            baked_colours.append(colours[finite])
            continue
        image, uv = textured
        png = f"texture-{len(bodies):04d}.png"
        write_png(folder / png, image)
        for sel in _chunks(tris):
            bodies.append(_write_body(folder, len(bodies), tris[sel], uv[faces[sel]], png))
    if baked_tris:
        tris, colours = np.concatenate(baked_tris), np.concatenate(baked_colours)
        for sel in _chunks(tris):
            image, uvs = _bake(colours[sel])
            png = f"baked-{len(bodies):04d}.png"
            write_png(folder / png, image)
            bodies.append(_write_body(folder, len(bodies), tris[sel], uvs, png))
    if not triangles:
        raise PanoError(f"{path}: the mesh has no triangles with finite vertices")
    triangles = np.concatenate(triangles)
    meta = {"generator": IMPORT_VERSION, "bodies": bodies,
            "floors": [[f.z, f.area] for f in detect_floors(triangles)],
            "warning": _warning(path, len(meshes), fallbacks, dropped)}

    def save(tmp: str) -> None:
        with open(tmp, "wb") as f:
            np.save(f, triangles)

    atomic_write(folder / "triangles.npy", save)
    atomic_write(folder / "meta.json", lambda tmp: Path(tmp).write_text(json.dumps(meta)))
    return triangles, meta


def _warning(path: Path, meshes: int, fallbacks: list[str], dropped: int) -> str | None:
    """The one line that says what of the file could not be used (None where all was):
    meshes drawn in a flat colour and why (the three commonest reasons), dropped triangles."""
    parts = []
    if fallbacks:
        common = Counter(fallbacks).most_common()
        reasons = "; ".join(f"{why} ({k})" if k > 1 else why for why, k in common[:3])
        more = f"; {len(common) - 3} more reasons" if len(common) > 3 else ""
        parts.append(f"{len(fallbacks)} of {meshes} meshes drawn in a flat fallback colour "
                     f"(RGB {FALLBACK_RGB} unless said otherwise): {reasons}{more}")
    if dropped:
        parts.append(f"{dropped:,} triangle(s) with non-finite vertices dropped")
    return f"{path}: " + "; ".join(parts) if parts else None


def _chunks(tris: np.ndarray) -> list[np.ndarray]:
    """Triangle indices per body: all of them when they fit one body, else by spatial tile
    of ``TILE`` metres (by centroid), each tile cut into pieces of at most ``MAX_FACES``."""
    if len(tris) <= MAX_FACES:
        return [np.arange(len(tris))]
    key = np.floor(tris.mean(1)[:, :2] / TILE).astype(np.int64)
    order = np.lexsort((key[:, 1], key[:, 0]))
    breaks = np.flatnonzero((np.diff(key[order], axis=0) != 0).any(1)) + 1
    return [tile[k:k + MAX_FACES] for tile in np.split(order, breaks)
            for k in range(0, len(tile), MAX_FACES)]


def _bake(colours: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A texture with one texel per triangle's colour and each triangle's UVs (F, 3, 2) at
    the centre of its texel, so the triangle renders in exactly that colour."""
    n = len(colours)
    side = 4
    while side * side < n:
        side *= 2
    image = np.zeros((side, side, 3), np.uint8)
    rows, cols = np.divmod(np.arange(n), side)
    image[rows, cols] = colours
    uv = np.stack([(cols + 0.5) / side, 1.0 - (rows + 0.5) / side], axis=1)  # row 0 is v = 1
    return image, np.repeat(uv[:, None, :], 3, axis=1)


def _write_body(folder: Path, k: int, tris: np.ndarray, uvs: np.ndarray, png: str) -> dict:
    """One body: ``body-K.obj`` + ``.mtl`` with one textured material, flat normals; returns
    its entry of ``meta.json`` (file name and bounding box)."""
    name = f"body-{k:04d}"
    normals, _ = _normals(tris)
    n = len(tris)
    buf = io.StringIO()
    buf.write(f"# pano {IMPORT_VERSION}\nmtllib {name}.mtl\no {name}\n")
    np.savetxt(buf, tris.reshape(-1, 3), fmt="v %.5f %.5f %.5f")
    np.savetxt(buf, uvs.reshape(-1, 2), fmt="vt %.6f %.6f")
    np.savetxt(buf, normals, fmt="vn %.4f %.4f %.4f")
    buf.write("usemtl m\n")
    idx = np.arange(3 * n).reshape(n, 3) + 1
    nidx = np.arange(n) + 1
    cols = np.stack([idx[:, 0], idx[:, 0], nidx, idx[:, 1], idx[:, 1], nidx,
                     idx[:, 2], idx[:, 2], nidx], axis=1)
    np.savetxt(buf, cols, fmt="f %d/%d/%d %d/%d/%d %d/%d/%d")
    atomic_write(folder / f"{name}.mtl", lambda tmp: Path(tmp).write_text(
        f"newmtl m\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nmap_Kd {png}\n"))
    atomic_write(folder / f"{name}.obj", lambda tmp: Path(tmp).write_text(buf.getvalue()))
    return {"obj": f"{name}.obj", "lo": tris.reshape(-1, 3).min(0).tolist(),
            "hi": tris.reshape(-1, 3).max(0).tolist()}
