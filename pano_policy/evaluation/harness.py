"""Running an agent over an episode file in ``pano/ImageNav-v0``: worker processes, a record
per finished episode kept as it finishes (so a stopped run resumes), then the results.

A run folder (``<out>/<env>/<agent tag>/``) holds ``run.json`` (what the run is: episode file
hash, agent, model hashes), ``episodes.jsonl`` (one line per finished episode: its outcome,
the poses driven and what each action was for) and, once every episode is in,
``results.json``, ``episodes.csv``, ``results.md`` and the trajectory plots. Nothing but a
finished run has ``results.json``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from pano_dataset.build.executor import die_with_parent
from pano_dataset.errors import PanoError
from pano_dataset.hashing import file_sha256, json_sha256
from pano_dataset.sim.pose import wrap_angle
from pano_policy.evaluation.agents import AgentSpec, agent_class, make_agent
from pano_policy.evaluation.env import ImageNavEnv
from pano_policy.evaluation.episodes import EpisodeSet
from pano_policy.evaluation.metrics import Outcome

if TYPE_CHECKING:
    from pano_policy.evaluation.world import EvalWorld

RUN, RECORDS, RESULTS = "run.json", "episodes.jsonl", "results.json"
PHASE_CODES = {"policy": "p", "check": "c", "align": "a", "approach": "m", "guard": "g",
               "unstick": "u"}
TORCH_THREADS = 1  # per worker: one frame at a time gains nothing from more (docs/benchmarks.md)


@dataclass(frozen=True)
class WorldArgs:
    """How a worker opens the evaluation's world (``world_from_dataset``)."""

    data: Path
    env: str
    renderer: str = "auto"

    def open(self) -> EvalWorld:
        from pano_policy.evaluation.world import world_from_dataset

        return world_from_dataset(self.data, self.env, self.renderer)


@dataclass
class Record:
    """One finished episode: its outcome, the poses before each action and after the last,
    and each action's phase code (``PHASE_CODES``)."""

    outcome: Outcome
    goal: list[float] = field(default_factory=list)
    """The goal's (x, y, yaw)."""
    poses: list[list[float]] = field(default_factory=list)
    phases: str = ""
    seconds: float = 0.0
    check_means: list[float] = field(default_factory=list)
    """The mean P(at goal) of each 360° check the navigator made."""

    def to_json(self) -> str:
        return json.dumps({"outcome": asdict(self.outcome), "goal": self.goal,
                           "poses": self.poses, "phases": self.phases, "seconds": self.seconds,
                           "check_means": self.check_means})

    @classmethod
    def from_json(cls, line: str) -> Record:
        data = json.loads(line)
        return cls(Outcome(**data["outcome"]), data["goal"], data["poses"], data["phases"],
                   data["seconds"], data["check_means"])


def goal_key(episode) -> str:
    """Episodes with the same key share a goal (bootstrap by goal)."""
    if episode.goal_index is not None:
        return f"goal-{episode.goal_index}"
    return f"{episode.goal.x:.3f},{episode.goal.y:.3f}"


def run_episode(env: ImageNavEnv, agent, k: int) -> Record:
    """Play episode ``k`` of the env's file with ``agent`` to its end."""
    start = time.perf_counter()
    obs, info = env.reset(options={"episode": k})
    agent.reset(obs, info)
    poses, phases = [info["pose"].round(4).tolist()], []
    terminated = truncated = False
    while not (terminated or truncated):
        action = agent.act(obs, info)
        phases.append(PHASE_CODES.get(agent.phase, "p"))
        obs, _, terminated, truncated, info = env.step(action)
        poses.append(info["pose"].round(4).tolist())
    ep = env.episode
    heading = abs(wrap_angle(float(info["pose"][2]) - ep.goal.yaw))
    outcome = Outcome(
        episode_id=ep.episode_id, goal=goal_key(ep), called_done=info["called_done"],
        distance=float(info["distance_to_goal"]), collided=bool(info["collided"]),
        steps=int(info["steps"]), step_limit=int(info["step_limit"]),
        path_length=float(info["path_length"]), geodesic=ep.geodesic,
        expert_length=ep.expert_length, checks=int(getattr(agent, "checks", 0)),
        heading_error=round(math.degrees(heading), 2),
        nearest_train_goal=ep.nearest_train_goal)
    return Record(outcome, ep.goal.as_array().round(4).tolist(), poses, "".join(phases),
                  time.perf_counter() - start, list(getattr(agent, "check_means", [])))


