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

# feature keys
RGB = "observation.images.rgb"
DEPTH = "observation.depth"
STATE = "observation.state"
ACTION = "action"
GOAL_INDEX = "goal.index"
GOAL_POSE = "goal.pose"
VIEW_INDEX = "view.index"
LABEL = "label"
PAIR_KIND = "pair.kind"

# one line per feature, for dataset cards (docs/dataset-format.md has the full story)
MEANINGS = {
    RGB: "camera view, PNG in the parquet; loads as float32 (3, H, W) in [0, 1]",
    DEPTH: "z-depth in millimetres, 0 = no return; loads as int64",
    STATE: "ground-truth pose [x, y, yaw] of the view (m, rad, map frame); the paper's "
           "networks never read it",
    ACTION: f"one-hot [{', '.join(ACTION_NAMES)}]: the expert's action at this frame",
    GOAL_INDEX: "the goal: episode index in the sibling <env>-panoramas root",
    GOAL_POSE: "the goal location and its panorama's view-0 heading [x, y, yaw]",
    VIEW_INDEX: f"which of the goal's {PANORAMA_VIEWS} views (heading view 0 + k x "
                f"{360 // PANORAMA_VIEWS} deg)",
    LABEL: f"1 when the view is within {PAIR_SAMPLING.positive_radius} m of the goal (a "
           "positive), else 0",
    PAIR_KIND: f"0 {PAIR_KINDS[0]} (within {PAIR_SAMPLING.positive_radius} m), 1 hard negative "
               f"({PAIR_SAMPLING.negative_min:g}-{PAIR_SAMPLING.hard_max:g} m, goal in sight), "
               f"2 easy negative (at least {PAIR_SAMPLING.negative_min:g} m)",
}


def image(resolution: int) -> dict:
    """An RGB camera: LeRobot ``image`` (PNG bytes in the parquet)."""
    return {"dtype": "image", "shape": (resolution, resolution, 3),
            "names": ["height", "width", "channels"]}


def depth(resolution: int) -> dict:
    """A depth camera: uint16 millimetres, (H, W, 1)."""
    return {"dtype": "uint16", "shape": (resolution, resolution, 1),
            "names": ["height", "width", "channels"]}


def vector(dtype: str, names: list[str]) -> dict:
    """A 1-D feature whose entries are named."""
    return {"dtype": dtype, "shape": (len(names),), "names": names}


def view_features(resolution: int) -> dict:
    """What every frame of every kind holds: the RGBD view and the pose it was taken at."""
    return {RGB: image(resolution), DEPTH: depth(resolution), STATE: vector("float32", POSE_NAMES)}


def png_bytes(rgb: np.ndarray) -> bytes:
    """The lossless PNG an RGB frame is stored as, in the dataset and in the raw log alike."""
    import cv2

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]),
                           [cv2.IMWRITE_PNG_COMPRESSION, PNG_LEVEL])
    if not ok:
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def frame(rgb: np.ndarray, depth_mm: np.ndarray, pose, **values) -> dict:
    """A LeRobot frame: the view (depth uint16 mm, (H, W)), the pose it was taken at, the
    kind's other features (``values``, by key) and the task."""
    return {RGB: rgb, DEPTH: depth_mm[..., None], STATE: pose.as_array(), **values, "task": TASK}


def index_value(value: int) -> np.ndarray:
    """An int64 (1,) feature value (goal and view indices, labels, pair kinds)."""
    return np.array([value], np.int64)
