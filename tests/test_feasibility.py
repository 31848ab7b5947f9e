"""Maps too narrow for the robot: the feasibility check on small grids, and a build of a
furnished apartment refused at once, before any rendering."""

import re
from collections import Counter

import numpy as np
import pytest
import scans

from pano_dataset.build.config import BuildConfig, preset_values
from pano_dataset.build.room import check_room, shortfalls
from pano_dataset.cli import main
from pano_dataset.errors import PanoError
from pano_dataset.expert.feasibility import RoomReport
from pano_dataset.expert.pairs import sample_pairs
from pano_dataset.read.show_env import MAP_COLOURS, map_image
from pano_dataset.scenes import ImportOptions
from pano_dataset.scenes.rosmap import load_rosmap
from pano_dataset.sim.navmap import NavMap
from pano_dataset.sim.pose import Pose2D
from pano_dataset.sim.robot import RobotConfig
from pano_dataset.sim.simulator import Simulator

SMALL = RobotConfig(base_diameter=0.2, height=0.5, camera_height=0.4)
DEFAULT = preset_values("default", "apartment")  # an imported env counts as house17
AREAS = re.compile(r"open floor ([\d.]+) m² before the robot's footprint, ([\d.]+) m² after it "
                   r"\(where its centre fits\), ([\d.]+) m² in the largest connected region")


def _config(pairs_per_goal, kind="all", goals=64):
    """A build of ``goals`` goals, each with ``pairs_per_goal`` pairs per class."""
    return BuildConfig(env="t", scene_sha256="", kind=kind, goals=goals,
                       pairs=pairs_per_goal * goals)


def _walled(size, *rects, robot=SMALL):
    """A map of ``size`` (m) blocked but for the rectangles (x0, y0, x1, y1) in metres."""
    blocked = np.ones((round(size[1] / 0.01), round(size[0] / 0.01)), bool)
    for x0, y0, x1, y1 in rects:
        blocked[round(y0 / 0.01):round(y1 / 0.01), round(x0 / 0.01):round(x1 / 0.01)] = False
    return NavMap.from_blocked(blocked, (0.0, 0.0), robot)


def _corridor(length):
    """A 1 m wide corridor of ``length`` m, for the small robot."""
    return _walled((length + 0.1, 1.1), (0.05, 0.05, length + 0.05, 1.05))


def _two_rooms(door):
    """A 1.4 m square room and a 0.4 m x 8 m one beside it (more floor, less room for the
    small robot's centre), joined by a ``door`` (m) wide."""
    return _walled((2.0, 8.1), (0.05, 0.05, 1.45, 1.45), (1.55, 0.05, 1.95, 8.05),
                   (1.45, 0.6, 1.55, 0.6 + door))


def test_a_corridor_too_short_for_a_start_1_m_from_its_goal():
    m = _corridor(1.7)
    problems = shortfalls(_config(4), m)
    assert problems.keys() == {"trajectories", "goal_pairs"}  # views need no distances
    assert re.fullmatch(r"\d+ of 64 goals drawn have no start 1.0 m away",
                        problems["trajectories"])
    check_room(_config(4, "autoencoder"), m, "corridor")
    with pytest.raises(PanoError) as err:
        check_room(_config(4, "trajectories"), m, "corridor")
    msg = str(err.value)
    assert msg.startswith("corridor: too narrow for a robot of 0.20 m diameter: ")
    assert [float(a) for a in AREAS.search(msg).groups()] == [1.7, 1.11, 1.11]
    assert "goal_pairs" not in msg and "\n" not in msg
    with pytest.raises(PanoError) as again:  # seeded: the same sample, the same message
        check_room(_config(4, "trajectories"), m, "corridor")
    assert str(again.value) == msg


def test_goal_pairs_need_easy_negatives_as_sample_pairs_does():
    """A 3 m corridor has starts 1 m away but, near its middle, every pose 1 m away is in
    plain sight within 2 m: the check and ``sample_pairs`` both refuse; 6 m are enough."""
    assert shortfalls(_config(4), _corridor(3.0)).keys() == {"goal_pairs"}
    with pytest.raises(PanoError, match="too small for goal pairs"):
        sample_pairs(_corridor(3.0), Pose2D(1.55, 0.55), 4, np.random.default_rng(0), Counter())
    assert shortfalls(_config(4), _corridor(6.0)) == {}
    assert len(sample_pairs(_corridor(6.0), Pose2D(3.05, 0.55), 4, np.random.default_rng(0),
                            Counter())) == 8


def test_more_pairs_a_goal_need_more_room():
    """sample_pairs finds a goal's easy negatives among a fixed number of draws: a room that
    has enough for a few pairs has too few for a default build's 300."""
    room = _walled((4.1, 3.1), (0.05, 0.05, 4.05, 3.05), robot=RobotConfig())
    assert shortfalls(_config(4), room) == {}
    assert shortfalls(_config(300), room).keys() == {"goal_pairs"}
    with pytest.raises(PanoError, match="found only"):
        sample_pairs(room, Pose2D(2.05, 1.55), 300, np.random.default_rng(0), Counter())


