"""``pano-policy eval``: make (or reuse) the episode file, run an agent over it in worker
processes, resume a stopped run, and write the results.

Layout under ``--out`` (default ``$PANO_EVAL_HOME``, else ``~/.cache/pano/eval``)::

    <out>/<env>/episodes-<goals>-<n>-seed<seed>.json.gz     shared by every agent
    <out>/<env>/<agent tag>/run.json, episodes.jsonl, results.json, episodes.csv,
                             results.md, trajectories.png
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from pano_dataset.build.config import check_count, default_workers
from pano_dataset.errors import PanoError
from pano_dataset.paths import cache_dir
from pano_policy.evaluation.agents import AgentSpec
from pano_policy.evaluation.episodes import GOAL_MODES, EpisodeSet, make_episodes
from pano_policy.evaluation.harness import (
    RECORDS,
    RESULTS,
    WorldArgs,
    check_spec,
    play,
    prepare,
    run_key,
)
from pano_policy.evaluation.metrics import summarize
from pano_policy.evaluation.report import markdown_table, write_report

DEFAULT_EPISODES = 400  # the paper's


def eval_home() -> Path:
    """``$PANO_EVAL_HOME``, else ``<pano cache>/eval`` (``~/.cache/pano/eval``)."""
    return Path(os.environ.get("PANO_EVAL_HOME") or cache_dir() / "eval")


@dataclass(frozen=True)
class EvalRequest:
    """One ``pano-policy eval`` call."""

    env: str
    data: Path
    """Folder of the ``<env>-<kind>`` datasets (the goal set, the scene, the robot)."""
    agent: AgentSpec = field(default_factory=AgentSpec)
    out: Path = field(default_factory=eval_home)
    episodes: int = DEFAULT_EPISODES
    goals: str = "fresh"
    episode_file: Path | None = None
    """An episode file to use instead of the one made from ``episodes``/``goals``/``seed``."""
    seed: int = 0
    step_limit: int | None = None
    """Actions per episode; None: 500 in small environments, 2,000 in large ones."""
    workers: int = field(default_factory=default_workers)
    renderer: str = "auto"
    progress: bool = True
    overwrite: bool = False
    command: str = ""

    def __post_init__(self) -> None:
        check_count("episodes", self.episodes, 1, "at least one episode")
        check_count("workers", self.workers, 1, "at least one process")
        if self.step_limit is not None:
            check_count("max-steps", self.step_limit, 1, "at least one action")
        if self.goals not in GOAL_MODES:
            raise PanoError(f"unknown --goals {self.goals!r}; choose one of "
                            f"{', '.join(GOAL_MODES)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise PanoError(f"--seed must be an integer >= 0, got {self.seed!r}")

    def default_episode_file(self) -> Path:
        limit = f"-limit{self.step_limit}" if self.step_limit else ""
        return (self.out / self.env
                / f"episodes-{self.goals}-{self.episodes}-seed{self.seed}{limit}.json.gz")


def episode_set(request: EvalRequest, world) -> tuple[Path, EpisodeSet]:
    """The request's episode file: the one given, the one made before, or a new one."""
    path = request.episode_file or request.default_episode_file()
    if request.episode_file is not None or path.is_file():
        episodes = EpisodeSet.load(path)
        world.check_episodes(episodes)
        if request.episode_file is None and episodes.goal_set_sha256 != (
                world.goal_set.content_sha256):
            raise PanoError(f"{path} was made against another goal set (the panoramas dataset "
                            "changed); delete it to make the episodes anew")
        return path, episodes
    bar = _bar(request.episodes, f"{request.env} episodes", request.progress)
    made = make_episodes(world.sim, world.navmap, world.goal_set, request.episodes,
                         request.goals, request.seed, request.step_limit, bar.update)
    bar.close()
    episodes = EpisodeSet(world.env, world.scene.sha256, world.sim.resolution, world.sim.robot,
                          request.goals, request.seed, tuple(made), world.planner,
                          world.goal_set.content_sha256, world.source)
    episodes.save(path)
    return path, episodes


def _bar(total: int, desc: str, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="ep", disable=not enabled, file=sys.stderr)


def evaluate(request: EvalRequest) -> dict:
    """Run (or resume, or find finished) the request's evaluation; the results dict."""
    import json

    world_args = WorldArgs(request.data, request.env, request.renderer)
    world = world_args.open()
    agent_record = check_spec(request.agent, world)
    path, episodes = episode_set(request, world)
    n = len(episodes.episodes)
    folder = request.out / request.env / request.agent.tag()
    records = prepare(folder, run_key(path, request.agent, agent_record), request.overwrite)
    results = folder / RESULTS
    if results.is_file() and len(records) == n:
        print(f"{folder}: up to date ({n} episodes)", file=sys.stderr)
        return json.loads(results.read_text())
    todo = [k for k in range(n) if k not in records]
    workers = min(request.workers, max(1, len(todo)))
    bar = _bar(n, f"{request.env} {request.agent.tag()}", request.progress)
    bar.update(len(records))
    start, steps_now = time.perf_counter(), 0
    with open(folder / RECORDS, "a") as log:
        for record in play(world_args, path, request.agent, todo, workers):
            log.write(record.to_json() + "\n")
            log.flush()
            os.fsync(log.fileno())
            records[record.outcome.episode_id] = record
            steps_now += record.outcome.steps
            bar.update(1)
            wins = sum(r.outcome.success for r in records.values())
            bar.set_postfix(success=f"{wins / len(records):.3f}")
    bar.close()
    seconds = time.perf_counter() - start
    outcomes = [records[k].outcome for k in sorted(records)]
    result = {
        "env": request.env, "agent": request.agent.name, "agent_tag": request.agent.tag(),
        "spec": {**asdict(request.agent), "models": str(request.agent.models),
                 "policy": str(request.agent.policy)},
        "models": agent_record, "command": request.command, "workers": workers,
        "episodes": {"file": str(path), "count": n, "goals": episodes.goals,
                     "seed": episodes.seed,
                     "step_limit": sorted({e.step_limit for e in episodes.episodes})},
        "summary": summarize(outcomes, request.seed),
        "throughput": {"episodes": len(todo), "steps": steps_now, "seconds": seconds,
                       "steps_per_s": steps_now / seconds if seconds else 0.0,
                       "episodes_per_min": 60 * len(todo) / seconds if seconds else 0.0},
    }
    write_report(folder, result, list(records.values()), world.navmap)
    print(markdown_table([(result["agent_tag"], result["summary"])], request.env,
                         ("no-loc", "loc") if request.agent.name == "navigator" else ()))
    print(f"results: {folder}", file=sys.stderr)
    return result
