"""DAgger (Ross, Gordon and Bagnell, 2011): the states the policy itself reaches, labelled by
the expert, added to the policy's training data.

Trained on expert trajectories alone, the policy never sees a state off the expert's path:
once it drifts toward a wall it has nothing to go on, and a collision ends an episode. A round
drives the current policy (the navigator's LOC variant, so that the goal checker plays no
part) from fresh starts to the goal set's training goals (``pano-policy eval --goals train``),
labels every pose where the policy chose the action with the expert's action from there
(``expert_actions``: plan, discretize, first action), renders and embeds those frames with the
policy's autoencoder, and the next policy trains on the trajectories plus every round's
visits (``NavTask`` with ``Request.dagger``). ``pipelines/dagger.py`` runs the rounds.

A visits folder holds ``visits.npz`` (pose, rollout, goal index and label per visit, rollout
after rollout), ``embeddings.npy`` (float16, (visits, D)) and ``meta.json``, written last
(to a ``.partial`` folder renamed when complete): a folder with ``meta.json`` is whole.
"""

from __future__ import annotations

import json
import multiprocessing
import shutil
import sys
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pano_dataset.atomic import partial_path
from pano_dataset.build.executor import die_with_parent
from pano_dataset.errors import PanoError
from pano_dataset.expert.trajectories import NO_LABEL, expert_actions
from pano_dataset.hashing import file_sha256
from pano_dataset.sim.actions import ACTION_NAMES
from pano_dataset.sim.pose import Pose2D
from pano_policy.evaluation.episodes import EpisodeSet
from pano_policy.evaluation.harness import PHASE_CODES, RECORDS, read_records
from pano_policy.training.cache import DTYPE
from pano_policy.training.samples import STOP, Examples, history_rows

VISITS, EMBEDDINGS, META = "visits.npz", "embeddings.npy", "meta.json"
RENDER_BATCH = 256  # frames rendered, then encoded, at a time
STOP_RADIUS = 0.2
"""Metres: the rollouts' LOC stop. Within 0.2 m rather than the 0.5 m success radius, so the
policy is labelled in the last half metre too, where the no-LOC robot checks: on house1 one
round gave no-LOC 0.637 against 0.573 at 0.5 m, half the collisions (docs/results.md)."""
POLICY = frozenset((PHASE_CODES["policy"], PHASE_CODES["guard"]))
"""Phase codes of the poses where the policy chose (the guard's turns replace its forward
there, and its frame entered the policy's history)."""


@dataclass(frozen=True)
class Visits:
    """The poses a policy stood at when it chose an action, with the expert's label there."""

    poses: np.ndarray
    """(N, 3) float32 (x, y, yaw) in the map frame."""
    rollout: np.ndarray
    """(N,) int64: the rollout (episode) of each visit; a history never crosses one."""
    goal_index: np.ndarray
    """(N,) int64: the goal set's index of the rollout's goal."""
    labels: np.ndarray
    """(N,) int64: the expert's action (``ACTION_NAMES``), ``NO_LABEL`` where it has none."""
    embeddings: np.ndarray
    """(N, D) float16: each visit's frame embedded by the autoencoder."""
    meta: dict
    """What made them: the rollouts' run, the autoencoder's hash, the counts."""

    def examples(self, goal_rows: np.ndarray, offsets: list[int], goal_views: int,
                 with_stop: bool, first_row: int) -> Examples:
        """The labelled visits as policy examples (all training), their frames' rows counted
        from ``first_row`` of a table that joins these embeddings after others."""
        history = history_rows(self.rollout, offsets) + first_row
        keep = self.labels != NO_LABEL
        if not with_stop:
            keep &= self.labels != STOP
        n = int(keep.sum())
        return Examples(history[keep], goal_rows[self.goal_index[keep]], goal_views,
                        self.labels[keep], self.rollout[keep], np.arange(n),
                        np.zeros(0, np.int64))


_labeller: dict = {}  # a labelling worker's map, robot and planner settings


def _init_labeller(navmap, robot, planner) -> None:
    die_with_parent()
    _labeller.update(navmap=navmap, robot=robot, planner=planner)


def _label(job: tuple[tuple[float, float], list[Pose2D]]) -> np.ndarray:
    goal, poses = job
    return expert_actions(_labeller["navmap"], _labeller["robot"], goal, poses,
                          _labeller["planner"])


def label_visits(world, episodes: EpisodeSet, records: dict, workers: int = 1,
                 progress: bool = False) -> dict[str, np.ndarray]:
    """Every policy action's pose in the finished rollouts (``Record``s of the run over
    ``episodes``), with the expert's action from there toward the rollout's goal, a rollout
    a job on ``workers`` spawned processes (each gets the world's map, robot and planner
    settings: labelling plans, it does not render)."""
    from tqdm import tqdm

    poses, rollout, goal, jobs = [], [], [], []
    for k in sorted(records):
        record, episode = records[k], episodes.episodes[k]
        if episode.goal_index is None:
            raise PanoError("DAgger rollouts drive to the goal set's goals (--goals train); "
                            f"episode {k} has a fresh goal")
        at = [Pose2D(*p) for p, code in zip(record.poses[:-1], record.phases, strict=True)
              if code in POLICY]
        if not at:
            continue
        poses.append(np.array([(p.x, p.y, p.yaw) for p in at], np.float32))
        jobs.append(((episode.goal.x, episode.goal.y), at))
        rollout.append(np.full(len(at), k, np.int64))
        goal.append(np.full(len(at), episode.goal_index, np.int64))
    if not poses:
        raise PanoError("the rollouts hold no policy action to label")
    initargs = (world.navmap, world.sim.robot, world.planner)
    with (ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                              initializer=_init_labeller, initargs=initargs)
          if workers > 1 else nullcontext()) as pool:
        if pool is None:
            _init_labeller(*initargs)
        results = map(_label, jobs) if pool is None else pool.map(_label, jobs, chunksize=8)
        labels = list(tqdm(results, total=len(jobs), desc="label visits", unit="rollout",
                           disable=not progress, leave=False))
    join = np.concatenate
    return {"poses": join(poses), "rollout": join(rollout), "goal_index": join(goal),
            "labels": join(labels)}