def test_a_room_big_enough_hosts_every_kind(house2_map):
    room = _walled((5.1, 4.1), (0.05, 0.05, 5.05, 4.05), robot=RobotConfig())
    assert shortfalls(_config(300), room) == {}
    assert shortfalls(_config(300), house2_map) == {}
    check_room(_config(300), house2_map, "house2")


def test_only_the_robots_region_counts():
    """Two rooms whose door is too narrow for the robot: it is confined to the square one
    (the other has more floor but less room for its centre), which is too small for starts
    1 m away and for easy negatives, though poses of the other room would be far enough."""
    apart, joined = _two_rooms(0.2), _two_rooms(0.9)
    report = RoomReport.of(apart)
    assert report.open_area == pytest.approx(1.96 + 3.2 + 0.02)
    assert report.region_area == pytest.approx(1.146**2, rel=0.03)
    assert report.region_area < report.fit_area - 1.0  # the long room is cut off
    assert shortfalls(_config(4), apart).keys() == {"trajectories", "goal_pairs"}
    assert joined.free_area == joined.fit_area > report.fit_area
    assert shortfalls(_config(4), joined) == {}


def test_the_map_picture_tells_where_the_robot_fits():
    m = _two_rooms(0.2)
    img = map_image(m)[::-1]  # row 0 at the lowest y again, as the map

    def cells(name):
        return (img == MAP_COLOURS[name]).all(axis=2)

    np.testing.assert_array_equal(cells("largest region"), m.free)
    np.testing.assert_array_equal(cells("fits, cut off"), m.fits & ~m.free)
    np.testing.assert_array_equal(cells("too near"), ~m.blocked & ~m.fits)
    np.testing.assert_array_equal(cells("blocked"), m.blocked)


@pytest.fixture(scope="module")
def apartment(tmp_path_factory):
    return scans.apartment_map(tmp_path_factory.mktemp("apartment"))


@pytest.mark.parametrize("dry_run", [False, True])
def test_a_default_build_of_a_narrow_apartment_is_refused_before_any_work(
        apartment, tmp_path, capsys, monkeypatch, dry_run):
    """The user's case: 54 m² of floor, about 1 m² where the robot fits. The default build
    used to render for minutes and fail at goal pairs; now no simulator is even made."""
    def no_simulator(*args, **kwargs):
        raise AssertionError("a simulator was created")

    monkeypatch.setattr(Simulator, "__init__", no_simulator)
    out = tmp_path / "out"
    argv = ["build", "--env", str(apartment), "--out", str(out), "--workers", "1"]
    assert main(argv + ["--dry-run"] * dry_run) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "Traceback" not in err[0], err
    msg = err[0]
    assert msg.startswith(f"pano-dataset: error: {apartment}: too narrow for a robot of 0.56 m")
    open_floor, fits, region = (float(a) for a in AREAS.search(msg).groups())
    assert 52 < open_floor < 58 and 1.0 <= region == fits < 1.5
    goals, pairs = DEFAULT["goals"], DEFAULT["pairs"] // DEFAULT["goals"]  # house17's counts
    assert re.search(rf"trajectories: \d+ of {goals} goals drawn have no start 1.0 m away", msg)
    assert (f"goal_pairs: {goals} of {goals} goals drawn have too few easy negatives for "
            f"{pairs} pairs") in msg
    assert msg.endswith("try a finer map resolution, or --robot FILE with a smaller "
                        "base_diameter")
    assert not out.exists()


def test_the_narrow_apartment_still_gives_views_and_fits_a_smaller_robot(apartment, tmp_path,
                                                                        capsys):
    out = tmp_path / "out"
    argv = ["build", "--env", str(apartment), "--workers", "1", "--out", str(out)]
    assert main(argv + ["--kind", "goal_pairs", "--preset", "tiny"]) == 2
    assert "goal_pairs: 4 of 4 goals drawn" in capsys.readouterr().err
    assert main(argv + ["--kind", "autoencoder", "--dry-run"]) == 0  # the default preset
    assert "estimate: autoencoder 24,000 frames" in capsys.readouterr().out
    scene = load_rosmap(apartment, ImportOptions(), "apartment")
    small = NavMap.from_scene(scene, RobotConfig(base_diameter=0.3))  # fits the aisles
    assert small.free_area > 10 and shortfalls(_config(300), small) == {}


def test_show_prints_the_room_and_what_a_default_build_refuses(apartment, tmp_path, capsys):
    assert main(["show", "--env", str(apartment), "--out", str(tmp_path / "a.png"),
                 "--resolution", "16", "--views", "1", "--renderer", "tiny"]) == 0
    lines = capsys.readouterr().out.splitlines()
    room = next(ln for ln in lines if ln.startswith("room: "))
    assert AREAS.fullmatch(room.removeprefix("room: "))
    verdict = next(ln for ln in lines if ln.startswith("a default build: "))
    assert verdict.startswith("a default build: refused, trajectories: ")
    goals = DEFAULT["goals"]
    assert f"goal_pairs: {goals} of {goals} goals drawn" in verdict  # the default preset's
    assert (tmp_path / "a.png").is_file()
