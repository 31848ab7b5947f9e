"""MCAP raw logs: CRC-validated read-back, exact pixels, byte determinism, atomic finish."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from pano_dataset.format.rawlog import TOPICS, RawLogWriter, read_frames
from pano_dataset.sim.actions import Action
from pano_dataset.sim.pose import Pose2D

NAMES = ["forward", "left", "right", "stop"]


def drive(sim, navmap, n=12, seed=0):
    """A short recorded drive: (pose, frame, action name) per step."""
    start = navmap.sample_poses(np.random.default_rng(seed), 1)[0]
    sim.reset(start)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        a = Action.STOP if k == n - 1 else Action(int(rng.integers(0, 3)))
        out.append((sim.pose, sim.render(), NAMES[int(a)]))
        sim.step(a)
    return out


def write(path, steps, navmap, goal):
    meta = {"pano": {"env": "house2", "seed": "0"}, "episode": {"index": "0", "split": "train"}}
    with RawLogWriter(path, meta, resolution=64) as log:
        log.write_map(0, navmap.blocked, navmap.origin, navmap.resolution)
        log.write_plan(0, np.array([[goal.x, goal.y]]))
        for k, (pose, frame, action) in enumerate(steps):
            log.write_frame(k * 100_000_000, pose, frame.rgb, frame.depth, action, goal)


def test_read_back_is_exact_and_crc_valid(house2_sim, house2_map, tmp_path):
    steps = drive(house2_sim, house2_map)
    goal = Pose2D(1.0, 2.0, 0.5)
    path = tmp_path / "episode-000000.mcap"
    write(path, steps, house2_map, goal)
    assert path.exists() and not (tmp_path / "episode-000000.mcap.partial").exists()
    frames = read_frames(path)
    assert len(frames) == len(steps)
    for (pose, frame, action), got in zip(steps, frames, strict=True):
        np.testing.assert_array_equal(got["rgb"], frame.rgb)
        np.testing.assert_array_equal(got["depth"], frame.depth)  # uint16 mm both sides
        assert got["depth"].dtype == np.uint16
        assert got["action"] == action
        assert np.allclose(got["pose"].as_array(), pose.as_array(), atol=1e-6)


def test_topics_schemas_and_metadata(house2_sim, house2_map, tmp_path):
    from mcap.reader import make_reader

    path = tmp_path / "log.mcap"
    write(path, drive(house2_sim, house2_map, n=3), house2_map, Pose2D(1.0, 2.0))
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert topics == {
        "/camera/rgb": "foxglove.CompressedImage", "/camera/depth": "foxglove.RawImage",
        "/camera/calibration": "foxglove.CameraCalibration", "/robot/pose": "foxglove.PoseInFrame",
        "/tf": "foxglove.FrameTransform", "/nav/goal": "foxglove.PoseInFrame",
        "/nav/plan": "foxglove.PosesInFrame", "/nav/action": "pano.Action",
        "/map": "foxglove.Grid"}
    assert set(TOPICS.values()) - {"/pair/label"} == set(topics)  # pairs: tests/test_pairs.py
    assert meta["episode"] == {"index": "0", "split": "train"} and meta["pano"]["env"] == "house2"
    assert summary.statistics.channel_message_counts  # a summary section: the file is finished


def test_same_frames_give_the_same_bytes(house2_sim, house2_map, tmp_path):
    steps = drive(house2_sim, house2_map, n=5, seed=2)
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    write(a, steps, house2_map, Pose2D(0.0, 0.0))
    write(b, steps, house2_map, Pose2D(0.0, 0.0))
    assert a.read_bytes() == b.read_bytes()


def test_a_killed_writer_leaves_only_a_partial_file(tmp_path):
    from mcap.reader import make_reader

    path = tmp_path / "killed.mcap"
    code = textwrap.dedent(f"""
        import os, numpy as np
        from pano_dataset.sim.pose import Pose2D
        from pano_dataset.format.rawlog import RawLogWriter
        log = RawLogWriter({str(path)!r}, {{}}, resolution=32)
        for k in range(50):
            log.write_frame(k, Pose2D(0, 0, 0), np.zeros((32, 32, 3), np.uint8),
                            np.full((32, 32), 1000, np.uint16))
        os.kill(os.getpid(), 9)
    """)
    subprocess.run([sys.executable, "-c", code], check=False)
    assert not path.exists()
    partial = tmp_path / "killed.mcap.partial"
    assert partial.exists()
    with open(partial, "rb") as f, pytest.raises(Exception):  # noqa: B017 - any mcap error
        make_reader(f).get_summary()
