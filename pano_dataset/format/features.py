"""Frame features: the one place their keys, dtypes, shapes and meanings live.

Each dataset kind (``build/kinds/``) picks its features from these; see
docs/dataset-format.md for units and frames.
"""

from __future__ import annotations

import numpy as np

from ..expert.pairs import PAIR_KINDS, PAIR_SAMPLING
from ..sim.actions import ACTION_NAMES
from ..sim.simulator import PANORAMA_VIEWS

FPS = 10  # one frame per action at 10 actions per second of simulated time
FRAME_NS = 1_000_000_000 // FPS  # simulated nanoseconds per frame (raw-log log times)
TASK = "navigate to the goal shown by the panorama"
POSE_NAMES = ["x", "y", "yaw"]
PNG_LEVEL = 1  # zlib level of stored PNGs: level 6 (lerobot's) is 2.5x slower, 15 % smaller
DEPTH_UNIT = "mm"  # depth maps' unit in the datasets and the raw logs (uint16: 0-65.535 m)

# feature keys
RGB = "observation.images.rgb"
DEPTH = "observation.images.depth"
STATE = "observation.state"
ACTION = "action"
GOAL_INDEX = "goal.index"
GOAL_POSE = "goal.pose"
VIEW_INDEX = "view.index"
REWARD = "next.reward"  # goal pairs: 1.0 at the goal, the key lerobot's reward classifier reads
PAIR_KIND = "pair.kind"

# one line per feature, for dataset cards (docs/dataset-format.md has the full story)
MEANINGS = {
    RGB: "camera view, PNG in the parquet; loads as float32 (3, H, W) in [0, 1]",
    DEPTH: "z-depth in millimetres, 0 = no return: LeRobot's native depth map (16-bit PNG, "
           "lossless); loads as float32 (1, H, W) in the loader's depth_output_unit (lerobot "
           "0.6) or int16 mm (lerobot 0.4)",
    STATE: "ground-truth pose [x, y, yaw] of the view (m, rad, map frame); the paper's "
           "networks never read it",
    ACTION: f"one-hot [{', '.join(ACTION_NAMES)}]: the expert's action at this frame",
    GOAL_INDEX: "the goal: episode index in the sibling <env>-panoramas root",
    GOAL_POSE: "the goal location and its panorama's view-0 heading [x, y, yaw]",
    VIEW_INDEX: f"which of the goal's {PANORAMA_VIEWS} views (heading view 0 + k x "
                f"{360 // PANORAMA_VIEWS} deg)",
    REWARD: f"1.0 when the view is within {PAIR_SAMPLING.positive_radius} m of the goal (a "
            "positive pair: the goal checker's label), else 0.0",
    PAIR_KIND: f"0 {PAIR_KINDS[0]} (within {PAIR_SAMPLING.positive_radius} m), 1 hard negative "
               f"({PAIR_SAMPLING.negative_min:g}-{PAIR_SAMPLING.hard_max:g} m, goal in sight), "
               f"2 easy negative (at least {PAIR_SAMPLING.negative_min:g} m)",
}


def image(resolution: int) -> dict:
    """An RGB camera: LeRobot ``image`` (PNG bytes in the parquet)."""
    return {"dtype": "image", "shape": (resolution, resolution, 3),
            "names": ["height", "width", "channels"]}


def depth(resolution: int) -> dict:
    """A depth camera: LeRobot's native depth map, (H, W, 1) 16-bit millimetres."""
    return {"dtype": "image", "shape": (resolution, resolution, 1),
            "names": ["height", "width", "channels"],
            "info": {"is_depth_map": True, "depth_unit": DEPTH_UNIT}}


def is_depth_map(feature: dict) -> bool:
    """Whether an ``image`` feature is a depth map (LeRobot's flag)."""
    return bool((feature.get("info") or {}).get("is_depth_map"))


def encode_image(feature: dict, array: np.ndarray) -> bytes:
    """The bytes an image feature's frame is stored as: PNG, 8-bit RGB or a 16-bit depth
    map."""
    return depth_bytes(array) if is_depth_map(feature) else png_bytes(array)


def depth_bytes(depth_mm: np.ndarray) -> bytes:
    """A uint16 depth frame ((H, W) or (H, W, 1) mm) as the 16-bit grey PNG stored: lossless,
    5x smaller than lerobot's own uncompressed TIFF and as fast to decode, and read back by
    lerobot (PIL mode ``I;16``) as exact millimetres (docs/dataset-format.md)."""
    return _png(np.asarray(depth_mm.reshape(depth_mm.shape[:2]), np.uint16))


def _png(array: np.ndarray) -> bytes:
    """A lossless PNG of an 8-bit colour or 16-bit grey image at ``PNG_LEVEL``."""
    import cv2

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(array),
                           [cv2.IMWRITE_PNG_COMPRESSION, PNG_LEVEL])
    if not ok:
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def vector(dtype: str, names: list[str]) -> dict:
    """A 1-D feature whose entries are named."""
    return {"dtype": dtype, "shape": (len(names),), "names": names}


def view_features(resolution: int) -> dict:
    """What every frame of every kind holds: the RGBD view and the pose it was taken at."""
    return {RGB: image(resolution), DEPTH: depth(resolution), STATE: vector("float32", POSE_NAMES)}


def png_bytes(rgb: np.ndarray) -> bytes:
    """The lossless PNG an RGB frame is stored as, in the dataset and in the raw log alike."""
    return _png(rgb[..., ::-1])  # cv2 writes BGR


def decode_rgb(data: bytes) -> np.ndarray:
    """A stored RGB frame's PNG bytes back to its uint8 (H, W, 3)."""
    import cv2

    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError("not a PNG image")
    return np.ascontiguousarray(bgr[..., ::-1])


def decode_depth(data: bytes) -> np.ndarray:
    """A stored depth map's bytes back to its uint16 (H, W) millimetres."""
    import cv2

    depth_mm = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if depth_mm is None or depth_mm.dtype != np.uint16:
        raise ValueError("not a 16-bit depth map")
    return depth_mm


def frame(rgb: np.ndarray, depth_mm: np.ndarray, pose, **values) -> dict:
    """A LeRobot frame: the view (depth uint16 mm, (H, W)), the pose it was taken at, the
    kind's other features (``values``, by key) and the task."""
    return {RGB: rgb, DEPTH: depth_mm[..., None], STATE: pose.as_array(), **values, "task": TASK}


def index_value(value: int) -> np.ndarray:
    """An int64 (1,) feature value (goal and view indices, labels, pair kinds)."""
    return np.array([value], np.int64)