_worker: dict = {}


def _init_worker(world_args: WorldArgs, episodes: Path, spec: AgentSpec, threads: int) -> None:
    import torch

    die_with_parent()  # a stopped evaluation leaves no worker behind

    torch.set_num_threads(threads)
    world = world_args.open()
    env = ImageNavEnv(world.env, EpisodeSet.load(episodes), world=world)
    _worker.update(env=env, agent=make_agent(spec, world))


def _play(k: int) -> str:
    return run_episode(_worker["env"], _worker["agent"], k).to_json()


def play(world_args: WorldArgs, episodes: Path, spec: AgentSpec, todo: list[int],
         workers: int) -> Iterator[Record]:
    """Records of the episodes ``todo``, as they finish (in this process with one worker)."""
    if workers == 1:
        _init_worker(world_args, episodes, spec, TORCH_THREADS)
        for k in todo:
            yield Record.from_json(_play(k))
        return
    import multiprocessing

    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_init_worker,
                             initargs=(world_args, episodes, spec, TORCH_THREADS)) as pool:
        futures = [pool.submit(_play, k) for k in todo]
        try:
            for future in as_completed(futures):
                yield Record.from_json(future.result())
        finally:
            for future in futures:
                future.cancel()


def open_run(run: Path, data: Path) -> tuple[dict[int, Record], EvalWorld]:
    """A finished run's records and the world it ran in (its env's datasets under ``data``),
    for the pipelines that look at a run again; PanoError names what is wrong."""
    try:
        env = json.loads((run / RESULTS).read_text())["env"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise PanoError(f"{run} is not a finished evaluation run ({exc})") from None
    return read_records(run / RECORDS), WorldArgs(data, env).open()


def read_records(path: Path) -> dict[int, Record]:
    """The finished episodes of a run (a line cut short by a kill is dropped)."""
    out: dict[int, Record] = {}
    if not path.is_file():
        return out
    for line in path.read_text().splitlines():
        try:
            record = Record.from_json(line)
        except (ValueError, KeyError, TypeError):
            continue
        out[record.outcome.episode_id] = record
    return out


def run_key(episodes: Path, spec: AgentSpec, agent_record: dict) -> dict:
    """What decides a run's results: the episode file, the agent and its models."""
    return {"episodes_sha256": file_sha256(episodes),
            "agent": {**asdict(spec), "models": None, "policy": None},
            "models": agent_record}


def prepare(folder: Path, key: dict, overwrite: bool) -> dict[int, Record]:
    """Make ``folder`` the run of ``key``: resume its records, or refuse one of another run
    (``overwrite`` starts it afresh)."""
    folder.mkdir(parents=True, exist_ok=True)
    run = folder / RUN
    sha = json_sha256(key)
    if run.is_file():
        try:
            old = json.loads(run.read_text()).get("sha256")
        except ValueError:
            old = None
        if old != sha and not overwrite:
            raise PanoError(f"{folder} holds a run of other episodes, agent or models; give "
                            "--overwrite to replace it, or another --out")
        if old != sha:
            for name in (RECORDS, RESULTS):
                (folder / name).unlink(missing_ok=True)
    run.write_text(json.dumps({"sha256": sha, **key}, indent=2, default=str))
    return read_records(folder / RECORDS)


def check_spec(spec: AgentSpec, world) -> dict:
    """The agent's own checks (models present, trained for this env and resolution)."""
    return agent_class(spec.name).check(spec, world)
