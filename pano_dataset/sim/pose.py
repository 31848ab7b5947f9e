"""The one planar pose type used everywhere: position on the floor and heading."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def wrap_angle(a: float) -> float:
    """Wrap an angle in radians to (-pi, pi]."""
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


@dataclass(frozen=True)
class Pose2D:
    """Robot pose in the map frame: x, y in metres, yaw in radians (0 = +x, counter-clockwise)."""

    x: float
    y: float
    yaw: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.yaw], dtype=np.float32)

    @classmethod
    def from_array(cls, a) -> Pose2D:
        return cls(float(a[0]), float(a[1]), float(a[2]))

    def forward(self, distance: float) -> Pose2D:
        return Pose2D(
            self.x + distance * math.cos(self.yaw), self.y + distance * math.sin(self.yaw), self.yaw
        )

    def turned(self, angle: float) -> Pose2D:
        return Pose2D(self.x, self.y, wrap_angle(self.yaw + angle))

    def distance_to(self, other: Pose2D) -> float:
        return math.hypot(other.x - self.x, other.y - self.y)
