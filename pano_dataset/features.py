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
PNG_LEVEL = 1  # zlib level of stored PNGs: level 6 (lerobot's) is 2.5x slower, 15 % smaller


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


def features(kind: str, resolution: int) -> dict:
    """LeRobot feature spec of a dataset kind (``trajectories`` or ``panoramas``)."""
    common = {
        "observation.images.rgb": _image(resolution),
        "observation.depth": _depth(resolution),
        "observation.state": _vector("float32", POSE_NAMES),
        "goal.index": _vector("int64", ["goal_index"]),
    }
    if kind == "trajectories":
        return {**common, "action": _vector("float32", ACTION_NAMES),
                "goal.pose": _vector("float32", POSE_NAMES)}
    if kind == "panoramas":
        return {**common, "view.index": _vector("int64", ["view_index"])}
    raise ValueError(f"unknown dataset kind {kind!r}")
