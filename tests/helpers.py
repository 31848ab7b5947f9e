"""Test helpers: reading a built root (its manifest, pano's episode table and its data
columns) and checking the CLI's one-line errors."""

import json

import pyarrow as pa
import pyarrow.parquet as pq


def episodes(root):
    return pq.read_table(root / "pano" / "episodes.parquet").to_pandas()


def frames_table(root, columns):
    """The columns of every data file of a root, in order."""
    return pa.concat_tables(pq.read_table(p, columns=columns)
                            for p in sorted((root / "data").rglob("*.parquet")))


def manifest(root):
    return json.loads((root / "pano" / "manifest.json").read_text())


def one_line_error(capsys, args, *needles, main=None):
    """``pano-dataset ARGS`` (or the CLI ``main`` given) exits 2 with one line on stderr, no
    traceback, holding every needle."""
    if main is None:
        from pano_dataset.cli import main

    assert main(args) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "Traceback" not in err[0], err
    for needle in needles:
        assert needle in err[0], err[0]
