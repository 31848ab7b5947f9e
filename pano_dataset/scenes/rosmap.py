"""ROS map_server maps (``map.yaml`` + PGM/PNG image) as box scenes: walls extruded from the
occupied and unknown cells that border free space, floors over the free cells, a ceiling;
textures vary by region (a watershed split of free space) so that views differ. The other
occupied and unknown cells are boxes too, with no face drawn: collision geometry only.

Cells are classified as map_server's trinary mode does: p = (255 - value) / 255 (value / 255
with ``negate: 1``); occupied where p > occupied_thresh, free where p < free_thresh, unknown
in between. Unknown cells are never free: they get walls where they meet free space and no
floor, so the navigation map blocks them.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy import ndimage

from ..errors import PanoError, first_line
from ..hashing import files_sha256
from .sources import ImportOptions, check_file
from .spec import Box, Scene
from .textures import Material

GENERATOR_VERSION = "pano-rosmap-1"
MODES = ("trinary", "scale")
REGION_SPACING = 2.0  # m: least distance between the centres of two texture regions
GOLDEN = 0.618033988749895
_WALLS = ("paint", "stripes", "wallpaper")
_FLOORS = ("planks", "tiles", "carpet")


def read_yaml(path: Path) -> dict:
    """The map_server fields, checked; ``image`` resolved beside the YAML file."""
    import yaml

    check_file(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise PanoError(f"{path}: not valid YAML ({first_line(exc)})") from None
    if not isinstance(doc, dict):
        raise PanoError(f"{path}: not a map_server map (expected a mapping with image, "
                        "resolution, origin)")
    for key in ("image", "resolution", "origin"):
        if key not in doc:
            raise PanoError(f"{path}: missing field {key!r}")

    def number(key, default=None, lo=None, hi=None):
        value = doc.get(key, default)
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(
            value) and (lo is None or value >= lo) and (hi is None or value <= hi)
        if not ok:
            raise PanoError(f"{path}: field {key!r} must be a number"
                            + (f" in [{lo}, {hi}]" if hi is not None else "")
                            + f", got {value!r}")
        return float(value)

    resolution = number("resolution")
    if resolution <= 0:
        raise PanoError(f"{path}: field 'resolution' must be positive, got {resolution}")
    origin = doc["origin"]
    if (not isinstance(origin, list) or len(origin) not in (2, 3) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in origin)):
        raise PanoError(f"{path}: field 'origin' must be [x, y, yaw], got {origin!r}")
    negate = doc.get("negate", 0)
    if negate not in (0, 1):  # True and False are 1 and 0 here
        raise PanoError(f"{path}: field 'negate' must be 0 or 1, got {negate!r}")
    occupied, free = number("occupied_thresh", 0.65, 0, 1), number("free_thresh", 0.196, 0, 1)
    if not free < occupied:
        raise PanoError(f"{path}: free_thresh {free} must be below occupied_thresh {occupied}")
    mode = doc.get("mode", "trinary")
    if mode not in MODES:
        raise PanoError(f"{path}: mode {mode!r} is not supported (use {' or '.join(MODES)})")
    if not isinstance(doc["image"], str) or not doc["image"]:
        raise PanoError(f"{path}: field 'image' must be a file name, got {doc['image']!r}")
    image = path.parent / doc["image"]
    if not image.is_file():
        raise PanoError(f"{path}: image {doc['image']} not found ({image})")
    return {"image": image, "resolution": resolution, "origin": [float(v) for v in origin[:2]],
            "negate": int(negate), "occupied_thresh": occupied, "free_thresh": free}


def classify(path: Path, fields: dict) -> tuple[np.ndarray, np.ndarray]:
    """(free, occupied) cell masks, row 0 at the lowest y (the image flipped)."""
    import cv2

    img = cv2.imread(str(fields["image"]), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise PanoError(f"{path}: cannot read image {fields['image'].name}")
    value = img.astype(np.float64) / (65535.0 if img.dtype == np.uint16 else 255.0)
    if value.ndim == 3:  # colour: the mean of the colour channels (alpha ignored)
        value = value[..., :3].mean(axis=2)
    p = value if fields["negate"] else 1.0 - value
    return (p < fields["free_thresh"])[::-1], (p > fields["occupied_thresh"])[::-1]


def regions(free: np.ndarray, resolution: float) -> np.ndarray:
    """A label (1..n) per cell: free space split into room-like regions by a watershed of
    its distance transform, every other cell taking the label of its nearest free cell."""
    from skimage.feature import peak_local_max
    from skimage.segmentation import watershed

    edt = ndimage.distance_transform_edt(free)
    spacing = max(1, int(REGION_SPACING / resolution))
    peaks = peak_local_max(edt, min_distance=spacing, labels=free.astype(np.int32),
                           exclude_border=False)
    markers = np.zeros(free.shape, np.int32)
    markers[tuple(peaks.T)] = np.arange(1, len(peaks) + 1)
    labels = watershed(-edt, markers, mask=free) if len(peaks) else free.astype(np.int32)
    _, (ii, jj) = ndimage.distance_transform_edt(labels == 0, return_indices=True)
    return labels[ii, jj]


def rectangles(mask: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover a mask with rectangles ``(i0, i1, j0, j1)``: row runs, merged downwards while a
    run continues with the same columns."""
    out, open_runs = [], {}
    for i in range(mask.shape[0] + 1):
        runs = set()
        if i < mask.shape[0]:
            d = np.diff(np.concatenate([[0], mask[i].astype(np.int8), [0]]))
            runs = set(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(),
                           strict=True))
        for key in [k for k in open_runs if k not in runs]:
            out.append((open_runs.pop(key), i, *key))
        for key in runs:
            open_runs.setdefault(key, i)
    return out


