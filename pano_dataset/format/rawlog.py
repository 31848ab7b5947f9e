"""MCAP raw logs: what the simulated robot saw and did, in Foxglove's protobuf schemas.

One ``RawLogWriter`` writes one file: topics as docs/raw-logs.md lists them (``TOPICS``),
zstd chunks, log time = simulated time (so the same frames give the same bytes), written to
``<name>.partial`` and renamed only once finished, so a killed writer never leaves a file
that looks complete.
Depth is RawImage ``16UC1`` in millimetres, exactly the dataset's uint16 values.
"""

from __future__ import annotations

import io
import json
import math
import os
from pathlib import Path

import numpy as np

from ..atomic import partial_path
from ..expert.pairs import PAIR_KINDS
from ..sim.actions import ACTION_NAMES
from ..sim.pose import Pose2D
from .features import png_bytes

TOPICS = {
    "rgb": "/camera/rgb", "depth": "/camera/depth", "calibration": "/camera/calibration",
    "pose": "/robot/pose", "tf": "/tf", "goal": "/nav/goal", "plan": "/nav/plan",
    "action": "/nav/action", "map": "/map", "pair": "/pair/label",
}
ACTION_SCHEMA = {
    "type": "object", "title": "pano.Action",
    "properties": {"action": {"type": "string", "enum": ACTION_NAMES},
                   "index": {"type": "integer", "minimum": 0, "maximum": len(ACTION_NAMES) - 1}},
    "required": ["action", "index"],
}
PAIR_SCHEMA = {
    "type": "object", "title": "pano.PairLabel",
    "properties": {"label": {"type": "integer", "minimum": 0, "maximum": 1},
                   "kind": {"type": "string", "enum": PAIR_KINDS},
                   "goal_index": {"type": "integer", "minimum": 0}},
    "required": ["label", "kind", "goal_index"],
}
JSON_SCHEMAS = {"action": ACTION_SCHEMA, "pair": PAIR_SCHEMA}  # topic key -> its JSON schema
MAP_CELL = 0.05  # metres per cell of the /map grid
# base_link (x forward, y left, z up) -> camera optical frame (z forward, x right, y down)
_OPTICAL = (-0.5, 0.5, -0.5, 0.5)


