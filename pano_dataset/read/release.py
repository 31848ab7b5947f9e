"""``pano-dataset release ROOT --to DIR``: a versioned copy of each finished root, with its
checksums and what to push, in ``DIR/<name>-v<dataset version>/``.

Every root is verified, and every destination checked, before anything is written: a root
with problems, or a destination holding something other than the same release, is refused.
A copy holds the manifest's files and the manifest, nothing else (no staging folder, lock or
stray file), each hashed after it is copied and checked against the manifest, then
``RELEASE.json`` and ``SHA256SUMS``. It is written into a hidden staging folder beside the
destination, under the same lock a build takes, and renamed when complete, so an interrupted
release leaves nothing that looks finished (the next one removes what it left). Files are
copied, not hard-linked: a hard link would let a later edit of the build change the release.
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from ..build.estimate import check_disk
from ..build.staging import locked, staging_dir
from ..errors import PanoError
from ..format.manifest import MANIFEST, read_manifest
from ..format.release import (
    RELEASE,
    SHA256SUMS,
    read_record,
    referenced_root,
    release_name,
    release_record,
    release_tag,
    sums_text,
    write_record,
)
from ..hashing import file_sha256
from .info import find_roots
from .verify import verify_root


@dataclass
class Release:
    """One root's release: where it goes, what it copies, and whether it already was."""

    root: Path
    dest: Path
    manifest: dict
    sizes: dict[str, int]  # bytes of each file copied: the manifest's files and the manifest
    codebase_version: str  # LeRobot's (meta/info.json): the tag the stock loader looks for
    already: bool  # the destination holds this release: nothing is written
    seconds: float  # verifying the root, and copying it

    @property
    def size(self) -> int:
        return sum(self.sizes.values())

    @property
    def tag(self) -> str:
        return release_tag(self.manifest)

    @property
    def missing_reference(self) -> str | None:
        """The repo id of the root this one refers to (trajectories and goal pairs: their
        panoramas) where its release with that content is not beside this one, else None."""
        ref = self.manifest.get("panoramas")
        if ref is None:
            return None
        theirs = read_manifest(referenced_root(self.dest.parent, ref)) or {}
        return None if theirs.get("content_sha256") == ref["content_sha256"] else ref["repo_id"]


def _same_release(root: Path, manifest: dict, dest: Path) -> bool:
    """False where ``dest`` does not exist, True where it holds the release of this content;
    a ``PanoError`` where it holds anything else."""
    if not dest.exists():
        return False
    record, theirs = read_record(dest), read_manifest(dest) or {}
    content = manifest["content_sha256"]
    if record and record.get("content_sha256") == content == theirs.get("content_sha256"):
        return True
    what = (f"a release of other data (content sha256 {record.get('content_sha256', '?')[:12]}"
            f", this root's {content[:12]})" if record else "no release (no RELEASE.json)")
    raise PanoError(f"{dest} exists and holds {what}; not releasing {root} over it (a release "
                    "is never replaced: remove it, or release to another folder)")


def _plan(root: Path, to: Path) -> Release:
    """The release of a finished, verified root; a ``PanoError`` before anything is written
    where the root has problems or the destination holds another release."""
    if to.resolve().is_relative_to(root.resolve()):
        raise PanoError(f"--to {to} is inside {root}: release to a folder outside the root")
    t0 = time.time()
    problems = verify_root(root)
    if problems:
        raise PanoError(f"{root}: {len(problems)} problem(s), not released; the first: "
                        f"{problems[0]} (pano-dataset verify {root} lists them)")
    manifest = read_manifest(root)
    dest = to / release_name(manifest)
    sizes = {rel: (root / rel).stat().st_size for rel in sorted([*manifest["files"], MANIFEST])}
    codebase = json.loads((root / "meta" / "info.json").read_text())["codebase_version"]
    return Release(root, dest, manifest, sizes, codebase, _same_release(root, manifest, dest),
                   time.time() - t0)


def _copy(r: Release) -> None:
    """Copy the root's files into the staging folder of ``r.dest``, each checked against the
    manifest, add ``RELEASE.json`` and ``SHA256SUMS``, and rename it to ``r.dest``."""
    from tqdm import tqdm

    listed = r.manifest["files"]
    staging = staging_dir(r.dest)
    if staging.exists():  # what an interrupted release left
        shutil.rmtree(staging)
    hashes = {}
    try:
        with tqdm(total=r.size, desc=r.dest.name, unit="B", unit_scale=True,
                  dynamic_ncols=True, delay=0.5) as bar:
            for rel, size in r.sizes.items():
                target = staging / rel
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(r.root / rel, target)
                hashes[rel] = file_sha256(target)
                if rel in listed and hashes[rel] != listed[rel]:
                    raise PanoError(f"{r.root / rel} changed while it was released (its sha256 "
                                    "is no longer the manifest's); nothing was released")
                bar.update(size)
        record = release_record(r.manifest, r.codebase_version, len(r.sizes), r.size)
        hashes[RELEASE] = file_sha256(write_record(staging, record))
        (staging / SHA256SUMS).write_text(sums_text(hashes))
        staging.rename(r.dest)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def release(path: Path, to: Path) -> list[Release]:
    """Release the root ``path``, or every root in it, to ``to``: all are verified and their
    destinations checked first, then each is copied (or found already released)."""
    to = Path(to)
    if to.exists() and not to.is_dir():
        raise PanoError(f"--to {to} is a file: name a folder (it is made if missing)")
    plans = [_plan(root, to) for root in find_roots(Path(path))]
    contents = {(r.dest, r.manifest["content_sha256"]) for r in plans}
    if len(contents) > len({dest for dest, _ in contents}):
        raise PanoError(f"{path} holds roots of the same repo id and version with different "
                        "data; release them one at a time, to different folders")
    todo = [r for r in plans if not r.already]
    check_disk(to, sum(r.size for r in todo), "the release")
    for r in todo:
        t0 = time.time()
        with locked([r.dest], "release"):
            r.already = _same_release(r.root, r.manifest, r.dest)  # another release was first
            if not r.already:
                _copy(r)
        r.seconds += time.time() - t0
    return plans
