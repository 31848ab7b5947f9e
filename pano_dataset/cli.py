"""``pano-dataset``: list, inspect and (in later commands) build navigation datasets.

Only argparse is imported at start-up; each command imports what it needs, so ``--help`` and
input errors answer at once. User mistakes raise ``PanoError``: one line, exit code 2.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path

from .errors import PanoError


def _robot(path: str | None):
    from .sim.robot import RobotConfig

    return RobotConfig.from_file(path) if path else RobotConfig()


def _import_options(args: argparse.Namespace):
    """The import options given on the command line (None where none was)."""
    from .scenes import ImportOptions
    from .scenes.sources import parse_floor

    floor, floor_range = parse_floor(args.floor)
    given = {"up_axis": args.up_axis, "scale": args.scale, "floor": floor,
             "floor_range": floor_range, "wall_height": args.wall_height}
    given = {k: v for k, v in given.items() if v is not None}
    return ImportOptions(**given) if given else None


def _open_env(args: argparse.Namespace):
    """The scene of ``--env``, its dataset name and the import options given."""
    from .scenes import env_name, open_env
    from .scenes.sources import is_path

    options = _import_options(args)
    if args.name is not None and not is_path(args.env):
        raise PanoError(f"--name applies to imported files only, not to the built-in "
                        f"{args.env!r}")
    name = env_name(args.env, args.name)
    return open_env(args.env, options, name), name, options


def cmd_envs(args: argparse.Namespace) -> int:
    from .scenes import BUILTIN, load_scene

    print(f"{'env':<9} {'area m²':>8} {'rooms':>5} {'corridors':>9} {'doors':>5} "
          f"{'size m':>11}  scene sha256")
    for name in BUILTIN:
        s = load_scene(name)
        x0, y0, x1, y1 = s.bounds
        corridors = len(s.rooms) - s.room_count
        print(f"{name:<9} {s.floor_area:>8.1f} {s.room_count:>5} {corridors:>9} "
              f"{len(s.doors):>5} {x1 - x0:>5.1f}x{y1 - y0:<5.1f}  {s.sha256[:16]}")
    print("\nProcedural stand-ins for the paper's scans (same floor area and room count), "
          "not the real Matterport3D / Stanford2D3DS scenes.")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    if (args.path is None) == (args.env is None):
        raise PanoError("show needs either a dataset PATH or --env NAME (not both)")
    if args.path is not None:
        return _show_dataset(Path(args.path), args.out)
    from .sim.simulator import check_resolution, resolve_renderer

    robot = _robot(args.robot)
    out = Path(args.out) if args.out else None
    if out is not None and out.suffix.lower() != ".png":
        raise PanoError(f"--out must name a .png file, got {out}")
    scene, name, _ = _open_env(args)
    check_resolution(args.resolution)
    resolve_renderer(args.renderer)
    if args.views < 1:
        raise PanoError(f"--views must be at least 1, got {args.views}")
    from .read.show_env import describe, show_env

    for line in describe(scene):
        print(line)
    out = out or Path(f"{name}.png")
    show_env(scene, out, robot, resolution=args.resolution, views=args.views, seed=args.seed,
             renderer=args.renderer)
    print(f"wrote {out}")
    return 0


def _show_dataset(path: Path, out: str | None) -> int:
    from .read.show import show_dataset

    if out and Path(out).suffix.lower() == ".png":
        raise PanoError(f"--out must name a folder for a dataset PATH, got {out}")
    for written in show_dataset(path, Path(out) if out else None):
        print(f"wrote {written}")
    return 0


def cmd_build(args: argparse.Namespace) -> int:
    import time

    from .build.config import BuildConfig, default_workers, preset_values
    from .build.run import build, summary_lines
    from .sim.simulator import resolve_renderer

    scene, name, options = _open_env(args)
    values = preset_values(args.preset, name)
    for key in ("goals", "episodes", "views", "pairs", "resolution"):
        if getattr(args, key) is not None:
            values[key] = getattr(args, key)
    if args.executor == "ray" and args.workers is not None:
        raise PanoError("--workers applies to --executor pool; on Ray the cluster's CPUs (over "
                        "--cpus-per-task) decide how many jobs run at once")
    if args.license is not None and scene.source is None:
        raise PanoError(f"--license applies to imported files only, not to the built-in "
                        f"{args.env!r}")
    config = BuildConfig(
        env=name, scene_sha256=scene.sha256, kind=args.kind, seed=args.seed,
        renderer=resolve_renderer(args.renderer), robot=_robot(args.robot), raw=not args.no_raw,
        out=Path(args.out) if args.out else None, repo_prefix=args.repo_prefix,
        workers=default_workers() if args.workers is None else args.workers,
        executor=args.executor, ray_address=args.ray_address,
        cpus_per_task=1.0 if args.cpus_per_task is None else args.cpus_per_task,
        overwrite=args.overwrite,
        command=args.command_line,
        source=scene.source["path"] if scene.source else None, import_options=options,
        license=args.license, **values)
    t0 = time.time()
    results = build(config, dry_run=args.dry_run)
    if not args.dry_run:
        for line in summary_lines(config, results, time.time() - t0):
            print(line)
    return 0


def cmd_convert(args: argparse.Namespace) -> int:
    from .build.config import REPO_PREFIX
    from .read.convert import convert

    if not REPO_PREFIX.match(args.repo_prefix):
        raise PanoError(f"invalid repo prefix {args.repo_prefix!r}")
    convert(Path(args.raw_dir), Path(args.out), args.repo_prefix, args.name)
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    import json

    from .read.info import describe, find_roots, table

    rows = [describe(root) for root in find_roots(Path(args.path))]
    print(json.dumps(rows, indent=2) if args.json else table(rows))
    return 0


def cmd_verify(args: argparse.Namespace) -> int:
    import time

    from .read.info import find_roots
    from .read.verify import verify_root

    failed = 0
    for root in find_roots(Path(args.path)):
        t0 = time.time()
        problems = verify_root(root)
        for line in problems:
            print(f"  {line}")
        status = f"{len(problems)} problem(s)" if problems else "ok"
        print(f"{root}: {status} ({time.time() - t0:.1f} s)")
        failed += bool(problems)
    return 1 if failed else 0


def cmd_release(args: argparse.Namespace) -> int:
    from .read.release import release
    from .sizes import human_size

    releases = release(Path(args.path), Path(args.to))
    for r in releases:
        head = f"{r.manifest['repo_id']} {r.manifest['dataset_version']}"
        content = r.manifest["content_sha256"][:12]
        if r.already:
            print(f"{head}: already released at {r.dest} (content sha256 {content})")
        else:
            print(f"{head}: released to {r.dest}: {len(r.sizes):,} files, "
                  f"{human_size(r.size)}, content sha256 {content}, SHA256SUMS and "
                  f"RELEASE.json ({r.seconds:.1f} s)")
        if r.missing_reference:
            print(f"  its goal.index points into {r.missing_reference}, not released in "
                  f"{args.to}: release it there too (verify looks for it beside this one)")
    codebase = ", ".join(sorted({r.codebase_version for r in releases}))
    tags = ", ".join(sorted({r.tag for r in releases}))
    print(f"to push: run the \"push\" steps of each RELEASE.json from {args.to}; they upload "
          f"the folder and tag it {codebase} (the revision LeRobotDataset loads) and {tags} "
          "(docs/releasing.md)")
    return 0


def _env_arguments(p: argparse.ArgumentParser, required: bool) -> None:
    p.add_argument("--env", required=required, help="built-in environment name (see `envs`), or "
                   "a mesh scan (.obj, .glb, .gltf, .ply) or ROS map (.yaml) to import")
    p.add_argument("--name", help="dataset name of an imported file (default: its stem)")
    g = p.add_argument_group("import options (mesh scans and ROS maps)")
    g.add_argument("--up-axis", choices=["z", "y"], help="the mesh's up axis (default z; y for "
                   "Habitat / Matterport GLB)")
    g.add_argument("--scale", type=float, help="metres per mesh unit (default 1)")
    g.add_argument("--floor", help="storey of a multi-storey mesh: N (0 = lowest, the default; "
                   "`show` lists them) or LO:HI, the height range of its floor in metres")
    g.add_argument("--wall-height", type=float, help="height of a ROS map's walls in metres "
                   "(default 2.5)")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="pano-dataset",
        description="Build imitation-learning datasets for panoramic target-driven navigation.")
    parser.add_argument("--version", action="version", version=f"pano-dataset {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error "
                        "caught in reading a file (the same as PANO_DEBUG=1)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("envs", help="list the built-in environments")
    p.set_defaults(func=cmd_envs)

    p = sub.add_parser("show", help="pictures of built datasets (PATH) or of an environment "
                       "(--env)", description="With PATH (a dataset root or a folder of roots): "
                       "PNGs of the data - trajectories on the map with train and test goals, "
                       "panorama strips, labelled goal pairs, autoencoder views, rejection "
                       "statistics - and a Markdown summary, into --out DIR (default "
                       "<env>-show/). With --env (a built-in, a mesh scan or a ROS map): one PNG "
                       "of the environment - map, rooms, doors and sample views - to check an "
                       "import before building.")
    p.add_argument("path", metavar="PATH", nargs="?", help="a dataset root or folder of roots")
    _env_arguments(p, required=False)
    p.add_argument("--out", help="with PATH: the folder to write (default: <env>-show/); "
                   "with --env: the PNG file (default: NAME.png)")
    p.add_argument("--resolution", type=int, default=128, help="view size in pixels (square)")
    p.add_argument("--views", type=int, default=8, help="number of sample views")
    p.add_argument("--seed", type=int, default=0, help="seed of the sample view poses")
    p.add_argument("--robot", help="robot config file (JSON/YAML with RobotConfig fields)")
    p.add_argument("--renderer", default="auto", help="auto | tiny | egl")
    p.set_defaults(func=cmd_show)

    p = sub.add_parser("build", help="build an environment's datasets (LeRobot roots)",
                       description="Build LeRobot datasets for one environment: "
                       "<env>-panoramas (one 8-view episode per goal), <env>-trajectories "
                       "(expert episodes to those goals), <env>-autoencoder (random views) and "
                       "<env>-goal_pairs (views near or away from the goals).")
    _env_arguments(p, required=True)
    p.add_argument("--license", help="licence of an imported scan or map, recorded in the "
                   "manifest and the dataset card beside its path and hash")
    p.add_argument("--kind", default="all",
                   help="what to build: all (the default) or one dataset kind, with the kinds "
                   "it refers to (docs/dataset-format.md lists them)")
    p.add_argument("--preset", default="default",
                   help="counts and resolution: tiny (tests), default (a 2-core machine), "
                   "paper (the paper's counts)")
    p.add_argument("--goals", type=int, help="goal locations (80/20 train/test split by goal)")
    p.add_argument("--episodes", type=int, help="expert trajectories, shared among the goals")
    p.add_argument("--views", type=int, help="autoencoder views (episodes of 100 views, 90/10 "
                   "train/test)")
    p.add_argument("--pairs", type=int, help="goal-checker pairs per class (N positives and N "
                   "negatives, shared among the goals)")
    p.add_argument("--resolution", type=int, help="image size in pixels (square)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random choice")
    p.add_argument("--out", help="write the roots to OUT/<env>-<kind>/ instead of "
                   "$HF_LEROBOT_HOME/<prefix>/<env>-<kind>/")
    p.add_argument("--repo-prefix", default="pano", help="namespace of the repo ids")
    p.add_argument("--workers", type=int, help="worker processes (default: all cores)")
    p.add_argument("--executor", default="pool",
                   help="where the shard jobs run: pool (processes on this machine, the "
                   "default) or ray (a Ray cluster; pip install 'pano[ray]'; "
                   "docs/scale-out.md)")
    p.add_argument("--ray-address", help="with --executor ray: auto (the cluster `ray start` "
                   "made here) or HOST:PORT of its head; default: start a local Ray")
    p.add_argument("--cpus-per-task", type=float,
                   help="with --executor ray: CPUs each shard job reserves (default 1)")
    p.add_argument("--robot", help="robot config file (JSON/YAML with RobotConfig fields)")
    p.add_argument("--renderer", default="auto", help="auto | tiny | egl")
    p.add_argument("--no-raw", action="store_true",
                   help="skip the MCAP raw logs (raw/ in each root); only the LeRobot data")
    p.add_argument("--overwrite", action="store_true",
                   help="replace roots that hold data of another config")
    p.add_argument("--dry-run", action="store_true",
                   help="print the estimated frames and disk size, build nothing")
    p.set_defaults(func=cmd_build)

    p = sub.add_parser("info", help="what built datasets hold: kinds, counts, splits, size",
                       description="Describe a dataset root, or every root in a folder: kind, "
                       "version, episodes, train/test split, frames, resolution, raw logs, size "
                       "and config hash (a Markdown table, or --json with the full config).")
    p.add_argument("path", metavar="PATH", help="a dataset root, or a folder of roots")
    p.add_argument("--json", action="store_true", help="print JSON (one object per root)")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("verify", help="check built datasets against their manifests",
                       description="Check a dataset root, or every root in a folder: every "
                       "file against the manifest's sha256, LeRobot's metadata against the data "
                       "(counts, index continuity, episode bounds, splits), every MCAP raw log "
                       "with CRC validation, goal references into the panoramas root, and in a "
                       "release its SHA256SUMS and RELEASE.json. Exit 0 only when all holds, 1 "
                       "when a problem is found.")
    p.add_argument("path", metavar="PATH", help="a dataset root, or a folder of roots")
    p.set_defaults(func=cmd_verify)

    p = sub.add_parser("release", help="a versioned copy of finished roots, with checksums, "
                       "ready to push", description="Verify a dataset root, or every root in a "
                       "folder, and copy each to DIR/<name>-v<dataset version>/: the manifest's "
                       "files and the manifest, each checked after copying, plus SHA256SUMS "
                       "(`sha256sum -c SHA256SUMS` checks the copy without pano) and "
                       "RELEASE.json (repo id, version, the tags to push, content hash, files, "
                       "bytes, and the huggingface_hub steps that push it). A root with "
                       "problems is refused before anything is written; so is a destination "
                       "that holds another release (one of the same content is 'already "
                       "released'). The copy is staged in a hidden folder and renamed when "
                       "complete. Nothing is uploaded: docs/releasing.md.")
    p.add_argument("path", metavar="ROOT", help="a dataset root, or a folder of roots")
    p.add_argument("--to", required=True, metavar="DIR", help="write DIR/<name>-v<version>/")
    p.set_defaults(func=cmd_release)

    p = sub.add_parser("convert", help="rebuild a trajectories dataset from MCAP raw logs",
                       description="Rebuild <env>-trajectories from a folder of MCAP raw logs "
                       "(one file per episode, the topics of docs/raw-logs.md).")
    p.add_argument("raw_dir", metavar="RAW_DIR", help="folder of .mcap files")
    p.add_argument("--out", required=True, help="write OUT/<env>-trajectories/")
    p.add_argument("--name", help="dataset name (default: the env recorded in the logs)")
    p.add_argument("--repo-prefix", default="pano", help="namespace of the repo id")
    p.set_defaults(func=cmd_convert)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)
    # what manifests and cards record: the command as run, from a shell or a pipeline
    args.command_line = shlex.join(["pano-dataset", *argv])
    if args.debug:
        os.environ["PANO_DEBUG"] = "1"  # inherited by the build's workers
    try:
        return args.func(args)
    except PanoError as exc:
        print(f"pano-dataset: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `pano-dataset info DIR --json | head`
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print("pano-dataset: interrupted (a build keeps its finished shards: the same command "
              "resumes from them; a release leaves nothing finished-looking: run it again)",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
