"""Sharing by copy: copied roots load with the stock loader, verify, run their card's code,
and hold nothing that loading would execute."""

import re
import shutil

from helpers import manifest

from pano_dataset.cli import main

PLAIN_DATA = {".parquet", ".json", ".mcap", ".png", ".yaml", ".md"}


def test_copied_roots_load_verify_and_their_card_code_runs(tiny_build, tmp_path, monkeypatch):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dest = tmp_path / "another disk"
    for root in tiny_build.values():
        shutil.copytree(root, dest / root.name)
    for root in tiny_build.values():
        copy = dest / root.name
        ds, original = LeRobotDataset(f"pano/{root.name}", root=copy), LeRobotDataset(
            f"pano/{root.name}", root=root)
        assert ds.root == copy and ds.num_frames == manifest(copy)["counts"]["frames"]
        last = ds.num_frames - 1
        for key, value in ds[last].items():
            assert str(value) == str(original[last][key]), (root.name, key)
    assert main(["verify", str(dest)]) == 0
    monkeypatch.chdir(dest)  # the card's code names the root relative to its parent
    for root in tiny_build.values():
        card = (dest / root.name / "README.md").read_text()
        code = re.search(r"```python\n(.*?)```", card, re.S).group(1)
        scope: dict = {}
        exec(code, scope)  # noqa: S102 - the card's own example, as a user runs it
        assert scope["ds"].root.resolve() == (dest / root.name).resolve()
        if "goal_views" in scope:
            assert len(scope["goal_views"]) == 8
            assert all(int(v["goal.index"]) == int(scope["frame"]["goal.index"])
                       for v in scope["goal_views"])
    files = [p for p in dest.rglob("*") if p.is_file()]
    assert {p.suffix for p in files} <= PLAIN_DATA  # no pickle, no code
    assert not any(p.read_bytes()[:1] == b"\x80" for p in files)  # a pickle's first byte


def test_card_says_what_built_the_root(tiny_build):
    for kind, root in tiny_build.items():
        card, m = (root / "README.md").read_text(), manifest(root)
        assert card.startswith("---\nlicense: apache-2.0\n")
        for text in (m["repo_id"], m["scene_sha256"], m["dataset_version"], m["command"],
                     m["config_sha256"], f"{m['counts']['frames']:,}"):
            assert text in card, (kind, text)
        assert "README.md" in m["files"]  # the card is hashed like every other file
