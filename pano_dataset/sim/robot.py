"""The robot as configuration: footprint, camera and action sizes (Fetch-like defaults)."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from ..errors import PanoError


@dataclass(frozen=True)
class RobotConfig:
    """A round-base robot with one forward-looking RGBD camera.

    Defaults follow the Fetch robot used in the paper: 0.56 m base, 1.1 m tall, camera at
    1.05 m with a 90 degree horizontal field of view; actions move 0.1 m or turn 10 degrees.
    Depth outside ``[depth_min, depth_max]`` is reported as 0 ("no return").
    """

    base_diameter: float = 0.56
    """Metres: the round base; the navigation map keeps its centre this wide (and a margin)
    off anything in its height band."""
    height: float = 1.1
    """Metres: anything lower than this (and above ``ground_clearance``) is an obstacle."""
    camera_height: float = 1.05
    """Metres above the floor of the camera (and of the goal-in-sight test of goal pairs)."""
    fov_deg: float = 90.0
    """Horizontal (= vertical: square images) field of view, degrees."""
    depth_min: float = 0.1
    """Metres: nearer depth reads 0 (no return)."""
    depth_max: float = 10.0
    """Metres: farther depth reads 0 (no return); at most 65.535 (uint16 millimetres)."""
    forward_step: float = 0.1
    """Metres of one ``forward`` action (the paper's 0.1 m)."""
    turn_step_deg: float = 10.0
    """Degrees of one ``left`` / ``right`` action (the paper's 10)."""
    ground_clearance: float = 0.02
    """Metres: what is lower than this (a rug, a threshold) does not block the robot."""

    def __post_init__(self) -> None:
        positive = ("base_diameter", "height", "camera_height", "fov_deg", "depth_max",
                    "forward_step", "turn_step_deg")
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise PanoError(f"robot config: {name} must be a positive number, got {value!r}")
        if not 0 < self.fov_deg < 180:
            raise PanoError(f"robot config: fov_deg must be in (0, 180), got {self.fov_deg}")
        if not 0 < self.depth_min < self.depth_max:
            raise PanoError(
                f"robot config: need 0 < depth_min < depth_max, got {self.depth_min}, "
                f"{self.depth_max}"
            )
        if self.depth_max > 65.535:
            raise PanoError("robot config: depth_max must be at most 65.535 m (uint16 millimetres)")
        if not 0 <= self.ground_clearance < self.height:
            raise PanoError("robot config: ground_clearance must be in [0, height)")
        if self.camera_height > self.height:
            raise PanoError(
                f"robot config: camera_height {self.camera_height} is above the robot height "
                f"{self.height}"
            )
        if self.turn_step_deg >= 180:
            raise PanoError("robot config: turn_step_deg must be below 180")

    @property
    def radius(self) -> float:
        return self.base_diameter / 2.0

    @property
    def turn_step(self) -> float:
        return math.radians(self.turn_step_deg)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> RobotConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise PanoError(
                f"robot config: unknown field(s) {', '.join(unknown)}; "
                f"known: {', '.join(sorted(known))}"
            )
        return cls(**data)

    @classmethod
    def from_file(cls, path: str | Path) -> RobotConfig:
        """Read a robot from a JSON or YAML file holding RobotConfig fields."""
        path = Path(path)
        if not path.is_file():
            raise PanoError(f"robot config: {path}: no such file")
        text = path.read_text()
        try:
            if path.suffix.lower() in (".yaml", ".yml"):
                import yaml

                data = yaml.safe_load(text)
            else:
                data = json.loads(text)
        except Exception as exc:  # noqa: BLE001 - any parse failure is the user's file
            raise PanoError(
                f"robot config: {path}: cannot parse ({exc.__class__.__name__})") from None
        if not isinstance(data, dict):
            raise PanoError(f"robot config: {path}: expected a mapping of RobotConfig fields")
        return cls.from_dict(data)
