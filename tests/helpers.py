"""Reading a built root in tests: its manifest, pano's episode table and its data columns."""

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
