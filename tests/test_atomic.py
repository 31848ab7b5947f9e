"""Whole-or-absent writes (pano_dataset.atomic): what every dataset, cache and model file goes
through."""

import os
from pathlib import Path

import pytest

from pano_dataset.atomic import atomic_write, atomic_write_text, is_partial, partial_path


def test_a_write_lands_whole_with_plain_permissions(tmp_path):
    path = tmp_path / "sub" / "meta.json"
    atomic_write_text(path, "{}")
    assert path.read_text() == "{}"
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    assert os.listdir(path.parent) == ["meta.json"]


def test_a_failed_write_leaves_nothing_and_keeps_the_old_file(tmp_path):
    path = tmp_path / "model.zip"
    path.write_text("old")

    def half(tmp: str) -> None:
        Path(tmp).write_text("ha")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(path, half)
    assert path.read_text() == "old"
    assert os.listdir(tmp_path) == ["model.zip"]


def test_partial_names():
    assert partial_path(Path("a/epoch-3")) == Path("a/epoch-3.partial")
    assert is_partial(partial_path(Path("x.parquet"))) and not is_partial(Path("x.parquet"))
