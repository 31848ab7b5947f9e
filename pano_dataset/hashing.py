"""Every hash pano takes: of a file's bytes, of a JSON value, of a set of source files, and of
a table's values (what content hashes are made of, independent of how the bytes are laid out).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np


def file_sha256(path: Path) -> str:
    """The sha256 of a file's bytes, read 1 MiB at a time."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def json_sha256(value) -> str:
    """The sha256 of a JSON value in canonical form (sorted keys, no spaces)."""
    text = json.dumps(value, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def files_sha256(files: list[Path], base: Path) -> tuple[str, dict[str, str]]:
    """One hash over ``files`` (each by its path relative to ``base``) and each one's hash."""
    each = {f.relative_to(base).as_posix() if f.is_relative_to(base) else str(f): file_sha256(f)
            for f in files}
    return hashlib.sha256(json.dumps(each, sort_keys=True).encode()).hexdigest(), each


def _hash_array(h, arr) -> None:
    """Feed a pyarrow array's values (not its buffers' layout) into a hash."""
    import pyarrow as pa

    if isinstance(arr.type, pa.ExtensionType):  # e.g. datasets' Array3D: hash its storage
        arr = arr.storage
    t = arr.type
    if pa.types.is_struct(t):
        for k in range(t.num_fields):
            h.update(t.field(k).name.encode())
            _hash_array(h, arr.field(k))
    elif pa.types.is_list(t) or pa.types.is_large_list(t) or pa.types.is_fixed_size_list(t):
        lengths = np.asarray(arr.value_lengths().to_numpy(zero_copy_only=False), np.int64)
        if len(lengths) and (lengths == lengths[0]).all():  # e.g. an image's rows: n x W
            h.update(np.array([-1, len(lengths), lengths[0]], np.int64).tobytes())
        else:
            h.update(lengths.tobytes())
        _hash_array(h, arr.flatten())
    elif pa.types.is_integer(t) or pa.types.is_floating(t) or pa.types.is_boolean(t):
        h.update(str(t).encode())
        h.update(np.ascontiguousarray(arr.to_numpy(zero_copy_only=False)))
    else:  # strings, binaries and anything else: by value
        for v in arr.to_pylist():
            b = b"\0" if v is None else (v if isinstance(v, bytes) else repr(v).encode())
            h.update(len(b).to_bytes(8, "little"))
            h.update(b)


def hash_table(h, table) -> None:
    """Feed a pyarrow table's values into a hash, column by column in name order."""
    for name in sorted(table.column_names):
        h.update(name.encode())
        _hash_array(h, table.column(name).combine_chunks())


def parquet_values_sha256(path: Path) -> str:
    """Hash of a parquet file's values, row group by row group (one episode each in pano's and
    lerobot's data files, so memory stays small)."""
    import pyarrow.parquet as pq

    h = hashlib.sha256()
    pf = pq.ParquetFile(path)
    for k in range(pf.num_row_groups):
        hash_table(h, pf.read_row_group(k))
    return h.hexdigest()
