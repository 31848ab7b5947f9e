import json
import subprocess
import sys

import pytest

from pano_dataset.cli import main


def run(*args):
    return subprocess.run([sys.executable, "-m", "pano_dataset.cli", *args], capture_output=True,
                          text=True)


def test_envs_lists_the_builtins(capsys):
    assert main(["envs"]) == 0
    out = capsys.readouterr().out
    for name in ("house2", "house1", "house17", "area2", "area1"):
        assert name in out
    assert "stand-ins" in out


def test_cli_start_up_imports_neither_torch_nor_lerobot():
    code = ("import sys; from pano_dataset.cli import main; main(['envs']); "
            "print(any(m.split('.')[0] in ('torch', 'lerobot') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False"


@pytest.mark.parametrize("args,message", [
    (["show", "--env", "house3"], "unknown env 'house3'; known envs: house2, house1"),
    (["show", "--env", "house2", "--resolution", "2"], "resolution must be an integer"),
    (["show", "--env", "house2", "--renderer", "vulkan"], "unknown renderer"),
    (["show", "--env", "house2", "--out", "map.jpg"], "--out must name a .png file"),
])
def test_bad_input_is_one_line_exit_2(args, message):
    result = run(*args)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and message in lines[0]


def test_bad_robot_file_is_one_line_exit_2(tmp_path):
    robot = tmp_path / "robot.json"
    robot.write_text(json.dumps({"base_diameter": 0}))
    result = run("show", "--env", "house2", "--robot", str(robot))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "base_diameter must be a positive number" in result.stderr


def test_show_writes_a_png(tmp_path):
    out = tmp_path / "house2.png"
    assert main(["show", "--env", "house2", "--out", str(out), "--resolution", "64",
                 "--views", "4", "--renderer", "tiny"]) == 0
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_manifests_record_the_command_as_run(tiny_build):
    # conftest builds in-process, as the pipelines do: pytest's own argv must not leak in
    for root in tiny_build.values():
        command = json.loads((root / "pano" / "manifest.json").read_text())["command"]
        assert command == "pano-dataset build --env house2 --preset tiny --workers 2"
        assert command in (root / "README.md").read_text()


def test_info_describes_a_root_and_a_folder_of_roots(tiny_build, capsys):
    traj = tiny_build["trajectories"]
    assert main(["info", str(traj.parent), "--json"]) == 0
    rows = {r["kind"]: r for r in json.loads(capsys.readouterr().out)}
    assert set(rows) == set(tiny_build)
    manifest = json.loads((traj / "pano" / "manifest.json").read_text())
    t = rows["trajectories"]
    assert (t["episodes"], t["frames"]) == (8, manifest["counts"]["frames"])
    assert t["splits"] == json.loads((traj / "meta" / "info.json").read_text())["splits"]
    assert t["resolution"] == 32 and t["dataset_version"] == manifest["dataset_version"]
    assert t["config_sha256"] == manifest["config_sha256"] and t["config"]["episodes"] == 8
    assert t["size_bytes"] == sum(p.stat().st_size for p in traj.rglob("*") if p.is_file())
    assert t["raw_logs"] == 8 and rows["panoramas"]["episodes"] == 4
    a, p = rows["autoencoder"], rows["goal_pairs"]
    assert (a["episodes"], a["frames"], a["config"]["views"]) == (2, 200, 200)
    assert a["splits"] == {"train": "0:1", "test": "1:2"}
    assert p["frames"] == 2 * 16 and p["config"]["pairs"] == 16
    assert main(["info", str(traj)]) == 0
    out = capsys.readouterr().out
    assert f"| house2-trajectories | trajectories | {t['dataset_version']} | 8 |" in out


def test_info_on_something_else_is_a_one_line_error(tmp_path):
    for path in (tmp_path / "missing", tmp_path):
        r = run("info", str(path))
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert str(path) in r.stderr


def test_show_path_draws_the_built_datasets(tiny_build, tmp_path, capsys):
    out = tmp_path / "pictures"
    assert main(["show", str(tiny_build["trajectories"].parent), "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["house2-autoencoder.png", "house2-map.png", "house2-pairs.png",
                     "house2-panoramas.png", "house2-statistics.png", "house2-summary.md"]
    for p in out.glob("*.png"):
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, p.name
    summary = (out / "house2-summary.md").read_text()
    assert "| house2-goal_pairs | goal_pairs |" in summary and "rejected candidates" in summary
    assert f"wrote {out / 'house2-map.png'}" in capsys.readouterr().out


def test_show_needs_a_path_or_an_env(tmp_path):
    for args in ((), ("--env", "house2", str(tmp_path)), (str(tmp_path / "missing"),)):
        r = run("show", *args)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert len([ln for ln in r.stderr.splitlines() if ln.strip()]) == 1


def test_a_staging_folder_is_not_a_root(tiny_build, tmp_path, capsys):
    import shutil

    shutil.copytree(tiny_build["panoramas"], tmp_path / "house2-panoramas")
    shutil.copytree(tiny_build["autoencoder"], tmp_path / ".house2-autoencoder.partial")
    assert main(["info", str(tmp_path), "--json"]) == 0
    assert [r["kind"] for r in json.loads(capsys.readouterr().out)] == ["panoramas"]