def load_rosmap(path: Path, options: ImportOptions, name: str) -> Scene:
    """The map at ``path`` as a box scene with walls of ``options.wall_height``."""
    path = Path(path).absolute()
    fields = read_yaml(path)
    free, occupied = classify(path, fields)
    if not free.any():
        raise PanoError(f"{path}: the map has no free cell (free_thresh "
                        f"{fields['free_thresh']}, negate {fields['negate']})")
    rows, cols = free.shape
    n_free, n_occupied = int(free.sum()), int(occupied.sum())
    # one unknown cell round the map, so that walls close it everywhere
    free, occupied = np.pad(free, 1), np.pad(occupied, 1)
    res, h = fields["resolution"], options.wall_height
    ox, oy = fields["origin"][0] - res, fields["origin"][1] - res
    wall = ~free & ndimage.binary_dilation(free, np.ones((3, 3), bool))
    labels = regions(free, res)
    n = int(labels.max())
    materials = [Material("ceiling", "ceiling", 0.0, 7)]
    for r in range(n):
        hue = (0.11 + r * GOLDEN) % 1.0
        materials += [Material(f"wall {r + 1}", _WALLS[r % 3], hue, 1000 + r),
                      Material(f"floor {r + 1}", _FLOORS[(r // 3) % 3], (hue + 0.5) % 1, 2000 + r)]

    def xy(i0, i1, j0, j1):
        return (ox + j0 * res, oy + i0 * res), (ox + j1 * res, oy + i1 * res)

    boxes = []
    for r, sl in enumerate(ndimage.find_objects(labels), start=1):
        if sl is None:
            continue
        here = labels[sl] == r
        for mask, kind in ((free[sl] & here, "floor"), (wall[sl] & here, "wall")):
            for i0, i1, j0, j1 in rectangles(mask):
                (x0, y0), (x1, y1) = xy(i0 + sl[0].start, i1 + sl[0].start,
                                        j0 + sl[1].start, j1 + sl[1].start)
                if kind == "floor":
                    boxes.append(Box((x0, y0, -0.05), (x1, y1, 0.0), 2 * r, "floor", 1.0, "+z"))
                else:
                    boxes.append(Box((x0, y0, 0.0), (x1, y1, h), 2 * r - 1, "wall", 1.0,
                                     "+x-x+y-y"))
    # the rest of the occupied and unknown cells: boxes that are never drawn, so the robot's
    # collisions agree with the map everywhere on it
    for i0, i1, j0, j1 in rectangles(~free & ~wall):
        (x0, y0), (x1, y1) = xy(i0, i1, j0, j1)
        boxes.append(Box((x0, y0, 0.0), (x1, y1, h), 0, "wall", 1.0, ""))
    ii, jj = np.nonzero(free | wall)
    (x0, y0), (x1, y1) = xy(ii.min(), ii.max() + 1, jj.min(), jj.max() + 1)
    boxes.append(Box((x0, y0, h), (x1, y1, h + 0.05), 0, "ceiling", 3.0, "-z"))
    sha, each = files_sha256([path, fields["image"]], path.parent)
    source = {"path": str(path), "format": "ros-map", "sha256": sha, "files": each,
              "options": {"wall_height": h}}
    summary = (f"ROS map, {cols}x{rows} cells of {res} m: {n_free} free "
               f"({n_free * res * res:.0f} m²), {n_occupied} occupied, "
               f"{rows * cols - n_free - n_occupied} unknown; {n} texture regions")
    return Scene(name, [], [], boxes, materials, h, (x0, y0, x1, y1), GENERATOR_VERSION,
                 {"summary": summary}, source)
