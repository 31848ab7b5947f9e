import math

import numpy as np
import pytest

from pano_dataset.sim.navmap import NavMap
from pano_dataset.sim.pose import Pose2D
from pano_dataset.sim.robot import RobotConfig

SMALL = RobotConfig(base_diameter=0.2, height=0.5, camera_height=0.4)


def _room(w, h, res=0.01):
    blocked = np.zeros((round(h / res), round(w / res)), bool)
    blocked[:5], blocked[-5:], blocked[:, :5], blocked[:, -5:] = True, True, True, True
    return blocked


def test_free_poses_do_not_collide_in_pybullet(house2_map, house2_sim):
    rng = np.random.default_rng(0)
    poses = house2_map.sample_poses(rng, 3000)
    hits = [p for p in poses if house2_sim.collides(p)]
    assert not hits, f"{len(hits)} map-free poses collide, e.g. {hits[:3]}"


def test_blocked_poses_collide_in_pybullet(house2, house2_map, house2_sim):
    """Cells inside the building whose clearance is below the radius by a margin collide."""
    m, r = house2_map, house2_sim.robot.radius
    x0, y0, x1, y1 = house2.bounds
    i0, j0 = m.to_cell(x0, y0)
    i1, j1 = m.to_cell(x1, y1)
    sub = m.clearance[i0:i1, j0:j1]
    ii, jj = np.nonzero(sub < r - 0.02)
    rng = np.random.default_rng(1)
    pick = rng.choice(len(ii), size=2000, replace=False)
    xs, ys = m.to_world(ii[pick] + i0, jj[pick] + j0)
    misses = [(x, y) for x, y in zip(xs, ys, strict=True) if not house2_sim.collides(Pose2D(x, y))]
    assert not misses, f"{len(misses)} blocked poses do not collide, e.g. {misses[:3]}"


def test_free_space_is_one_connected_region_away_from_walls(house2_map):
    from scipy import ndimage

    _, n = ndimage.label(house2_map.free, structure=np.ones((3, 3)))
    assert n == 1
    assert house2_map.clearance[house2_map.free].min() > house2_map.robot_radius


def test_sampling_is_seeded(house2_map):
    a = house2_map.sample_poses(np.random.default_rng(7), 50)
    b = house2_map.sample_poses(np.random.default_rng(7), 50)
    assert a == b
    assert all(house2_map.is_free(p.x, p.y) for p in a)


def test_geodesic_in_an_open_room_is_the_straight_line():
    m = NavMap.from_blocked(_room(3.0, 2.0), (0.0, 0.0), SMALL)
    assert m.geodesic((0.5, 1.0), (2.5, 1.0)) == pytest.approx(2.0, abs=0.01)
    assert m.geodesic((0.5, 0.5), (2.5, 1.5)) == pytest.approx(math.hypot(2, 1), abs=0.015)


def test_geodesic_goes_round_a_wall():
    blocked = _room(4.0, 4.0)
    blocked[:300, 195:205] = True  # a wall from the bottom up to y = 3 m at x = 2 m
    m = NavMap.from_blocked(blocked, (0.0, 0.0), SMALL)
    a, b = (1.0, 1.0), (3.0, 1.0)
    length = m.geodesic(a, b)
    # the wall dilated by the robot: its tip corners (1.95, 3) and (2.05, 3) become arcs of
    # radius rho; the path is a tangent, an arc, the 0.1 m top, an arc and a tangent
    rho = m.robot_radius + m.margin + 0.01 * math.sqrt(0.5)
    d = math.hypot(1.95 - a[0], 3.0 - a[1])
    alpha = math.atan2(a[1] - 3.0, a[0] - 1.95) % (2 * math.pi)
    gamma = alpha - math.acos(rho / d)
    expected = 2 * (math.sqrt(d * d - rho * rho) + rho * (gamma - math.pi / 2)) + 0.1
    assert length == pytest.approx(expected, rel=0.02)
    path = m.shortest_path(a, b)
    assert all(m.line_of_sight(p, q) for p, q in zip(path[:-1], path[1:], strict=True))
    assert max(p[1] for p in path) > 3.0


def test_geodesic_round_an_l_corridor():
    blocked = np.ones((300, 300), bool)
    blocked[20:80, 20:280] = False  # corridor along x at the bottom, 0.6 m wide
    blocked[20:280, 220:280] = False  # corridor along y at the right
    m = NavMap.from_blocked(blocked, (0.0, 0.0), SMALL)
    length = m.geodesic((0.4, 0.5), (2.5, 2.6))
    # the string-pulled path cuts the inner corner: shorter than the Manhattan walk
    # along the corridor centre lines, longer than the straight line
    assert math.hypot(2.1, 2.1) < length < 2.1 + 2.1
    assert length == pytest.approx(
        math.hypot(2.2 - 0.4 + m.robot_radius, 0) + math.hypot(0, 2.6 - 0.8 - m.robot_radius),
        rel=0.1)


def test_geodesic_rejects_points_outside_free_space():
    m = NavMap.from_blocked(_room(3.0, 2.0), (0.0, 0.0), SMALL)
    with pytest.raises(ValueError, match="not in the free space"):
        m.geodesic((0.01, 0.01), (1.0, 1.0))


def test_costmap_grows_near_obstacles(house2_map):
    cost = house2_map.costmap(4.0, 0.5)
    assert np.isinf(cost[~house2_map.free]).all()
    free_cost = cost[house2_map.free]
    assert free_cost.min() == pytest.approx(1.0)
    near = house2_map.free & (house2_map.clearance < house2_map.robot_radius + 0.1)
    far = house2_map.free & (house2_map.clearance > house2_map.robot_radius + 0.6)
    assert cost[near].mean() > cost[far].mean() + 1.0
