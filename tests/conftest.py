"""Test defaults: offline, a private cache, and small shared scenes."""

from __future__ import annotations

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")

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
    from pano_dataset.navmap import NavMap

    return NavMap.from_scene(house2)


@pytest.fixture(scope="session")
def house2_sim(house2):
    from pano_dataset.simulator import Simulator

    sim = Simulator(house2, resolution=64, renderer="tiny")
    yield sim
    sim.close()
