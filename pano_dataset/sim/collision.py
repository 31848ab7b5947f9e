"""Collision checks of the robot's cylinder against a scene, for the simulator.

Box scenes (built-ins, ROS maps) are pybullet box collision shapes queried with
``getClosestPoints`` against a cylinder shape. Mesh scans are checked against their 1 cm
rasterization in the robot's height band, floor support included (the robot may not drive
off a ledge): a scan is surfaces without an inside, and its navigation map is made from the
same grid, so simulator and map agree by construction.
"""

from __future__ import annotations

import numpy as np

from ..scenes.spec import Occupancy
from .robot import RobotConfig

COLLISION_KINDS = ("wall", "lintel", "furniture", "picture")


class BoxCollider:
    """One pybullet box shape per scene box; a numpy bounding-box test picks candidates
    (bodies would be drawn by TinyRenderer, and a compound shape holds at most 16 children)."""

    def __init__(self, client, boxes: np.ndarray, robot: RobotConfig) -> None:
        import pybullet

        self._p = client
        self._boxes = boxes
        self._shapes = [
            (client.createCollisionShape(pybullet.GEOM_BOX,
                                         halfExtents=((b[3:] - b[:3]) / 2).tolist()),
             ((b[3:] + b[:3]) / 2).tolist()) for b in boxes]
        self._radius = robot.radius
        self._robot = client.createCollisionShape(
            pybullet.GEOM_CYLINDER, radius=robot.radius,
            height=robot.height - robot.ground_clearance)
        self._z = robot.ground_clearance + (robot.height - robot.ground_clearance) / 2

    def collides(self, x: float, y: float) -> bool:
        r, b = self._radius, self._boxes
        near = np.flatnonzero((b[:, 0] - r <= x) & (x <= b[:, 3] + r)
                              & (b[:, 1] - r <= y) & (y <= b[:, 4] + r))
        for k in near:
            shape, centre = self._shapes[k]
            if self._p.getClosestPoints(bodyA=-1, bodyB=-1, distance=0.0,
                                        collisionShapeA=shape, collisionShapePositionA=centre,
                                        collisionShapeB=self._robot,
                                        collisionShapePositionB=[x, y, self._z]):
                return True
        return False


class GridCollider:
    """The robot's disc touches a solid cell (an obstacle in its band, or no floor) when the
    nearest point of the cell's square is within its radius; outside the grid is solid."""

    def __init__(self, occupancy: Occupancy, robot: RobotConfig) -> None:
        self._solid = occupancy.solid
        self._origin = occupancy.origin
        self._res = occupancy.resolution
        self._radius = robot.radius

    def collides(self, x: float, y: float) -> bool:
        res, r = self._res, self._radius
        fx, fy = (x - self._origin[0]) / res, (y - self._origin[1]) / res
        n = int(np.ceil(r / res)) + 1
        i, j = int(np.floor(fy)), int(np.floor(fx))
        h, w = self._solid.shape
        if i - n < 0 or j - n < 0 or i + n >= h or j + n >= w:
            return True
        window = self._solid[i - n:i + n + 1, j - n:j + n + 1]
        ii, jj = np.nonzero(window)
        if not len(ii):
            return False
        # distance (in cells) from the point to each solid cell's square
        di = np.maximum(np.abs(ii + (i - n) + 0.5 - fy) - 0.5, 0.0)
        dj = np.maximum(np.abs(jj + (j - n) + 0.5 - fx) - 0.5, 0.0)
        return bool(((di * di + dj * dj) * res * res <= r * r).any())
