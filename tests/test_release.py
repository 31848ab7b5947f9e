"""pano-dataset release: a versioned copy that loads with the stock loader, verifies and
matches its SHA256SUMS; bad roots and other releases are refused before anything is written;
an interrupted release leaves nothing that looks finished. Pushing is not tested (offline)."""

import hashlib
import json
import os
import shutil
import subprocess
import sys

import pytest
import torch
from helpers import manifest, one_line_error

from pano_dataset.cli import main

RELEASE_FILES = {"RELEASE.json", "SHA256SUMS"}


def _files(folder):
    return {p.relative_to(folder).as_posix(): p for p in sorted(folder.rglob("*")) if p.is_file()}


def _snapshot(folder):
    """Every file below ``folder`` (hidden ones included) with its bytes."""
    return {rel: p.read_bytes() for rel, p in _files(folder).items()}


def _dest(out, root):
    return out / f"{root.name}-v{manifest(root)['dataset_version']}"


def _copy(tiny_build, folder):
    """The tiny build's roots, copied into ``folder``."""
    for root in tiny_build.values():
        shutil.copytree(root, folder / root.name)
    return folder


@pytest.fixture(scope="module")
def released(tiny_build, tmp_path_factory):
    """The whole tiny build released once, with the command's output."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("released")
    home = next(iter(tiny_build.values())).parent
    before = _snapshot(home)
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert main(["release", str(home), "--to", str(out)]) == 0
    assert _snapshot(home) == before  # the source is only read
    return out, text.getvalue()


def test_a_release_loads_like_the_original(tiny_build, released):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    out, _ = released
    for root in tiny_build.values():
        repo_id = manifest(root)["repo_id"]
        copy, original = (LeRobotDataset(repo_id, root=_dest(out, root)),
                          LeRobotDataset(repo_id, root=root))
        assert copy.root == _dest(out, root)
        assert (copy.num_frames, copy.num_episodes) == (original.num_frames,
                                                        original.num_episodes)
        assert copy.num_frames == manifest(root)["counts"]["frames"]
        for k in (0, copy.num_frames // 2, copy.num_frames - 1):
            a, b = copy[k], original[k]
            assert a.keys() == b.keys()
            for key in a:
                if isinstance(a[key], torch.Tensor):
                    assert a[key].dtype == b[key].dtype and torch.equal(a[key], b[key]), key
                else:
                    assert a[key] == b[key], key


def test_a_release_holds_the_dataset_its_checksums_and_record(tiny_build, released):
    out, text = released
    assert sorted(p.name for p in out.iterdir()) == sorted(
        _dest(out, root).name for root in tiny_build.values())  # no staging folder or lock left
    for root in tiny_build.values():
        m, dest = manifest(root), _dest(out, root)
        assert dest.name == f"house2-{m['kind']}-v{m['dataset_version']}"
        files = _files(dest)
        assert set(files) == {*m["files"], "pano/manifest.json", *RELEASE_FILES}
        lines = (dest / "SHA256SUMS").read_text().splitlines()
        sums = {line[66:]: line[:64] for line in lines}
        assert all(line[64:66] == "  " for line in lines)
        assert set(sums) == set(files) - {"SHA256SUMS"}  # every file of the copy but itself
        for rel, path in files.items():
            if rel != "SHA256SUMS":
                assert hashlib.sha256(path.read_bytes()).hexdigest() == sums[rel], rel
        record = json.loads((dest / "RELEASE.json").read_text())
        info = json.loads((dest / "meta" / "info.json").read_text())
        dataset = {rel: p for rel, p in files.items() if rel not in RELEASE_FILES}
        assert record["repo_id"] == m["repo_id"] and record["kind"] == m["kind"]
        assert record["dataset_version"] == m["dataset_version"]
        assert record["tag"] == f"pano-v{m['dataset_version']}"
        assert record["codebase_version"] == info["codebase_version"] == "v3.0"
        assert record["content_sha256"] == m["content_sha256"]
        assert record["files"] == len(dataset)
        assert record["bytes"] == sum(p.stat().st_size for p in dataset.values())
        push = "\n".join(record["push"])
        for needle in (f'folder_path="{dest.name}"', 'tag="v3.0", revision=commit.oid',
                       f'tag="pano-v{m["dataset_version"]}", revision=commit.oid'):
            assert needle in push
        compile(push, "push", "exec")  # the recipe is valid Python (not run: offline)
        assert "date" not in record and str(out) not in (dest / "RELEASE.json").read_text()
        assert f"{m['repo_id']} {m['dataset_version']}: released to {dest}" in text
    assert "to push:" in text and "v3.0" in text


def test_a_release_verifies_and_its_checksums_pass_sha256sum(tiny_build, released, capsys):
    out, _ = released
    assert main(["verify", str(out)]) == 0  # goal references resolve to the released panoramas
    assert capsys.readouterr().out.count(": ok") == len(tiny_build)
    if shutil.which("sha256sum"):
        for dest in out.iterdir():
            r = subprocess.run(["sha256sum", "--quiet", "-c", "SHA256SUMS"], cwd=dest,
                               capture_output=True, text=True)
            assert r.returncode == 0, r.stdout + r.stderr


def test_the_same_release_again_is_already_released_and_reproducible(tiny_build, released,
                                                                      tmp_path, capsys):
    out, _ = released
    before = _snapshot(out)
    assert main(["release", str(next(iter(tiny_build.values())).parent), "--to", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.count("already released") == len(tiny_build) and "released to" not in text
    assert _snapshot(out) == before
    dest = _dest(out, tiny_build["panoramas"])
    assert main(["release", str(dest), "--to", str(out)]) == 0  # a release of the release
    assert "already released" in capsys.readouterr().out
    assert main(["release", str(tiny_build["panoramas"]), "--to", str(tmp_path)]) == 0
    for name in RELEASE_FILES:  # no date, no path: the same root gives the same bytes
        assert (tmp_path / dest.name / name).read_bytes() == (dest / name).read_bytes()


def test_a_release_of_trajectories_alone_says_its_panoramas_are_missing(tiny_build, tmp_path,
                                                                         capsys):
    root, panoramas = tiny_build["trajectories"], tiny_build["panoramas"]
    assert main(["release", str(root), "--to", str(tmp_path)]) == 0
    assert ("its goal.index points into pano/house2-panoramas, not released in "
            f"{tmp_path}") in capsys.readouterr().out
    assert main(["verify", str(tmp_path)]) == 1
    assert "the panoramas root this dataset's goal.index points into is missing" in \
        capsys.readouterr().out
    assert main(["release", str(panoramas), "--to", str(tmp_path)]) == 0
    assert main(["release", str(root), "--to", str(tmp_path)]) == 0
    assert "points into" not in capsys.readouterr().out
    assert main(["verify", str(tmp_path)]) == 0


def test_a_corrupted_root_is_refused_before_anything_is_written(tiny_build, tmp_path, capsys):
    built = _copy(tiny_build, tmp_path / "built")
    target = sorted((built / "house2-trajectories" / "data").rglob("*.parquet"))[0]
    data = bytearray(target.read_bytes())
    data[len(data) // 2] ^= 0xFF
    target.write_bytes(bytes(data))
    out = tmp_path / "out"
    one_line_error(capsys, ["release", str(built), "--to", str(out)],
                   f"{built / 'house2-trajectories'}: 1 problem(s), not released", str(target))
    assert not out.exists()  # not even the roots that verify


@pytest.mark.parametrize("case", ["other data", "not a release"])
def test_an_existing_different_destination_is_refused(tiny_build, tmp_path, capsys, case):
    root = tiny_build["panoramas"]
    out = tmp_path / "out"
    dest = _dest(out, root)
    if case == "other data":  # the same repo id and version, built with another seed
        assert main(["build", "--env", "house2", "--preset", "tiny", "--kind", "panoramas",
                     "--seed", "1", "--workers", "2", "--out", str(tmp_path / "seed1")]) == 0
        other = tmp_path / "seed1" / root.name
        assert manifest(other)["content_sha256"] != manifest(root)["content_sha256"]
        assert main(["release", str(other), "--to", str(out)]) == 0
    else:
        dest.mkdir(parents=True)
        (dest / "notes.txt").write_text("mine")
    capsys.readouterr()
    before = _snapshot(out)
    needle = "a release of other data" if case == "other data" else "no release"
    one_line_error(capsys, ["release", str(root), "--to", str(out)], f"{dest} exists", needle)
    assert _snapshot(out) == before


@pytest.mark.parametrize("how", ["interrupted", "killed"])
def test_an_interrupted_release_leaves_nothing_finished_and_the_next_succeeds(
        tiny_build, tmp_path, monkeypatch, capsys, how):
    import pano_dataset.read.release as release
    from pano_dataset.read.info import find_roots

    panoramas, root, out = tiny_build["panoramas"], tiny_build["trajectories"], tmp_path / "out"
    assert main(["release", str(panoramas), "--to", str(out)]) == 0  # what it refers to
    copied, copy2 = [], shutil.copy2

    def copy_then_stop(src, dst):
        if len(copied) == len(manifest(root)["files"]) // 2:
            raise KeyboardInterrupt
        copied.append(dst)
        return copy2(src, dst)

    monkeypatch.setattr(release.shutil, "copy2", copy_then_stop)
    if how == "killed":  # as a kill -9 would: no clean-up, the staging folder stays
        monkeypatch.setattr(release.shutil, "rmtree", lambda *a, **k: None)
    assert main(["release", str(root), "--to", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err and copied
    staging = out / f".{_dest(out, root).name}.partial"
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [_dest(out, panoramas).name] + ([staging.name] if how == "killed" else []))
    assert all(p.is_relative_to(staging) for p in copied)
    assert all(p.exists() for p in copied) == (how == "killed")
    assert find_roots(out) == [_dest(out, panoramas)]  # nothing else looks finished
    monkeypatch.undo()
    assert main(["release", str(root), "--to", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [_dest(out, panoramas).name,
                                                     _dest(out, root).name]
    assert main(["verify", str(out)]) == 0


def test_a_file_that_changes_while_copied_is_caught(tiny_build, tmp_path, monkeypatch, capsys):
    import pano_dataset.read.release as release

    root, out = tiny_build["autoencoder"], tmp_path / "out"
    copy2 = shutil.copy2

    def copy_and_damage(src, dst):
        copy2(src, dst)
        if str(dst).endswith(".parquet"):
            with open(dst, "r+b") as f:
                f.seek(os.path.getsize(dst) // 2)
                f.write(b"\0\0\0\0")

    monkeypatch.setattr(release.shutil, "copy2", copy_and_damage)
    one_line_error(capsys, ["release", str(root), "--to", str(out)],
                   "changed while it was released")
    assert list(out.iterdir()) == []


@pytest.mark.parametrize("case", ["data file", "record", "sums line", "no sums", "extra file"])
def test_verify_catches_a_changed_release(tiny_build, released, tmp_path, case):
    out, _ = released
    dest = tmp_path / _dest(out, tiny_build["panoramas"]).name
    shutil.copytree(_dest(out, tiny_build["panoramas"]), dest)
    if case == "data file":
        target = sorted((dest / "data").rglob("*.parquet"))[0]
        target.write_bytes(target.read_bytes()[:-8])
    elif case == "record":
        target = dest / "RELEASE.json"
        record = json.loads(target.read_text())
        record["dataset_version"] = "9.9.9"
        target.write_text(json.dumps(record))
    elif case == "sums line":
        target = dest / "SHA256SUMS"
        lines = target.read_text().splitlines()
        lines[2] = "0" * 64 + lines[2][64:]
        target.write_text("\n".join(lines) + "\n")
    elif case == "no sums":
        target = dest / "SHA256SUMS"
        target.unlink()
    else:
        target = dest / "meta" / "notes.txt"
        target.write_text("added after the release")
    r = subprocess.run([sys.executable, "-m", "pano_dataset.cli", "verify", str(dest)],
                       capture_output=True, text=True)
    assert r.returncode == 1 and str(target) in r.stdout, r.stdout


def test_release_refuses_bad_input_in_one_line(tiny_build, tmp_path, capsys):
    from pano_dataset.build.staging import locked

    root = tiny_build["panoramas"]
    one_line_error(capsys, ["release", str(tmp_path / "nothing"), "--to", str(tmp_path)],
                   "no such file or folder")
    one_line_error(capsys, ["release", str(root), "--to", str(root / "out")], "is inside")
    (tmp_path / "a file").write_text("")
    one_line_error(capsys, ["release", str(root), "--to", str(tmp_path / "a file")], "is a file")
    assert not (root / "out").exists()
    dest = _dest(tmp_path, root)
    with locked([dest], "release"):  # as a running release holds it (a lock is per process)
        r = subprocess.run([sys.executable, "-m", "pano_dataset.cli", "release", str(root),
                            "--to", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert f"another release is writing {dest} (pid {os.getpid()})" in r.stderr
    assert not dest.exists() and not list(tmp_path.glob(".*"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a file"]
