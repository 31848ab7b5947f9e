"""pano-dataset verify: a clean build passes; each corruption is caught and names its file."""

import json
import shutil
import subprocess
import sys

import pytest

from pano_dataset.cli import main


@pytest.fixture
def copy(tiny_build, tmp_path):
    """Every root of the tiny build, copied (sharing a build is copying its folders)."""
    for root in tiny_build.values():
        shutil.copytree(root, tmp_path / root.name)
    return tmp_path


def _flip(path, offset):
    data = bytearray(path.read_bytes())
    data[offset] ^= 0xFF
    path.write_bytes(bytes(data))


def verify(path):
    return subprocess.run([sys.executable, "-m", "pano_dataset.cli", "verify", str(path)],
                          capture_output=True, text=True)


def test_a_clean_build_and_its_copy_pass(tiny_build, copy, capsys):
    assert main(["verify", str(tiny_build["trajectories"].parent)]) == 0
    assert main(["verify", str(copy)]) == 0
    out = capsys.readouterr().out
    assert out.count(": ok") == 2 * len(tiny_build)


def _data(root):
    return sorted((root / "data").rglob("*.parquet"))[-1]  # the last (or only) data file


def _log(root):
    return sorted((root / "raw").glob("*.mcap"))[2]


@pytest.mark.parametrize("case", ["parquet byte", "mcap byte", "missing file", "truncated mcap",
                                  "manifest counts"])
def test_each_corruption_is_caught(copy, case):
    root = copy / "house2-trajectories"
    if case == "parquet byte":
        target = _data(root)
        _flip(target, target.stat().st_size // 2)
    elif case == "mcap byte":
        target = _log(root)
        _flip(target, target.stat().st_size // 2)
    elif case == "missing file":
        target = _log(root)
        target.unlink()
    elif case == "truncated mcap":
        target = _log(root)
        target.write_bytes(target.read_bytes()[: target.stat().st_size // 2])
    else:
        target = root / "pano" / "manifest.json"
        m = json.loads(target.read_text())
        m["counts"]["frames"] += 1
        target.write_text(json.dumps(m))
    r = verify(copy)
    assert r.returncode == 1, r.stdout
    assert "Traceback" not in r.stderr
    assert str(target) in r.stdout
    assert f"{copy / 'house2-panoramas'}: ok" in r.stdout
    if case in ("mcap byte", "truncated mcap"):
        assert f"{target}: broken MCAP" in r.stdout
    if case == "missing file":
        assert f"{target}: missing" in r.stdout


@pytest.mark.parametrize("kind,what", [("autoencoder", "data"), ("goal_pairs", "raw")])
def test_corruption_of_the_other_kinds_is_caught(copy, kind, what):
    root = copy / f"house2-{kind}"
    target = sorted((root / what).rglob("*.parquet" if what == "data" else "*.mcap"))[-1]
    _flip(target, target.stat().st_size // 2)
    r = verify(root)
    assert r.returncode == 1 and str(target) in r.stdout, r.stdout


def test_verify_of_something_else_is_a_one_line_error(tmp_path):
    r = verify(tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr and str(tmp_path) in r.stderr