def embed_poses(world, encoder, poses: np.ndarray, progress: bool = True) -> np.ndarray:
    """(N, D) float16 embeddings of the frames rendered at ``poses``, in this process: the
    encoder's threads get every core (rendering in a pool while this process encoded was
    slower, the encoder then sharing the cores with the renderers)."""
    from tqdm import tqdm

    out = np.empty((len(poses), encoder.config.embedding_dim), DTYPE)
    was_training = encoder.training
    encoder.eval()
    try:
        with torch.inference_mode(), tqdm(total=len(poses), desc="render + embed visits",
                                          unit="frame", disable=not progress,
                                          leave=False) as bar:
            for at in range(0, len(poses), RENDER_BATCH):
                frames = [world.sim.render(Pose2D(*map(float, p)))
                          for p in poses[at:at + RENDER_BATCH]]
                rgb = np.stack([f.rgb for f in frames])
                depth = np.stack([f.depth for f in frames])
                out[at:at + len(frames)] = encoder.embed(rgb, depth).numpy().astype(DTYPE)
                bar.update(len(frames))
    finally:
        encoder.train(was_training)
    return out


def collect(folder: Path, rollouts: Path, episode_file: Path, world, autoencoder,
            autoencoder_sha256: str, progress: bool = True, workers: int = 1) -> Visits:
    """The visits of the finished rollout run in ``rollouts`` (over ``episode_file``), written
    to ``folder`` once; a folder already whole is read instead, unless it was collected from
    other rollouts (then it is collected again). ``workers`` processes label the poses, this
    one renders and embeds them."""
    if (folder / META).is_file():
        visits = load(folder, autoencoder_sha256)
        made_from = rollouts / RECORDS
        if not made_from.is_file() or visits.meta.get("records_sha256") == file_sha256(made_from):
            return visits
        print(f"{folder}: collected from other rollouts than {rollouts}; collecting again",
              file=sys.stderr)
    records = read_records(rollouts / RECORDS)
    episodes = EpisodeSet.load(episode_file)
    if len(records) != len(episodes.episodes):
        raise PanoError(f"{rollouts}: {len(records)} of {len(episodes.episodes)} rollouts "
                        "finished; run the rollouts to the end first")
    world.check_episodes(episodes)
    arrays = label_visits(world, episodes, records, workers, progress)
    embeddings = embed_poses(world, autoencoder.encoder, arrays["poses"], progress)
    tmp = partial_path(folder)
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    np.savez(tmp / VISITS, **arrays)
    np.save(tmp / EMBEDDINGS, embeddings)
    labels = arrays["labels"]
    meta = {"visits": int(len(labels)), "rollouts": len(records),
            "labels": {name: int((labels == k).sum()) for k, name in enumerate(ACTION_NAMES)}
            | {"none": int((labels == NO_LABEL).sum())},
            "episodes_sha256": file_sha256(episode_file),
            "records_sha256": file_sha256(rollouts / RECORDS),
            "visits_sha256": file_sha256(tmp / VISITS),
            "autoencoder_sha256": autoencoder_sha256}
    (tmp / META).write_text(json.dumps(meta, indent=1))
    shutil.rmtree(folder, ignore_errors=True)
    tmp.replace(folder)
    return load(folder, autoencoder_sha256)


def load(folder: Path, autoencoder_sha256: str) -> Visits:
    """A whole visits folder, its embeddings by the autoencoder ``autoencoder_sha256``."""
    try:
        meta = json.loads((folder / META).read_text())
        with np.load(folder / VISITS) as data:
            arrays = {k: data[k] for k in ("poses", "rollout", "goal_index", "labels")}
        embeddings = np.load(folder / EMBEDDINGS, mmap_mode="r")
    except (OSError, ValueError, KeyError) as exc:
        raise PanoError(f"{folder}: not a whole visits folder ({exc})") from None
    if meta.get("autoencoder_sha256") != autoencoder_sha256:
        raise PanoError(f"{folder}: visits embedded by another autoencoder "
                        f"({str(meta.get('autoencoder_sha256'))[:12]}, this policy's "
                        f"{autoencoder_sha256[:12]}); collect them again")
    if len(embeddings) != len(arrays["labels"]):
        raise PanoError(f"{folder}: {len(embeddings)} embeddings for "
                        f"{len(arrays['labels'])} visits")
    return Visits(**arrays, embeddings=embeddings, meta=meta)
