"""The two files a release adds to its copy of a root, and the names it gives.

``SHA256SUMS`` lists the sha256 of every other file of the copy in ``sha256sum -c`` format
(relative paths), so the copy can be checked without pano. ``RELEASE.json`` says what was
released (repo id, dataset version, content hash, file count and bytes) and how to push it
with the two tags a Hub copy needs: the codebase version (``v3.0``), which the stock loader
looks for, and ``pano-v<dataset version>``. Neither file holds a date or a source path: the
same root released twice gives the same bytes, so a release's checksums depend on its data
alone (the upload's commit and tags record when it was pushed).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

SHA256SUMS = "SHA256SUMS"
RELEASE = "RELEASE.json"
RELEASE_FILES = (RELEASE, SHA256SUMS)  # in a release beside the manifest's files, top level

_SUM_LINE = re.compile(r"([0-9a-f]{64}) [ *](.+)")


def release_name(manifest: dict) -> str:
    """The folder of a release: the dataset's name (its repo id's last part, the root's folder
    name as built) and its version, e.g. ``house2-trajectories-v1.1.0``."""
    return f"{manifest['repo_id'].split('/')[-1]}-v{manifest['dataset_version']}"


def releases_of(parent: Path, repo_id: str) -> list[Path]:
    """The releases of ``repo_id`` in ``parent`` (folders ``<name>-v*`` whose ``RELEASE.json``
    names it), sorted."""
    name = repo_id.split("/")[-1]
    return sorted(p for p in Path(parent).glob(f"{name}-v*")
                  if (read_record(p) or {}).get("repo_id") == repo_id)


def referenced_root(parent: Path, ref: dict) -> Path:
    """Where the root a manifest refers to (its ``panoramas``: repo id and content hash) is in
    ``parent``: the folder of its name as built; beside releases, its release with that content
    hash (else the last of its releases by name, whose hash then differs)."""
    sibling = Path(parent) / ref["repo_id"].split("/")[-1]
    releases = [] if sibling.exists() else releases_of(parent, ref["repo_id"])
    return next((r for r in releases if read_record(r)["content_sha256"]
                 == ref.get("content_sha256")), releases[-1] if releases else sibling)


def release_tag(manifest: dict) -> str:
    """The Hub tag of the dataset version, ``pano-v1.1.0``. Not a PEP 440 version on purpose:
    lerobot's ``get_safe_version`` picks the revision among the refs that parse as versions, so
    a bare ``v1.1.0`` would compete with the codebase tag ``v3.0``."""
    return f"pano-v{manifest['dataset_version']}"


def sums_text(hashes: dict[str, str]) -> str:
    """``SHA256SUMS`` content: one ``<sha256>  <relative path>`` line per file, sorted."""
    return "".join(f"{sha}  {rel}\n" for rel, sha in sorted(hashes.items()))


def read_sums(path: Path) -> dict[str, str]:
    """The sha256 by relative path of a ``SHA256SUMS`` file; ``ValueError`` on a bad line."""
    sums = {}
    for n, line in enumerate(Path(path).read_text().splitlines(), 1):
        m = _SUM_LINE.fullmatch(line)
        if m is None:
            raise ValueError(f"line {n} is not '<sha256>  <path>'")
        sums[m.group(2)] = m.group(1)
    return sums


def push_steps(manifest: dict, codebase_version: str) -> list[str]:
    """Python lines (huggingface_hub, run from the release's parent folder) that upload a
    release and tag the upload with the codebase version and the dataset version. It is what
    lerobot's ``push_to_hub(tag_version=True)`` does, minus replacing ``README.md`` with
    lerobot's card (the manifest hashes pano's), plus mirroring the folder (files of an older
    upload would stay in the repo, and the loader reads every ``data/`` file)."""
    repo, folder, tag = manifest["repo_id"], release_name(manifest), release_tag(manifest)
    return [
        "from contextlib import suppress",
        "from huggingface_hub import HfApi",
        "from huggingface_hub.errors import RevisionNotFoundError",
        "api = HfApi()",
        f'api.create_repo("{repo}", repo_type="dataset", exist_ok=True)',
        f'commit = api.upload_folder(repo_id="{repo}", folder_path="{folder}", '
        f'repo_type="dataset", delete_patterns="*", commit_message="{repo} {tag}")',
        "with suppress(RevisionNotFoundError):  # move the codebase tag, as push_to_hub does",
        f'    api.delete_tag("{repo}", tag="{codebase_version}", repo_type="dataset")',
        f'api.create_tag("{repo}", tag="{codebase_version}", revision=commit.oid, '
        'repo_type="dataset")',
        f'api.create_tag("{repo}", tag="{tag}", revision=commit.oid, repo_type="dataset")',
    ]


def release_record(manifest: dict, codebase_version: str, files: int, size: int) -> dict:
    """``RELEASE.json``: what was released (``files`` and ``size``: the dataset's files, these
    two not counted) and how to push it."""
    return {
        "repo_id": manifest["repo_id"], "kind": manifest.get("kind"),
        "dataset_version": manifest["dataset_version"], "tag": release_tag(manifest),
        "codebase_version": codebase_version, "content_sha256": manifest["content_sha256"],
        "config_sha256": manifest.get("config_sha256"), "files": files, "bytes": size,
        "push": push_steps(manifest, codebase_version),
    }


def write_record(folder: Path, record: dict) -> Path:
    path = Path(folder) / RELEASE
    path.write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
    return path


def read_record(folder: Path) -> dict | None:
    """A folder's ``RELEASE.json``, or None where it has none or it is unreadable."""
    try:
        return json.loads((Path(folder) / RELEASE).read_text())
    except (OSError, json.JSONDecodeError):
        return None
