"""A kind's staging folder and the lock on its root.

A kind is written into ``.<env>-<kind>.partial`` beside its root and renamed to the root only
when complete, so a root exists only when finished. The staging folder outlives an interrupted
build: the next run of the same config keeps its finished shards (``shards.finished_shards``) and
removes everything else, then goes on; a run with another config starts it afresh. A release
(``read/release.py``) writes its copy through the same staging folder and lock beside the
release folder.

Two builds into the same root at once would interleave writes: each build holds an exclusive
POSIX lock (``lockf``) on ``.<env>-<kind>.lock`` beside the root for as long as it runs. The
kernel releases it when the process ends, however it ends, so a crash never leaves a stale
lock (a file may be left, harmless: the next build locks and removes it); unlike ``flock``
it is not inherited by the forked workers, which could outlive a killed build by a moment.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
from pathlib import Path

from ..errors import PanoError
from .shards import PLANS, RECORDS, finished_shards

BUILD = "pano/build.json"  # in a staging folder: the config it is being built for
BOOKKEEPING = (BUILD, f"{RECORDS}/", f"{PLANS}/")  # removed by finish(), never in a root


def staging_dir(root: Path) -> Path:
    return root.parent / f".{root.name}.partial"


def lock_path(root: Path) -> Path:
    return root.parent / f".{root.name}.lock"


def _lock(root: Path, what: str):
    """The open, exclusively locked lock file of ``root``, or a ``PanoError`` naming the ``what``
    (a build, a release) that holds it."""
    path = lock_path(root)
    while True:
        f = open(path, "a+")  # noqa: SIM115 - the caller closes it
        try:
            fcntl.lockf(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            holder = f.read().strip() or "another process"
            f.close()
            raise PanoError(f"another {what} is writing {root} ({holder}); wait for it to "
                            "finish or stop it, then run this again") from None
        try:
            same = os.stat(path).st_ino == os.fstat(f.fileno()).st_ino
        except FileNotFoundError:
            same = False
        if same:  # not a file its last holder unlinked on the way out
            f.seek(0)
            f.truncate()
            f.write(f"pid {os.getpid()}")
            f.flush()
            return f
        f.close()


@contextlib.contextmanager
def locked(roots: list[Path], what: str = "build"):
    """Hold the lock of every root for the duration; refuse at once if another build (or
    release: ``what``) has one.
    The lock files are removed on the way out (while still locked, so no one can take a lock
    on a file that is about to disappear)."""
    files = []
    try:
        for root in roots:
            root.parent.mkdir(parents=True, exist_ok=True)
            files.append((lock_path(root), _lock(root, what)))
        yield
    finally:
        for path, f in files:
            path.unlink(missing_ok=True)
            f.close()


def open_staging(root: Path, config_sha256: str) -> tuple[Path, dict[int, dict]]:
    """The staging folder of ``root`` ready for this config, and the summaries of the shards
    already finished there (empty unless an interrupted build of the same config left some).
    Files no finished shard lists are removed: they are what the interruption cut short."""
    staging = staging_dir(root)
    build_file = staging / BUILD
    records: dict[int, dict] = {}
    try:
        same = json.loads(build_file.read_text()).get("config_sha256") == config_sha256
    except (OSError, json.JSONDecodeError):
        same = False
    if same:
        records = finished_shards(staging)
        keep = {BUILD} | {rel for r in records.values() for rel in r["files"]}
        keep |= {f"{RECORDS}/{n:05d}.json" for n in records}
        for path in sorted(staging.rglob("*"), reverse=True):
            rel = path.relative_to(staging).as_posix()
            if path.is_file() and rel not in keep:
                path.unlink()
            elif path.is_dir() and not any(path.iterdir()):
                path.rmdir()
    else:
        if staging.exists():
            shutil.rmtree(staging)
        (staging / "pano").mkdir(parents=True)
        build_file.write_text(json.dumps({"config_sha256": config_sha256}))
    return staging, records


def finish(staging: Path, root: Path) -> None:
    """Drop the build's bookkeeping and make the staging folder the root. An old root
    (``--overwrite``) is first renamed out of the way and deleted only after, so that an
    interruption never leaves a half-deleted root that still looks finished."""
    for folder in (RECORDS, PLANS):
        shutil.rmtree(staging / folder, ignore_errors=True)
    (staging / BUILD).unlink(missing_ok=True)  # last: until then the staging folder resumes
    replaced = root.parent / f".{root.name}.replaced"
    if replaced.exists():
        shutil.rmtree(replaced)
    if root.exists():
        root.rename(replaced)
    staging.rename(root)
    shutil.rmtree(replaced, ignore_errors=True)
