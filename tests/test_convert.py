"""pano-dataset convert: MCAP raw logs -> the trajectories dataset, equal data columns."""

import hashlib
import subprocess
import sys

import pyarrow.parquet as pq
import pytest

from pano_dataset.cli import main
from pano_dataset.hashing import hash_table


def data_hash(root):
    """The frames' values, episode by episode, whatever files hold them."""
    h = hashlib.sha256()
    for path in sorted((root / "data").rglob("*.parquet")):
        pf = pq.ParquetFile(path)
        for k in range(pf.num_row_groups):
            hash_table(h, pf.read_row_group(k))
    return h.hexdigest()


def test_convert_round_trip_gives_the_same_data_columns(tiny_build, tmp_path):
    raw = tiny_build["trajectories"] / "raw"
    assert main(["convert", str(raw), "--out", str(tmp_path)]) == 0
    converted = tmp_path / "house2-trajectories"
    assert data_hash(converted) == data_hash(tiny_build["trajectories"])
    import json

    info = json.loads((converted / "meta" / "info.json").read_text())
    original = json.loads((tiny_build["trajectories"] / "meta" / "info.json").read_text())
    assert info["splits"] == original["splits"]
    assert info["total_frames"] == original["total_frames"]


def run(*args):
    return subprocess.run([sys.executable, "-m", "pano_dataset.cli", "convert", *args],
                          capture_output=True, text=True)


@pytest.mark.parametrize("case", ["not_mcap", "truncated", "missing_topic", "empty"])
def test_bad_raw_logs_are_one_line_errors(tiny_build, tmp_path, case):
    raw = tmp_path / "raw"
    raw.mkdir()
    source = sorted((tiny_build["trajectories"] / "raw").glob("*.mcap"))[0]
    if case == "not_mcap":
        (raw / "episode-000000.mcap").write_text("hello")
        message = "not an MCAP file"
    elif case == "truncated":
        data = source.read_bytes()
        (raw / "episode-000000.mcap").write_bytes(data[: len(data) // 2])
        message = "complete messages"
    elif case == "missing_topic":
        panoramas = sorted((tiny_build["panoramas"] / "raw").glob("*.mcap"))[0]
        (raw / "panoramas.mcap").write_bytes(panoramas.read_bytes())
        message = "missing required topic(s) /nav/action"
    else:
        message = "no .mcap files"
    result = run(str(raw), "--out", str(tmp_path / "out"))
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and message in lines[0]
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