def _stamp(t_ns: int):
    from google.protobuf.timestamp_pb2 import Timestamp

    return Timestamp(seconds=t_ns // 1_000_000_000, nanos=t_ns % 1_000_000_000)


def _quat_yaw(yaw: float):
    from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion

    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _pose(p: Pose2D):
    from foxglove_schemas_protobuf.Pose_pb2 import Pose
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3

    return Pose(position=Vector3(x=p.x, y=p.y, z=0.0), orientation=_quat_yaw(p.yaw))


class RawLogWriter:
    """Writes one MCAP file of frames (RGB, depth, pose, tf, goal, action) and, once, the
    camera calibration, the plan and the map. Use as a context manager::

        with RawLogWriter(path, metadata={"episode": {"index": "3"}}, resolution=64) as log:
            log.write_frame(t_ns, pose, rgb, depth_mm, action="forward", goal=goal_pose)
    """

    def __init__(self, path: Path, metadata: dict[str, dict[str, str]], resolution: int,
                 fov_deg: float = 90.0, camera_height: float = 1.05,
                 rename_on_close: bool = True) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.partial = partial_path(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.partial, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="pano")
        self._channels: dict[str, int] = {}
        self.resolution = resolution
        self.fov_deg = fov_deg
        self.camera_height = camera_height
        self._calibrated = False
        self._metadata = metadata
        self._rename = rename_on_close  # False: the caller renames .partial (with others)

    # ------------------------------------------------------------------ plumbing
    def _channel(self, key: str, message_class=None) -> int:
        if key not in self._channels:
            if message_class is None:
                spec = JSON_SCHEMAS[key]
                schema = self._writer.register_schema(spec["title"], "jsonschema",
                                                      json.dumps(spec).encode())
                encoding = "json"
            else:
                from mcap_protobuf.schema import build_file_descriptor_set

                schema = self._writer.register_schema(
                    message_class.DESCRIPTOR.full_name, "protobuf",
                    build_file_descriptor_set(message_class).SerializeToString())
                encoding = "protobuf"
            self._channels[key] = self._writer.register_channel(TOPICS[key], encoding, schema)
        return self._channels[key]

    def _write(self, key: str, t_ns: int, message) -> None:
        if isinstance(message, dict):
            data, cls = json.dumps(message, sort_keys=True).encode(), None
        else:
            data, cls = message.SerializeToString(deterministic=True), type(message)
        self._writer.add_message(self._channel(key, cls), log_time=t_ns, data=data,
                                 publish_time=t_ns)

    # ------------------------------------------------------------------ messages
    def write_calibration(self, t_ns: int) -> None:
        from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration

        n = self.resolution
        f = (n / 2) / math.tan(math.radians(self.fov_deg) / 2)
        c = n / 2
        self._write("calibration", t_ns, CameraCalibration(
            timestamp=_stamp(t_ns), frame_id="camera", width=n, height=n,
            distortion_model="plumb_bob", D=[0.0] * 5, K=[f, 0, c, 0, f, c, 0, 0, 1],
            R=[1, 0, 0, 0, 1, 0, 0, 0, 1], P=[f, 0, c, 0, 0, f, c, 0, 0, 0, 1, 0]))

    def write_map(self, t_ns: int, blocked: np.ndarray, origin: tuple[float, float],
                  resolution: float) -> None:
        """The occupancy (row 0 = lowest y) at 5 cm: 100 where any 1 cm cell is blocked."""
        from foxglove_schemas_protobuf.Grid_pb2 import Grid
        from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
        from foxglove_schemas_protobuf.Vector2_pb2 import Vector2

        k = max(1, round(MAP_CELL / resolution))
        h, w = blocked.shape[0] // k, blocked.shape[1] // k
        coarse = blocked[:h * k, :w * k].reshape(h, k, w, k).any(axis=(1, 3))
        data = np.where(coarse, 100, 0).astype(np.uint8)
        self._write("map", t_ns, Grid(
            timestamp=_stamp(t_ns), frame_id="map",
            pose=_pose(Pose2D(origin[0], origin[1], 0.0)), column_count=w,
            cell_size=Vector2(x=k * resolution, y=k * resolution), row_stride=w, cell_stride=1,
            fields=[PackedElementField(name="occupancy", offset=0,
                                       type=PackedElementField.UINT8)],
            data=data.tobytes()))

    def write_plan(self, t_ns: int, waypoints: np.ndarray) -> None:
        from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame

        self._write("plan", t_ns, PosesInFrame(
            timestamp=_stamp(t_ns), frame_id="map",
            poses=[_pose(Pose2D(float(x), float(y))) for x, y in waypoints]))

    def write_frame(self, t_ns: int, pose: Pose2D, rgb: np.ndarray, depth: np.ndarray,
                    action: str | None = None, goal: Pose2D | None = None,
                    png: bytes | None = None, pair: dict | None = None) -> None:
        """One camera frame at ``pose`` (depth: uint16 mm, (H, W) or (H, W, 1)), with the
        action taken there, the goal and the goal-pair label, if any (``png``: ``rgb``
        already encoded)."""
        from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
        from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
        from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
        from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
        from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
        from foxglove_schemas_protobuf.Vector3_pb2 import Vector3

        if not self._calibrated:
            self.write_calibration(t_ns)
            self._calibrated = True
        stamp = _stamp(t_ns)
        self._write("tf", t_ns, FrameTransform(
            timestamp=stamp, parent_frame_id="map", child_frame_id="base_link",
            translation=Vector3(x=pose.x, y=pose.y, z=0.0), rotation=_quat_yaw(pose.yaw)))
        self._write("tf", t_ns, FrameTransform(
            timestamp=stamp, parent_frame_id="base_link", child_frame_id="camera",
            translation=Vector3(x=0.0, y=0.0, z=self.camera_height),
            rotation=Quaternion(x=_OPTICAL[0], y=_OPTICAL[1], z=_OPTICAL[2], w=_OPTICAL[3])))
        self._write("pose", t_ns, PoseInFrame(timestamp=stamp, frame_id="map", pose=_pose(pose)))
        self._write("rgb", t_ns, CompressedImage(timestamp=stamp, frame_id="camera",
                                                 data=png or png_bytes(rgb), format="png"))
        d = np.ascontiguousarray(depth.reshape(depth.shape[0], depth.shape[1]), "<u2")
        self._write("depth", t_ns, RawImage(timestamp=stamp, frame_id="camera",
                                            width=d.shape[1], height=d.shape[0],
                                            encoding="16UC1", step=2 * d.shape[1],
                                            data=d.tobytes()))
        if goal is not None:
            self._write("goal", t_ns, PoseInFrame(timestamp=stamp, frame_id="map",
                                                  pose=_pose(goal)))
        if action is not None:
            self._write("action", t_ns, {"action": action, "index": ACTION_NAMES.index(action)})
        if pair is not None:
            self._write("pair", t_ns, pair)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record (written with the summary when the file is closed)."""
        self._metadata[name] = data

    # ------------------------------------------------------------------ life cycle
    def close(self) -> None:
        """Write the summary and footer, then give the file its final name (unless the
        writer was made with ``rename_on_close=False``)."""
        for name, data in sorted(self._metadata.items()):
            self._writer.add_metadata(name, {k: str(v) for k, v in sorted(data.items())})
        self._writer.finish()
        self._file.close()
        if self._rename:
            os.replace(self.partial, self.path)

    def abort(self) -> None:
        self._file.close()
        self.partial.unlink(missing_ok=True)

    def __enter__(self) -> RawLogWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def read_frames(path: Path) -> list[dict]:
    """Decode a pano raw log (CRCs validated): per frame, its log time, pose, RGB, depth (mm)
    and action name if any. Raises ``mcap`` errors for a broken file."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
    from PIL import Image

    frames: dict[int, dict] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
        for _, _, message in reader.iter_messages(topics=[TOPICS["action"]]):
            frames.setdefault(message.log_time, {"log_time": message.log_time})["action"] = \
                json.loads(message.data)["action"]
        for _, channel, message, decoded in reader.iter_decoded_messages(
                topics=[TOPICS[k] for k in ("rgb", "depth", "pose")]):
            frame = frames.setdefault(message.log_time, {"log_time": message.log_time})
            if channel.topic == TOPICS["rgb"]:
                frame["rgb"] = np.asarray(Image.open(io.BytesIO(decoded.data)).convert("RGB"))
            elif channel.topic == TOPICS["depth"]:
                frame["depth"] = np.frombuffer(decoded.data, "<u2").reshape(
                    decoded.height, decoded.width)
            else:
                q = decoded.pose.orientation
                frame["pose"] = Pose2D(decoded.pose.position.x, decoded.pose.position.y,
                                       2 * math.atan2(q.z, q.w))
    return [frames[t] for t in sorted(frames)]
