import math

import numpy as np
import pytest

from pano_dataset.errors import PanoError
from pano_dataset.sim.actions import Action
from pano_dataset.sim.pose import Pose2D
from pano_dataset.sim.simulator import Simulator


def _room_centre(scene, k=0):
    x0, y0, x1, y1 = scene.rooms[k].interior
    return (x0 + x1) / 2, (y0 + y1) / 2


def _free_pose(navmap, seed=0):
    return navmap.sample_poses(np.random.default_rng(seed), 1)[0]


def test_actions_move_and_turn(house2_sim, house2_map):
    sim = house2_sim
    start = _free_pose(house2_map)
    sim.reset(Pose2D(start.x, start.y, 0.3))
    assert sim.step(Action.LEFT).pose.yaw == pytest.approx(0.3 + math.radians(10))
    assert sim.step(Action.RIGHT).pose.yaw == pytest.approx(0.3)
    assert sim.step(Action.STOP).pose == sim.pose
    for _ in range(5):
        before = sim.pose
        result = sim.step(Action.FORWARD)
        if result.collided:
            assert result.pose == before
            break
        assert before.distance_to(result.pose) == pytest.approx(0.1)
        assert math.atan2(result.pose.y - before.y, result.pose.x - before.x) == pytest.approx(0.3)
    assert sim.step(0).pose == sim.pose  # plain ints are actions too


def test_driving_into_a_wall_collides_and_never_passes(house2, house2_sim, house2_map):
    sim = house2_sim
    x0, y0, x1, y1 = house2.rooms[0].interior
    cx = (x0 + x1) / 2
    # face the room's north wall from a free spot on the centre line
    start = next(Pose2D(cx, y, math.pi / 2) for y in np.arange(y0 + 0.4, y1, 0.01)
                 if house2_map.is_free(cx, y))
    sim.reset(start)
    collisions = 0
    for _ in range(int((y1 - y0) / 0.1) + 20):
        before = sim.pose
        result = sim.step(Action.FORWARD)
        assert not sim.collides(sim.pose)
        if result.collided:
            collisions += 1
            assert result.pose == before
    assert collisions > 0
    assert sim.pose.y < y1 - sim.robot.radius + 1e-6  # still inside the room


def test_reset_into_a_wall_is_refused(house2, house2_sim):
    x0, y0, _, _ = house2.rooms[0].interior
    with pytest.raises(ValueError, match="collides"):
        house2_sim.reset(Pose2D(x0, y0, 0.0))


@pytest.mark.parametrize("resolution", [64, 128, 256])
def test_render_shapes_and_ranges(house2, house2_map, resolution):
    with Simulator(house2, resolution=resolution, renderer="tiny") as sim:
        frame = sim.render(_free_pose(house2_map, seed=resolution))
    assert frame.rgb.shape == (resolution, resolution, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.shape == (resolution, resolution) and frame.depth.dtype == np.uint16
    valid = frame.depth[frame.depth > 0]
    assert valid.size > 0.9 * frame.depth.size  # walls, floor and ceiling everywhere
    assert valid.min() >= 100 and valid.max() <= 10000
    assert frame.rgb.std() > 5  # textured, not a flat colour


def test_depth_is_metric_millimetres(house2, house2_sim, house2_map):
    """Facing a wall from a known distance, the centre pixel reads that distance in mm."""
    x0, y0, x1, y1 = house2.rooms[0].interior
    cx = (x0 + x1) / 2
    for y in np.arange(y0 + 0.5, y1 - 0.5, 0.05):
        if house2_map.is_free(cx, y) and house2_map.clearance_at(cx, y) > 0.4:
            break
    # a ray straight up the room hits the first box above (furniture or the wall)
    tops = [b.lo[1] for b in house2.boxes if b.kind in ("wall", "furniture")
            and b.lo[0] <= cx <= b.hi[0] and b.lo[1] > y and b.lo[2] < 1.05 < b.hi[2]]
    frame = house2_sim.render(Pose2D(cx, y, math.pi / 2))
    n = frame.depth.shape[0]
    centre = frame.depth[n // 2 - 1:n // 2 + 1, n // 2 - 1:n // 2 + 1].astype(float).mean()
    assert centre == pytest.approx((min(tops) - y) * 1000, rel=0.02)


def test_panorama_is_eight_views_45_degrees_apart(house2_sim, house2_map):
    pose = _free_pose(house2_map, seed=3)
    views = house2_sim.panorama(pose)
    assert len(views) == 8
    for k in (0, 3, 7):
        again = house2_sim.render(pose.turned(math.radians(45 * k)))
        np.testing.assert_array_equal(views[k].depth, again.depth)
        np.testing.assert_array_equal(views[k].rgb, again.rgb)
    assert not np.array_equal(views[0].rgb, views[4].rgb)


def test_egl_shows_the_same_geometry_as_tinyrenderer(house2, house2_map):
    pose = _free_pose(house2_map, seed=5)
    try:
        egl = Simulator(house2, resolution=128, renderer="egl")
    except PanoError as exc:
        pytest.skip(str(exc))
    with egl, Simulator(house2, resolution=128, renderer="tiny") as tiny:
        a, b = egl.render(pose).depth.astype(int), tiny.render(pose).depth.astype(int)
    # TinyRenderer samples pixels about half a pixel away from OpenGL's pixel centres: compare
    # each pixel with the best of its 3x3 neighbourhood in the other image
    pad = np.pad(b, 1, mode="edge")
    diff = np.min([np.abs(a - pad[i:i + 128, j:j + 128]) for i in range(3) for j in range(3)], 0)
    assert (diff <= np.maximum(20, 0.03 * b)).mean() > 0.97


def test_bad_renderer_and_resolution(house2):
    with pytest.raises(PanoError, match="unknown renderer"):
        Simulator(house2, renderer="vulkan")
    with pytest.raises(PanoError, match="resolution"):
        Simulator(house2, resolution=3)
