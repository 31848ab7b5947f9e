"""Test defaults: offline, a private cache, and small shared scenes."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
# lerobot reads its dataset home at import time: point it (and the Hugging Face caches) at a
# private folder before anything imports lerobot
_home = tempfile.mkdtemp(prefix="pano-tests-")
atexit.register(shutil.rmtree, _home, ignore_errors=True)
os.environ["HF_LEROBOT_HOME"] = os.path.join(_home, "lerobot")
os.environ["HF_DATASETS_CACHE"] = os.path.join(_home, "datasets-cache")

import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="session")
def _cache(tmp_path_factory):
    os.environ["PANO_CACHE_DIR"] = str(tmp_path_factory.mktemp("pano-cache"))
    os.environ.pop("PANO_RENDERER", None)


@pytest.fixture(scope="session")
def house2():
    from pano_dataset.scenes import load_scene

    return load_scene("house2")


@pytest.fixture(scope="session")
def house2_map(house2):
    from pano_dataset.sim.navmap import NavMap

    return NavMap.from_scene(house2)


@pytest.fixture(scope="session")
def house2_sim(house2):
    from pano_dataset.sim.simulator import Simulator

    sim = Simulator(house2, resolution=64, renderer="tiny")
    yield sim
    sim.close()


@pytest.fixture(scope="session")
def tiny_build():
    """A tiny house2 build (every kind) at $HF_LEROBOT_HOME/pano/."""
    from pathlib import Path

    from pano_dataset.build.kinds import KINDS
    from pano_dataset.cli import main

    assert main(["build", "--env", "house2", "--preset", "tiny", "--workers", "2"]) == 0
    home = Path(os.environ["HF_LEROBOT_HOME"]) / "pano"
    return {kind: home / f"house2-{kind}" for kind in KINDS}


@pytest.fixture(scope="session")
def resumable_reference(tmp_path_factory):
    """``helpers.RESUMABLE_BUILD`` on the process pool, never interrupted: its output
    folder."""
    from helpers import RESUMABLE_BUILD

    from pano_dataset.cli import main

    out = tmp_path_factory.mktemp("reference")
    assert main([*RESUMABLE_BUILD, "--out", str(out), "--workers", "2"]) == 0
    return out


@pytest.fixture(scope="session")
def tiny_models(tiny_build, tmp_path_factory):
    """The three models trained (tiny preset) on the tiny house2 build: (data, models root)."""
    from pano_policy.cli import main

    data = tiny_build["panoramas"].parent
    out = tmp_path_factory.mktemp("models")
    assert main(["train", "--env", "house2", "--preset", "tiny", "--data", str(data), "--out",
                 str(out), "--no-progress", "--device", "cpu", "--model", "all"]) == 0
    return data, out


@pytest.fixture(scope="session")
def world(tiny_build):
    """An evaluation world on the tiny house2 build (32² frames)."""
    from pano_policy.evaluation.world import world_from_dataset

    return world_from_dataset(tiny_build["panoramas"].parent, "house2", "tiny")
