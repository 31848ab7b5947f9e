"""Where the goal lies from here, by the depth of the goal views (pano's, not the paper's).

A 360° goal check leaves the robot with a full circle of depth frames around one spot; the goal
panorama holds 8 around the goal. Each depth pixel is a 3D point seen from the camera; those
between ``FLOOR`` and ``TOP`` metres high (walls, furniture; not the floor or the ceiling,
which would ring the camera wherever it stands) are laid flat onto the floor plan, as a
depth-to-laser-scan conversion does. A correlative scan matcher (the exhaustive search of 2D
lidar SLAM: every rotation and every shift in a window, scored by a distance transform of the
goal's points, coarse then fine) finds the rigid motion that lays the robot's points on the
goal's. That is the goal's bearing and distance from the robot, from nothing but the camera and
the goal's pictures: no map, compass or position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from pano_dataset.sim.navmap import MARGIN
from pano_dataset.sim.pose import Pose2D
from pano_dataset.sim.robot import RobotConfig
from pano_dataset.sim.simulator import panorama_poses

FLOOR = 0.1
"""Metres: points lower than this are the floor (dropped)."""
TOP = 2.0
"""Metres: points higher than this are the ceiling (dropped)."""
RANGE = 6.0
"""Metres on the floor plan: farther points are dropped (their position errs the most; the
matcher's grid holds every point within this)."""
CELL = 0.025
"""Metres: the matcher's grid."""
THIN = 0.05
"""Metres: points are thinned to one per square of this side."""
POINTS = 500
"""Most robot points scored per hypothesis (evenly taken from the thinned ones)."""
CAP = 0.3
"""Metres: a point's distance to the nearest goal point counts at most this much."""
INLIER = 0.05
"""Metres: a robot point this near a goal point is an inlier."""
MAX_SHIFT = 1.5
"""Metres: the search window's half side (the robot within this of the goal, either axis)."""
MIN_INLIERS = 0.5
"""Fraction of inliers under which a match is not trusted."""
COARSE_DEG, COARSE_SHIFT = 5.0, 4  # degrees; grid cells (10 cm)
DRIVE_MARGIN = MARGIN
"""Metres beyond the robot's radius that the drive keeps from every point the check saw: the
navigation map's own margin, so a drive may reach any goal or start the map holds free."""
GUARD_MARGIN = 0.05
"""Metres beyond the robot's radius that the depth guard keeps the next step from every point
of the current frame."""


@dataclass(frozen=True)
class Match:
    """The robot's pose in the goal's frame (the goal panorama's first view along +x), and
    how well its points fit there."""

    x: float
    y: float
    yaw: float
    """Radians, counter-clockwise from the goal's first view."""
    inliers: float
    """Fraction of the robot's points within ``INLIER`` of a goal point."""

    def goal_from_robot(self) -> tuple[float, float]:
        """The goal's distance (m) and bearing (radians, left positive) from the robot."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        gx, gy = c * -self.x + s * -self.y, -s * -self.x + c * -self.y
        return math.hypot(gx, gy), math.atan2(gy, gx)

    @property
    def trusted(self) -> bool:
        return self.inliers >= MIN_INLIERS and max(abs(self.x), abs(self.y)) < MAX_SHIFT - 0.1


def plan_points(depth_mm: np.ndarray, yaw: float, robot: RobotConfig) -> np.ndarray:
    """(N, 2) floor-plan points (metres, x along ``yaw`` 0, y to its left) of one depth frame
    (H × W uint16 millimetres, 0 = no return) taken facing ``yaw`` radians."""
    depth = np.asarray(depth_mm, np.float64).reshape(depth_mm.shape[-2:]) / 1000.0
    h, w = depth.shape
    f = (w / 2) / math.tan(math.radians(robot.fov_deg) / 2)
    u = (np.arange(w) + 0.5 - w / 2) / f  # right of the optical axis, per metre of depth
    v = (np.arange(h) + 0.5 - h / 2) / f  # below it
    height = robot.camera_height - v[:, None] * depth
    across = u[None, :] * depth  # a frame's corners lie farther than their depth
    keep = ((depth > 0) & (np.hypot(depth, across) <= RANGE) & (height >= FLOOR)
            & (height <= TOP))
    ahead, left = depth[keep], -across[keep]
    c, s = math.cos(yaw), math.sin(yaw)
    return np.stack([c * ahead - s * left, s * ahead + c * left], axis=1)


def circle_points(depths: list[np.ndarray], yaws: list[float], robot: RobotConfig,
                  thin: bool = True) -> np.ndarray:
    """The frames' points together, thinned to one per ``THIN`` square (``thin``: the
    matcher's; a thinned point lies up to 3.5 cm off, more than ``DRIVE_MARGIN``)."""
    points = np.concatenate([plan_points(d, a, robot) for d, a in zip(depths, yaws, strict=True)])
    return thinned(points) if thin else points


def thinned(points: np.ndarray) -> np.ndarray:
    """``points`` thinned to one per ``THIN`` square (its centre)."""
    if not len(points):
        return points
    return np.unique(np.floor(points / THIN), axis=0) * THIN + THIN / 2


def check_points(depths: list[np.ndarray], robot: RobotConfig, thin: bool = True
                 ) -> np.ndarray:
    """The points of a 360° check's frames (frame k after k + 1 left turns), in the frame of
    the heading the check started from."""
    return circle_points(depths, [robot.turn_step * (k + 1) for k in range(len(depths))], robot,
                         thin)


def goal_points(goal_depth: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """The points of a goal panorama's depth views, in the frame of its first view."""
    yaws = [pose.yaw for pose in panorama_poses(Pose2D(0.0, 0.0), len(goal_depth))]
    return circle_points(list(goal_depth), yaws, robot)


def clearance(points: np.ndarray, heading: float, length: float) -> float:
    """Metres from a straight drive of ``length`` metres facing ``heading`` (radians, robot
    frame) to the nearest of ``points`` (robot frame; infinite when there are none)."""
    if not len(points):
        return math.inf
    c, s = math.cos(heading), math.sin(heading)
    along = c * points[:, 0] + s * points[:, 1]
    across = -s * points[:, 0] + c * points[:, 1]
    return float(np.hypot(np.clip(along, 0.0, length) - along, across).min())


def drive_steps(found: Match, robot: RobotConfig) -> tuple[int, int]:
    """The drive to where ``found`` puts the goal, in whole actions: the turns toward it (left
    positive), then the forward steps."""
    distance, bearing = found.goal_from_robot()
    return (round(math.degrees(bearing) / robot.turn_step_deg),
            round(distance / robot.forward_step))


def path_clear(points: np.ndarray, heading: float, length: float, reach: float) -> bool:
    """Whether that drive keeps more than ``reach`` metres from every one of ``points``."""
    return clearance(points, heading, length) > reach


def step_blocked(depth_mm: np.ndarray, robot: RobotConfig) -> bool:
    """Whether one forward step from where ``depth_mm`` (one frame) was taken would pass
    within the robot's radius + ``GUARD_MARGIN`` of anything it shows (the depth guard)."""
    return not clear_steps(plan_points(depth_mm, 0.0, robot), 0.0, robot, 1,
                           robot.radius + GUARD_MARGIN)


def clear_steps(points: np.ndarray, heading: float, robot: RobotConfig, most: int,
                reach: float) -> int:
    """The most forward steps, up to ``most``, facing ``heading`` (radians, robot frame), that
    keep more than ``reach`` metres from every one of ``points``."""
    return next((n for n in range(most, 0, -1)
                 if path_clear(points, heading, n * robot.forward_step, reach)), 0)


def match(robot_points: np.ndarray, goal_points: np.ndarray) -> Match | None:
    """The rigid motion laying ``robot_points`` (robot frame) on ``goal_points`` (goal frame)
    best, within ``MAX_SHIFT`` of the goal, scoring at most ``POINTS`` of the robot's (evenly
    taken); None when either side has too few points."""
    if len(robot_points) < 20 or len(goal_points) < 20:
        return None
    if len(robot_points) > POINTS:
        robot_points = robot_points[np.linspace(0, len(robot_points) - 1, POINTS).round()
                                    .astype(int)]
    half = MAX_SHIFT + RANGE + CAP  # the goal at the centre: every point that can matter
    origin = np.array([-half, -half])
    shape = np.full(2, int(math.ceil(2 * half / CELL)) + 1)
    occupied = np.zeros(shape, bool)
    cells = np.floor((goal_points - origin) / CELL).astype(int)
    occupied[cells[:, 0], cells[:, 1]] = True
    distance = np.minimum(ndimage.distance_transform_edt(~occupied) * CELL, CAP)

    def scores(yaws: np.ndarray, shifts: np.ndarray) -> np.ndarray:
        """Mean capped distance, (len(yaws), len(shifts)); shifts in grid cells."""
        c, s = np.cos(yaws)[:, None], np.sin(yaws)[:, None]
        x, y = robot_points[:, 0], robot_points[:, 1]
        ix = np.floor((c * x - s * y - origin[0]) / CELL).astype(int)  # (Y, N)
        iy = np.floor((s * x + c * y - origin[1]) / CELL).astype(int)
        out = np.empty((len(yaws), len(shifts)))
        for k in range(len(yaws)):
            gx = np.clip(ix[k][None] + shifts[:, :1], 0, shape[0] - 1)
            gy = np.clip(iy[k][None] + shifts[:, 1:], 0, shape[1] - 1)
            out[k] = distance[gx, gy].mean(axis=1)
        return out

    reach = int(round(MAX_SHIFT / CELL))
    steps = np.arange(-reach, reach + 1, COARSE_SHIFT)
    shifts = np.stack(np.meshgrid(steps, steps, indexing="ij"), -1).reshape(-1, 2)
    yaws = np.radians(np.arange(0.0, 360.0, COARSE_DEG))
    coarse = scores(yaws, shifts)
    k, j = np.unravel_index(int(coarse.argmin()), coarse.shape)
    fine_yaws = yaws[k] + np.radians(np.arange(-COARSE_DEG, COARSE_DEG + 0.5, 1.0))
    near = np.arange(-COARSE_SHIFT, COARSE_SHIFT + 1)
    fine_shifts = shifts[j] + np.stack(np.meshgrid(near, near, indexing="ij"), -1).reshape(-1, 2)
    fine = scores(fine_yaws, fine_shifts)
    k, j = np.unravel_index(int(fine.argmin()), fine.shape)
    yaw, (sx, sy) = float(fine_yaws[k]), fine_shifts[j] * CELL
    c, s = math.cos(yaw), math.sin(yaw)
    laid = robot_points @ np.array([[c, s], [-s, c]]) + (sx, sy)
    cells = np.clip(np.floor((laid - origin) / CELL).astype(int), 0, shape - 1)
    inliers = float((distance[cells[:, 0], cells[:, 1]] <= INLIER).mean())
    return Match(float(sx), float(sy), math.remainder(yaw, 2 * math.pi), inliers)
