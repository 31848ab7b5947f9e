"""Embeddings of a dataset's frames by a trained autoencoder, computed once and cached.

The policy and the goal checker train on embeddings, as the paper does. The cache of one
dataset root is ``<cache>/embeddings/<key>/embeddings.npy`` (float16, (frames, D), in index
order), keyed by the autoencoder's hash and the dataset's content hash: a changed autoencoder
or dataset gets a new key, so a stale cache is never read. It is written to a ``.partial``
folder and renamed when complete, and read memory-mapped (the paper preset's caches are tens
of GB). Under several training processes the main one computes it and the others read it.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch

from pano_dataset.atomic import partial_path
from pano_dataset.errors import PanoError
from pano_dataset.hashing import json_sha256
from pano_dataset.paths import cache_dir
from pano_policy.policies.encoder import Encoder
from pano_policy.training.data import Source, built_once

CACHE_FORMAT = 1
DTYPE = np.float16  # half the disk and page cache of float32; the heads train in float32


@contextmanager
def one_torch_thread() -> Iterator[None]:
    """Torch's intra-op threads set to one, and put back: how the cache encodes, a stream per
    core (``data.Source.map_images``) with one thread each."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def cache_key(autoencoder_sha256: str, source: Source) -> str:
    return json_sha256({"format": CACHE_FORMAT, "autoencoder": autoencoder_sha256,
                        "dataset": source.content_sha256})


def cache_folder(autoencoder_sha256: str, source: Source) -> Path:
    return cache_dir() / "embeddings" / cache_key(autoencoder_sha256, source)


def embeddings(source: Source, encoder: Encoder, autoencoder_sha256: str,
               progress: bool = True) -> np.ndarray:
    """(frames, D) float16 embeddings of ``source`` by ``encoder``, memory-mapped (privately:
    the file is never written through it); computed by one process however many train."""
    folder = cache_folder(autoencoder_sha256, source)
    built_once(folder / "meta.json",
               lambda: _encode_into(source, encoder, autoencoder_sha256, folder, progress))
    return _read(folder, source, autoencoder_sha256, encoder.config.embedding_dim)


def _read(folder: Path, source: Source, autoencoder_sha256: str, dim: int) -> np.ndarray:
    path = folder / "embeddings.npy"
    try:
        meta = json.loads((folder / "meta.json").read_text())
        values = np.load(path, mmap_mode="c")  # copy-on-write: torch takes it, nothing writes
    except (OSError, ValueError) as exc:
        raise PanoError(f"{path}: unreadable embedding cache ({exc}); delete {folder}") from exc
    expected = {"autoencoder_sha256": autoencoder_sha256,
                "dataset_sha256": source.content_sha256}
    found = {k: meta.get(k) for k in expected}
    if found != expected or values.shape != (source.frames, dim) or values.dtype != DTYPE:
        raise PanoError(f"{path}: an embedding cache of another autoencoder or dataset "
                        f"(holds {found}, shape {values.shape}); delete {folder}")
    return values


def _encode_into(source: Source, encoder: Encoder, autoencoder_sha256: str, folder: Path,
                 progress: bool) -> None:
    from tqdm import tqdm

    tmp = partial_path(folder)
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    out = np.lib.format.open_memmap(tmp / "embeddings.npy", "w+", DTYPE,
                                    (source.frames, encoder.config.embedding_dim))
    was_training = encoder.training
    encoder.eval()

    @torch.inference_mode()  # per thread: torch's grad mode is thread-local
    def encode(rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
        return encoder.embed(rgb, depth).cpu().numpy().astype(DTYPE)

    at = 0
    try:
        with one_torch_thread(), tqdm(total=source.frames, desc=f"embed {source.root.name}",
                                      unit="frame", disable=not progress, leave=False) as bar:
            for values in source.map_images(encode):
                out[at:at + len(values)] = values
                at += len(values)
                bar.update(len(values))
    finally:
        encoder.train(was_training)
    if at != source.frames:
        raise PanoError(f"{source.root}: {at} frames in the data files, the manifest says "
                        f"{source.frames}")
    out.flush()
    del out
    meta = {"autoencoder_sha256": autoencoder_sha256, "dataset_sha256": source.content_sha256,
            "repo_id": source.repo_id, "format": CACHE_FORMAT}
    (tmp / "meta.json").write_text(json.dumps(meta, indent=2))
    shutil.rmtree(folder, ignore_errors=True)
    tmp.replace(folder)
