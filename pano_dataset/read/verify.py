"""``pano-dataset verify PATH``: does a built root (or every root in a folder) hold what its
manifest says, and a released copy what its ``SHA256SUMS`` and ``RELEASE.json`` say? Every
problem is reported with its file; nothing is repaired."""

from __future__ import annotations

import json
from pathlib import Path

from ..format.features import GOAL_INDEX
from ..format.manifest import MANIFEST, read_manifest
from ..format.release import (
    RELEASE,
    RELEASE_FILES,
    SHA256SUMS,
    read_record,
    read_sums,
    referenced_root,
)
from ..hashing import file_sha256


def _files(root: Path, manifest: dict) -> list[str]:
    """Every file against the manifest's sha256: missing, changed, or not listed (but a
    release's own two files)."""
    problems = []
    listed = manifest.get("files", {})
    for rel, sha in sorted(listed.items()):
        path = root / rel
        if not path.is_file():
            problems.append(f"{path}: missing")
        elif file_sha256(path) != sha:
            problems.append(f"{path}: sha256 differs from the manifest (changed or corrupt)")
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root).as_posix()
        if path.is_file() and rel not in (MANIFEST, *RELEASE_FILES) and rel not in listed:
            problems.append(f"{path}: not in the manifest")
    return problems


def _metadata(root: Path, manifest: dict) -> list[str]:
    """LeRobot's metadata against the data: counts, index continuity, episode bounds, splits."""
    import pyarrow.parquet as pq

    problems = []
    info_path = root / "meta" / "info.json"
    try:
        info = json.loads(info_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        return [f"{info_path}: unreadable ({exc.__class__.__name__})"]
    index, episodes, bounds = [], [], {}
    for path in sorted((root / "data").glob("*/*.parquet")):
        try:
            table = pq.read_table(path, columns=["index", "episode_index"])
        except Exception as exc:  # noqa: BLE001 - any reader error is the finding
            problems.append(f"{path}: unreadable parquet ({exc.__class__.__name__}: {exc})")
            continue
        index += table["index"].to_pylist()
        episodes += table["episode_index"].to_pylist()
    if problems:
        return problems
    for k, (i, e) in enumerate(zip(index, episodes, strict=True)):
        if i != k:
            problems.append(f"{root / 'data'}: frame {k} has index {i} (not continuous)")
            break
        lo, hi = bounds.get(e, (k, k))
        bounds[e] = (min(lo, k), max(hi, k + 1))
    n_ep, n_fr = info.get("total_episodes"), info.get("total_frames")
    if len(index) != n_fr:
        problems.append(f"{info_path}: total_frames {n_fr}, the data holds {len(index)}")
    if sorted(bounds) != list(range(len(bounds))) or len(bounds) != n_ep:
        problems.append(f"{info_path}: total_episodes {n_ep}, the data holds episodes "
                        f"{min(bounds, default=None)}..{max(bounds, default=None)} "
                        f"({len(bounds)})")
    episode_files = sorted((root / "meta" / "episodes").glob("*/*.parquet"))
    try:
        table = pq.read_table(episode_files, columns=[
            "episode_index", "dataset_from_index", "dataset_to_index"]).to_pylist() \
            if episode_files else []
    except Exception as exc:  # noqa: BLE001
        return problems + [f"{root / 'meta' / 'episodes'}: unreadable ({exc})"]
    for row in table:
        e = row["episode_index"]
        if bounds.get(e) != (row["dataset_from_index"], row["dataset_to_index"]):
            problems.append(f"{root / 'meta' / 'episodes'}: episode {e} spans "
                            f"{row['dataset_from_index']}:{row['dataset_to_index']}, the data "
                            f"{bounds.get(e)}")
            break
    counts = manifest.get("counts", {})
    splits = info.get("splits", {})
    n_train = counts.get("train_episodes")
    if splits != {"train": f"0:{n_train}", "test": f"{n_train}:{n_ep}"}:
        problems.append(f"{info_path}: splits {splits} do not match the manifest's "
                        f"{n_train} train / {counts.get('test_episodes')} test episodes")
    if counts.get("episodes") != n_ep or counts.get("frames") != n_fr:
        problems.append(f"{root / MANIFEST}: counts {counts.get('episodes')} episodes / "
                        f"{counts.get('frames')} frames, meta/info.json {n_ep} / {n_fr}")
    return problems


def _release(root: Path, manifest: dict) -> list[str]:
    """A release's ``SHA256SUMS`` (a line for each of the manifest's files, with the manifest's
    sha256, and for the manifest and ``RELEASE.json``, matching their bytes; nothing else) and
    its ``RELEASE.json`` (the manifest's repo id, version and content hash). The files on disk
    are checked against the manifest by ``_files``."""
    present = [name for name in RELEASE_FILES if (root / name).is_file()]
    if not present:
        return []
    if len(present) < len(RELEASE_FILES):
        missing = next(name for name in RELEASE_FILES if name not in present)
        return [f"{root / missing}: missing (a release holds {RELEASE} and {SHA256SUMS})"]
    try:
        sums = read_sums(root / SHA256SUMS)
    except (OSError, ValueError) as exc:
        return [f"{root / SHA256SUMS}: unreadable ({exc})"]
    expected = {**manifest.get("files", {}), MANIFEST: None, RELEASE: None}
    problems = [f"{root / SHA256SUMS}: no line for {rel}"
                for rel in sorted(expected.keys() - sums.keys())]
    problems += [f"{root / SHA256SUMS}: lists {rel}, which is not part of the release"
                 for rel in sorted(sums.keys() - expected)]
    for rel, sha in sorted(expected.items()):
        if rel not in sums:
            continue
        if sha is not None and sums[rel] != sha:
            problems.append(f"{root / SHA256SUMS}: the sha256 of {rel} differs from the "
                            "manifest's")
        elif sha is None and file_sha256(root / rel) != sums[rel]:
            problems.append(f"{root / rel}: sha256 differs from {SHA256SUMS}")
    record = read_record(root)
    if record is None:
        return problems + [f"{root / RELEASE}: unreadable"]
    problems += [f"{root / RELEASE}: {key} {record.get(key)!r}, the manifest's "
                 f"{manifest.get(key)!r}" for key in ("repo_id", "dataset_version",
                                                      "content_sha256")
                 if record.get(key) != manifest.get(key)]
    return problems


def _raw_logs(root: Path) -> list[str]:
    """Every MCAP file read through with CRC validation."""
    from mcap.reader import make_reader

    problems = []
    for path in sorted((root / "raw").glob("*.mcap")):
        try:
            with open(path, "rb") as f:
                reader = make_reader(f, validate_crcs=True)
                if reader.get_summary() is None:
                    raise ValueError("no summary section (unfinished)")
                for _ in reader.iter_messages():
                    pass
        except Exception as exc:  # noqa: BLE001 - any reader error is the finding
            problems.append(f"{path}: broken MCAP ({exc.__class__.__name__}: {exc})")
    return problems


def _references(root: Path, manifest: dict) -> list[str]:
    """``goal.index`` (of trajectories and goal pairs) within the goal set of the sibling
    panoramas root, whose content hash must be the one the manifest names. In a folder of
    releases the sibling is the release of that repo id with that content hash."""
    import pyarrow.parquet as pq

    ref = manifest.get("panoramas")
    if not ref:
        return []
    sibling = referenced_root(root.parent, ref)
    theirs = read_manifest(sibling)
    if theirs is None:
        return [f"{sibling}: the panoramas root this dataset's goal.index points into is missing"]
    if theirs.get("content_sha256") != ref.get("content_sha256"):
        return [f"{sibling}: its content hash differs from the one {root / MANIFEST} names"]
    goals = theirs.get("counts", {}).get("episodes", 0)
    bad = set()
    for path in sorted((root / "data").glob("*/*.parquet")):
        try:
            values = pq.read_table(path, columns=[GOAL_INDEX])[GOAL_INDEX].to_pylist()
        except Exception:  # noqa: BLE001 - reported by the metadata check
            continue
        bad |= {g for g in values if not 0 <= g < goals}
    return [f"{root / 'data'}: goal.index {sorted(bad)[:5]} outside the {goals} goals of "
            f"{sibling}"] if bad else []


def verify_root(root: Path) -> list[str]:
    """Every problem found in one root (empty: all holds)."""
    manifest = read_manifest(root)
    if manifest is None:
        return [f"{root / MANIFEST}: missing or unreadable: not a finished pano build"]
    problems = _files(root, manifest)
    problems += _release(root, manifest)
    problems += _metadata(root, manifest)
    problems += _raw_logs(root)
    problems += _references(root, manifest)
    return problems
