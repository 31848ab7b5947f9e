import json

import pytest

from pano_dataset.errors import PanoError
from pano_dataset.sim.robot import RobotConfig


def test_defaults_are_fetch_like():
    r = RobotConfig()
    assert (r.base_diameter, r.height, r.camera_height, r.fov_deg) == (0.56, 1.1, 1.05, 90.0)
    assert (r.forward_step, r.turn_step_deg) == (0.1, 10.0)
    assert r.radius == pytest.approx(0.28)


@pytest.mark.parametrize("field,value,match", [
    ("base_diameter", -1.0, "base_diameter must be a positive number"),
    ("fov_deg", 200.0, "fov_deg must be in"),
    ("depth_min", 20.0, "depth_min < depth_max"),
    ("camera_height", 2.0, "above the robot height"),
    ("forward_step", float("nan"), "forward_step must be a positive number"),
    ("depth_max", 100.0, "uint16"),
])
def test_invalid_values_are_named(field, value, match):
    with pytest.raises(PanoError, match=match):
        RobotConfig(**{field: value})


def test_from_file(tmp_path):
    good = tmp_path / "robot.json"
    good.write_text(json.dumps({"base_diameter": 0.4, "camera_height": 0.8}))
    assert RobotConfig.from_file(good).base_diameter == 0.4
    yml = tmp_path / "robot.yaml"
    yml.write_text("height: 0.5\ncamera_height: 0.45\n")
    assert RobotConfig.from_file(yml).height == 0.5
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"wheels": 3}))
    with pytest.raises(PanoError, match="unknown field"):
        RobotConfig.from_file(bad)
    with pytest.raises(PanoError, match="no such file"):
        RobotConfig.from_file(tmp_path / "missing.json")
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(PanoError, match="cannot parse"):
        RobotConfig.from_file(broken)
