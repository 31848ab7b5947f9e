"""The frame features of each dataset kind: the one place their names, dtypes and shapes live.

See docs/dataset-format.md for units and frames.
"""

from __future__ import annotations

import numpy as np

FPS = 10  # trajectories: one frame per action at 10 actions per second of simulated time
FRAME_NS = 1_000_000_000 // FPS  # simulated nanoseconds per frame (raw-log log times)
TASK = "navigate to the goal shown by the panorama"
ACTION_NAMES = ["forward", "left", "right", "stop"]
POSE_NAMES = ["x", "y", "yaw"]
PAIR_KINDS = ["positive", "hard_negative", "easy_negative"]  # goal pairs' ``pair.kind`` values
PNG_LEVEL = 1  # zlib level of stored PNGs: level 6 (lerobot's) is 2.5x slower, 15 % smaller


# one line per feature, for dataset cards (docs/dataset-format.md has the full story)
MEANINGS = {
    "observation.images.rgb": "camera view, PNG in the parquet; loads as float32 (3, H, W) in "
                              "[0, 1]",
    "observation.depth": "z-depth in millimetres, 0 = no return; loads as int64",
    "observation.state": "ground-truth pose [x, y, yaw] of the view (m, rad, map frame); the "
                         "paper's networks never read it",
    "action": "one-hot [forward, left, right, stop]: the expert's action at this frame",
    "goal.index": "the goal: episode index in the sibling <env>-panoramas root",
    "goal.pose": "the goal location and its panorama's view-0 heading [x, y, yaw]",
    "view.index": "which of the goal's 8 views (heading view 0 + k x 45 deg)",
    "label": "1 when the view is within 0.1 m of the goal, else 0",
    "pair.kind": "0 positive, 1 hard negative (1-2 m, goal in sight), 2 easy negative",
}


def _image(resolution: int) -> dict:
    return {"dtype": "image", "shape": (resolution, resolution, 3),
            "names": ["height", "width", "channels"]}


def _depth(resolution: int) -> dict:
    return {"dtype": "uint16", "shape": (resolution, resolution, 1),
            "names": ["height", "width", "channels"]}


def _vector(dtype: str, names: list[str]) -> dict:
    return {"dtype": dtype, "shape": (len(names),), "names": names}


def png_bytes(rgb: np.ndarray) -> bytes:
    """The lossless PNG an RGB frame is stored as, in the dataset and in the raw log alike."""
    import cv2

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]),
                           [cv2.IMWRITE_PNG_COMPRESSION, PNG_LEVEL])
    if not ok:
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


_ONE_HOT = np.eye(len(ACTION_NAMES), dtype=np.float32)


def frame(rgb: np.ndarray, depth: np.ndarray, pose, **values) -> dict:
    """A LeRobot frame: the view (depth uint16 mm, (H, W)), the pose it was taken at, the
    kind's other features and the task."""
    return {"observation.images.rgb": rgb, "observation.depth": depth[..., None],
            "observation.state": pose.as_array(), **values, "task": TASK}


def trajectory_frame(rgb: np.ndarray, depth: np.ndarray, pose, action: int, goal_index: int,
                     goal_pose) -> dict:
    """A ``trajectories`` frame: the view at ``pose`` and the action taken there (one-hot)."""
    return frame(rgb, depth, pose, **{"action": _ONE_HOT[action],
                                      "goal.index": np.array([goal_index], np.int64),
                                      "goal.pose": goal_pose.as_array()})


def panorama_values(goal_index: int, view_index: int) -> dict:
    """A ``panoramas`` frame's own values: its goal and which of the 8 views it is."""
    return {"goal.index": np.array([goal_index], np.int64),
            "view.index": np.array([view_index], np.int64)}


def pair_values(label: int, pair_kind: int, goal_index: int, goal_pose) -> dict:
    """A ``goal_pairs`` frame's own values: its label (1: at the goal), its kind (index into
    ``PAIR_KINDS``) and its goal."""
    return {"label": np.array([label], np.int64), "pair.kind": np.array([pair_kind], np.int64),
            "goal.index": np.array([goal_index], np.int64), "goal.pose": goal_pose.as_array()}


def features(kind: str, resolution: int) -> dict:
    """LeRobot feature spec of a dataset kind (``config.KINDS``)."""
    view = {
        "observation.images.rgb": _image(resolution),
        "observation.depth": _depth(resolution),
        "observation.state": _vector("float32", POSE_NAMES),
    }
    goal = {"goal.index": _vector("int64", ["goal_index"])}
    if kind == "trajectories":
        return {**view, **goal, "action": _vector("float32", ACTION_NAMES),
                "goal.pose": _vector("float32", POSE_NAMES)}
    if kind == "panoramas":
        return {**view, **goal, "view.index": _vector("int64", ["view_index"])}
    if kind == "autoencoder":
        return view
    if kind == "goal_pairs":
        return {**view, **goal, "goal.pose": _vector("float32", POSE_NAMES),
                "label": _vector("int64", ["at_goal"]),
                "pair.kind": _vector("int64", ["pair_kind"])}
    raise ValueError(f"unknown dataset kind {kind!r}")
