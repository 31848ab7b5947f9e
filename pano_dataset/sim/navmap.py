"""The 2D navigation map: 1 cm occupancy of the robot's height band, eroded by its footprint.

Cell ``[i, j]`` covers ``x in [ox + j*res, ox + (j+1)*res)``, ``y in [oy + i*res, oy + (i+1)*res)``
(row 0 at the lowest y, as in ROS map_server after its image flip). Blocked = an obstacle in the
band between the robot's ground clearance and its height, or no floor. ``free`` says where the
robot's centre may be: farther than radius + margin from anything blocked, in the largest
connected free region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from ..errors import PanoError
from ..scenes import SceneLike
from .pose import Pose2D
from .robot import RobotConfig

RESOLUTION = 0.01  # m per cell
MARGIN = 0.02  # extra clearance (m) on top of the robot radius for a free cell
_EIGHT = np.ones((3, 3), bool)
SIGHT_BAND = 0.01  # metres above and below the camera height that block the line of sight
MIN_ROOM = 1.0  # m²: the least free space a map must leave the robot (``require_room``)

# The most memory one process may spend on a scene's navigation map: building it, drawing it
# and planning on it take about BYTES_PER_CELL per cell (measured: `show` of a 41 m x 41 m
# scan, 16.8M cells, peaked at 1.6 GB). A scene over it is refused before anything is
# allocated: 80M cells, a 90 m x 90 m scene at 1 cm.
MAP_BUDGET = 8e9  # bytes
BYTES_PER_CELL = 100


def check_budget(scene: SceneLike, resolution: float = RESOLUTION) -> None:
    """Refuse a scene whose map at ``resolution`` would need more than ``MAP_BUDGET``,
    estimated from its bounds (plus the 0.5 m the maps pad them by on every side)."""
    x0, y0, x1, y1 = scene.bounds
    w, h = (math.ceil((x1 - x0 + 1.0) / resolution), math.ceil((y1 - y0 + 1.0) / resolution))
    need = w * h * BYTES_PER_CELL
    if need > MAP_BUDGET:
        where = scene.source["path"] if scene.source else scene.name
        raise PanoError(
            f"{where}: its {resolution * 100:g} cm navigation map would be {w:,} x {h:,} = "
            f"{w * h / 1e6:,.0f}M cells, about {need / 1e9:,.0f} GB, over pano's budget of "
            f"{MAP_BUDGET / 1e9:.0f} GB (pano_dataset.sim.navmap.MAP_BUDGET); crop the scene "
            "to the area to navigate, or give --scale if its units are not metres")


@dataclass
class NavMap:
    """Occupancy, clearance and free space of one floor at ``resolution`` metres per cell."""

    blocked: np.ndarray  # bool (H, W)
    clearance: np.ndarray  # float32 (H, W): metres from the cell centre to anything blocked
    free: np.ndarray  # bool (H, W)
    origin: tuple[float, float]
    resolution: float
    robot_radius: float
    margin: float
    # bool (H, W): something stands at the camera's height (what blocks the line of sight);
    # None: use ``blocked``
    sight: np.ndarray | None = field(default=None, repr=False)
    _free_index: np.ndarray | None = field(default=None, repr=False)
    _costmaps: dict = field(default_factory=dict, repr=False)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_blocked(cls, blocked: np.ndarray, origin: tuple[float, float], robot: RobotConfig,
                     resolution: float = RESOLUTION, margin: float = MARGIN) -> NavMap:
        """Erode a blocked-cell grid by the robot and keep the largest connected free region."""
        # distance from a cell centre to the nearest point of a blocked cell: the centre
        # distance minus up to half a cell diagonal, so "free" never overstates clearance
        edt = ndimage.distance_transform_edt(~blocked).astype(np.float32)
        clearance = np.maximum(edt * resolution - resolution * math.sqrt(0.5), 0.0)
        ok = _fits(clearance, robot.radius, margin)
        labels, n = ndimage.label(ok, structure=_EIGHT)
        if n == 0:
            free = ok
        else:
            sizes = np.bincount(labels.ravel())
            sizes[0] = 0
            free = labels == int(np.argmax(sizes))
        return cls(blocked, clearance.astype(np.float32), free, origin, resolution,
                   robot.radius, margin)

    @classmethod
    def from_scene(cls, scene: SceneLike, robot: RobotConfig | None = None,
                   resolution: float = RESOLUTION, margin: float = MARGIN) -> NavMap:
        """Rasterize a scene (built-in, ROS map or mesh): where it gives floor support and
        nothing is in the robot's height band."""
        robot = robot or RobotConfig()
        check_budget(scene, resolution)
        occ = scene.occupancy(robot.ground_clearance, robot.height, resolution)
        navmap = cls.from_blocked(occ.solid, occ.origin, robot, resolution, margin)
        eye = scene.occupancy(robot.camera_height - SIGHT_BAND, robot.camera_height + SIGHT_BAND,
                              resolution)
        navmap.sight = eye.blocked  # the same cells: both rasterizations cover the bounds
        return navmap

    def require_room(self, where: str, robot: RobotConfig, least: float = MIN_ROOM) -> None:
        """Refuse a map where the robot fits in less than ``least`` m² (``where``: the env)."""
        if self.free_area < least:
            raise PanoError(f"{where}: a robot of {robot.base_diameter} m diameter fits in only "
                            f"{self.free_area:.2f} m² of it (open floor {self.open_area:.1f} m² "
                            f"before its footprint, {self.fit_area:.2f} m² after it, every "
                            "region): nothing to navigate; try a finer map resolution, or "
                            "--robot FILE with a smaller base_diameter")

    # ------------------------------------------------------------------ coordinates
    @property
    def shape(self) -> tuple[int, int]:
        return self.blocked.shape

    def to_cell(self, x: float, y: float) -> tuple[int, int]:
        return (int(math.floor((y - self.origin[1]) / self.resolution)),
                int(math.floor((x - self.origin[0]) / self.resolution)))

    def to_world(self, i, j):
        """Centre of cell(s) ``(i, j)`` in metres (scalars or arrays)."""
        return (self.origin[0] + (np.asarray(j) + 0.5) * self.resolution,
                self.origin[1] + (np.asarray(i) + 0.5) * self.resolution)

    def _inside(self, i: int, j: int) -> bool:
        return 0 <= i < self.shape[0] and 0 <= j < self.shape[1]

    def is_free(self, x: float, y: float) -> bool:
        i, j = self.to_cell(x, y)
        return self._inside(i, j) and bool(self.free[i, j])

    def clearance_at(self, x: float, y: float) -> float:
        i, j = self.to_cell(x, y)
        return float(self.clearance[i, j]) if self._inside(i, j) else 0.0

    @property
    def free_area(self) -> float:
        """m² of ``free``: the largest connected region where the robot's centre fits."""
        return float(self.free.sum()) * self.resolution**2

    @property
    def open_area(self) -> float:
        """m² of floor with nothing in the robot's height band (before its footprint)."""
        return float((~self.blocked).sum()) * self.resolution**2

    @property
    def fits(self) -> np.ndarray:
        """bool (H, W): where the robot's centre fits (after its footprint), in every region
        (``free`` is the largest of them)."""
        return _fits(self.clearance, self.robot_radius, self.margin)

    @property
    def fit_area(self) -> float:
        """m² of ``fits``."""
        return float(self.fits.sum()) * self.resolution**2

    # ------------------------------------------------------------------ sampling
    def sample_poses(self, rng: np.random.Generator, n: int) -> list[Pose2D]:
        """``n`` poses at centres of uniformly drawn free cells, with uniform headings."""
        if self._free_index is None:
            self._free_index = np.flatnonzero(self.free)
        if len(self._free_index) == 0:
            raise ValueError("the navigation map has no free cell")
        cells = self._free_index[rng.integers(0, len(self._free_index), size=n)]
        i, j = np.unravel_index(cells, self.shape)
        xs, ys = self.to_world(i, j)
        yaws = rng.uniform(-math.pi, math.pi, size=n)
        return [Pose2D(float(x), float(y), float(a)) for x, y, a in zip(xs, ys, yaws, strict=True)]

    # ------------------------------------------------------------------ planning
    def costmap(self, weight: float, falloff: float) -> np.ndarray:
        """Per-cell travel cost for the planner: 1 in the open, rising to ``1 + weight`` at the
        edge of free space over ``falloff`` metres; ``inf`` where the robot may not be.
        Computed once per (weight, falloff): every goal's planner shares it (read-only)."""
        key = (weight, falloff)
        if key not in self._costmaps:
            cost = self._costmap(weight, falloff)
            cost.flags.writeable = False
            self._costmaps[key] = cost
        return self._costmaps[key]

    def _costmap(self, weight: float, falloff: float) -> np.ndarray:
        edge = self.robot_radius + self.margin
        closeness = np.clip(1.0 - (self.clearance - edge) / falloff, 0.0, 1.0)
        cost = (1.0 + weight * closeness**2).astype(np.float64)
        cost[~self.free] = np.inf
        return cost

    def line_of_sight(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """True when every cell on the segment a-b is free (the robot can drive it)."""
        cells = self._segment_cells(a, b)
        return cells is not None and bool(self.free[cells].all())

    def in_view(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """True when a camera at ``a`` sees a camera at ``b``: nothing stands at the camera's
        height on the segment (a table below it does not hide the view; a wall does)."""
        cells = self._segment_cells(a, b)
        grid = self.blocked if self.sight is None else self.sight
        return cells is not None and not grid[cells].any()

    def _segment_cells(self, a: tuple[float, float], b: tuple[float, float]):
        """The cells (rows, columns) a segment crosses, sampled every half cell; None when it
        leaves the map."""
        n = max(2, int(math.hypot(b[0] - a[0], b[1] - a[1]) / (self.resolution * 0.5)) + 1)
        xs = np.linspace(a[0], b[0], n)
        ys = np.linspace(a[1], b[1], n)
        i = np.floor((ys - self.origin[1]) / self.resolution).astype(np.int64)
        j = np.floor((xs - self.origin[0]) / self.resolution).astype(np.int64)
        if i.min() < 0 or j.min() < 0 or i.max() >= self.shape[0] or j.max() >= self.shape[1]:
            return None
        return i, j

    def shortest_path(self, a: tuple[float, float], b: tuple[float, float]) -> np.ndarray:
        """Shortest free path from a to b as (N, 2) metres: 8-connected Dijkstra with Euclidean
        step costs on the free map, then string-pulled (line-of-sight shortcuts)."""
        from skimage.graph import MCP_Geometric

        for name, (x, y) in (("start", a), ("goal", b)):
            if not self.is_free(x, y):
                raise ValueError(f"{name} ({x:.2f}, {y:.2f}) is not in the free space")
        start, end = self.to_cell(*a), self.to_cell(*b)
        cost = np.where(self.free, 1.0, np.inf)
        mcp = MCP_Geometric(cost, fully_connected=True)
        mcp.find_costs([start], [end], find_all_ends=True)
        cells = np.array(mcp.traceback(end))
        xs, ys = self.to_world(cells[:, 0], cells[:, 1])
        pts = np.stack([xs, ys], axis=1)
        pts[0], pts[-1] = a, b
        return self.string_pull(pts)

    def string_pull(self, pts: np.ndarray) -> np.ndarray:
        """Drop every waypoint that a straight free segment can skip (greedy, farthest first)."""
        out = [pts[0]]
        a, last = 0, len(pts) - 1
        while a < last:
            lo, step = a + 1, 1
            while lo + step <= last and self.line_of_sight(pts[a], pts[lo + step]):
                lo += step
                step *= 2
            hi = min(lo + step, last + 1)
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if self.line_of_sight(pts[a], pts[mid]):
                    lo = mid
                else:
                    hi = mid
            out.append(pts[lo])
            a = lo
        return np.array(out)

    def geodesic(self, a: tuple[float, float], b: tuple[float, float]) -> float:
        """Length (m) of the shortest free path between two points."""
        path = self.shortest_path(a, b)
        return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def _fits(clearance: np.ndarray, radius: float, margin: float) -> np.ndarray:
    """Cells where a robot of ``radius`` may stand: farther than radius + margin from anything
    blocked."""
    return clearance > radius + margin
