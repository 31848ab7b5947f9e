"""Expert path planning: one Dijkstra field per goal serves every start that heads there.

Two fields are grown from the goal on a coarse grid (every ``factor``-th cell of the 1 cm
map: 3 cm in the builds): one over the costmap (the expert path, kept off the walls) and one
with unit costs (the geodesic for SPL, string-pulled on the 1 cm free map). Both use
scikit-image's compiled Dijkstra. The paths' ends are the
exact 1 cm start and goal positions. The fields are grown once per goal, over the whole map,
so every start of that goal (and every resampled one) is a traceback.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..sim.navmap import NavMap

WAYPOINT_SPACING = 0.01  # metres between expert waypoints
NEAR_CELLS = 10  # coarse cells searched around a point off the coarse free space (30 cm)


@dataclass(frozen=True)
class PlannerParams:
    """How the expert plans (docs/expert-trajectories.md); a build's config hash covers every
    field, and every field reaches ``GoalPlanner``."""

    factor: int = 3
    """Coarse grid: every ``factor``-th cell of the 1 cm map (3 cm), for speed."""
    weight: float = 4.0
    """Extra cost at the edge of free space (a cell there costs ``1 + weight``)."""
    falloff: float = 0.5
    """Metres from the edge of free space over which the extra cost falls to 0."""

    def to_dict(self) -> dict:
        return asdict(self)


PLANNER = PlannerParams()  # the builds' expert


@dataclass(frozen=True)
class Plan:
    """The expert's waypoints (N, 2) from start to goal, 1 cm apart, and the geodesic length."""

    waypoints: np.ndarray
    geodesic: float

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1).sum())


def resample(points: np.ndarray, spacing: float = WAYPOINT_SPACING) -> np.ndarray:
    """Points every ``spacing`` metres along a polyline (its two ends included)."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    dist = np.concatenate([[0.0], np.cumsum(seg)])
    if dist[-1] == 0:
        return points[:1].copy()
    n = max(2, int(math.ceil(dist[-1] / spacing)) + 1)
    s = np.linspace(0.0, dist[-1], n)
    return np.stack([np.interp(s, dist, points[:, 0]), np.interp(s, dist, points[:, 1])], 1)


class GoalPlanner:
    """Plans from any number of starts to one goal with two shared Dijkstra fields."""

    def __init__(self, navmap: NavMap, goal: tuple[float, float],
                 params: PlannerParams = PLANNER) -> None:
        self.navmap = navmap
        self.goal = (float(goal[0]), float(goal[1]))
        self.factor = factor = params.factor
        # coarse cell [a, b] stands for fine cell [a*f + f//2, b*f + f//2]
        off = factor // 2
        self._cost = navmap.costmap(params.weight, params.falloff)[off::factor, off::factor]
        self._unit = np.where(np.isfinite(self._cost), 1.0, np.inf)
        self._goal_cell = self._snap(self.goal)
        self._mcp = None

    def _coarse_to_world(self, cells: np.ndarray) -> np.ndarray:
        f, off = self.factor, self.factor // 2
        xs, ys = self.navmap.to_world(cells[:, 0] * f + off, cells[:, 1] * f + off)
        return np.stack([xs, ys], axis=1)

    def _snap(self, xy: tuple[float, float]) -> tuple[int, int]:
        """The coarse free cell nearest to a free point that a straight free line reaches."""
        i, j = self.navmap.to_cell(*xy)
        ci, cj = i // self.factor, j // self.factor
        h, w = self._cost.shape
        best = None
        for r in range(0, 4):
            for a in range(ci - r, ci + r + 1):
                for b in range(cj - r, cj + r + 1):
                    if not (0 <= a < h and 0 <= b < w) or not np.isfinite(self._cost[a, b]):
                        continue
                    p = self._coarse_to_world(np.array([[a, b]]))[0]
                    d = math.hypot(p[0] - xy[0], p[1] - xy[1])
                    if (best is None or d < best[0]) and self.navmap.line_of_sight(xy, p):
                        best = (d, (a, b))
            if best is not None:
                return best[1]
        raise ValueError(f"({xy[0]:.2f}, {xy[1]:.2f}) is not in the free space")

    def _fields(self):
        """The two Dijkstra fields from the goal, grown over the whole map once."""
        if self._mcp is None:
            from skimage.graph import MCP_Geometric

            expert = MCP_Geometric(self._cost, fully_connected=True)
            costs, _ = expert.find_costs([self._goal_cell])
            unit = MCP_Geometric(self._unit, fully_connected=True)
            unit_costs, _ = unit.find_costs([self._goal_cell])
            self._mcp = (expert, costs, unit)
            self._unit_costs = unit_costs
        return self._mcp

    def distance(self, xy: tuple[float, float]) -> float:
        """Metres from ``xy`` to the goal along the coarse grid's 8-connected unit-cost field
        (a lookup: no search; a few per cent above the string-pulled geodesic): through the
        nearest coarse cell a straight free line reaches or, for a point squeezed against an
        edge where there is none, the best coarse cell within ``NEAR_CELLS``; ``inf`` only
        where no reachable cell is that near."""
        self._fields()
        step = self.factor * self.navmap.resolution
        try:
            cell = self._snap(xy)
        except ValueError:
            i, j = self.navmap.to_cell(*xy)
            ci, cj, r = i // self.factor, j // self.factor, NEAR_CELLS
            h, w = self._unit_costs.shape
            a0, b0 = max(0, ci - r), max(0, cj - r)
            window = self._unit_costs[a0:min(h, ci + r + 1), b0:min(w, cj + r + 1)]
            if not np.isfinite(window).any():
                return math.inf
            a, b = np.nonzero(np.isfinite(window))
            cells = np.stack([a + a0, b + b0], axis=1)
            d = window[a, b] * step + np.hypot(*(self._coarse_to_world(cells) - xy).T)
            return float(d.min())
        return float(self._unit_costs[cell]) * step + math.dist(
            xy, self._coarse_to_world(np.array([cell]))[0])

    def plan(self, starts: list[tuple[float, float]], geodesic: bool = True
             ) -> list[Plan | None]:
        """A plan per start (None where the goal cannot be reached from it). ``geodesic=False``
        leaves the plans' geodesic length unmeasured (NaN): the string-pulling it takes is
        about half a plan's cost, and labelling a pose needs only the waypoints."""
        expert, costs, unit = self._fields()
        out: list[Plan | None] = []
        for start in starts:
            cell = self._snap(start)
            if not np.isfinite(costs[cell]):
                out.append(None)
                continue
            # tracebacks run from the goal to the start: reverse them
            path = self._coarse_to_world(np.array(expert.traceback(cell))[::-1])
            path = np.vstack([start, path, self.goal])
            length = math.nan
            if geodesic:
                geo = self._coarse_to_world(np.array(unit.traceback(cell))[::-1])
                geo = self.navmap.string_pull(np.vstack([start, geo, self.goal]))
                length = float(np.linalg.norm(np.diff(geo, axis=0), axis=1).sum())
            out.append(Plan(resample(path), length))
        return out
