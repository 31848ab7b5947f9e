"""The whole pipeline: build the datasets, train the three models, evaluate (expert, LOC,
no-LOC), and write a report beside the paper's table.

    python pipelines/reproduce.py --env house1 [--preset default] [--episodes 400]
    python pipelines/reproduce.py --env all            # the paper's five environments

Each stage is the CLI command the report lists (``pano-dataset build``, ``pano-policy train``,
``pano-policy eval``); each is resumable and says "up to date" when its output is there, so a
stopped run started again goes on from the stage (and the epoch, the episode) it reached.
Longer than a shell allows? ``nohup python pipelines/reproduce.py --env all > reproduce.log
2>&1 &`` and ``tail -f reproduce.log``. The report goes to ``<out>/report.md`` with
``report.json`` and the trajectory plots.
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import sys
import time
from pathlib import Path

from pano_dataset.build.config import lerobot_home
from pano_dataset.cli import main as dataset_main
from pano_dataset.scenes import env_name, env_names
from pano_policy.cli import main as policy_main
from pano_policy.evaluation.report import comparison_table, markdown_table, write_text
from pano_policy.evaluation.run import eval_home
from pano_policy.training.run import models_home

VARIANTS = ("loc", "no-loc")


def commands(env: str, args: argparse.Namespace) -> list[tuple[str, str, list[str]]]:
    """(stage, tool, argv) of one environment (a built-in name or a file to import), in
    order: the build takes the file, the rest its dataset name."""
    name = env_name(env)
    common = ["--data", str(args.data)]
    evals = ["eval", "--env", name, *common, "--out", str(args.evals), "--episodes",
             str(args.episodes), "--no-progress"]
    if args.workers:
        evals += ["--workers", str(args.workers)]
    if args.max_steps:
        evals += ["--max-steps", str(args.max_steps)]
    runs = [("build", "pano-dataset", ["build", "--env", env, "--preset", args.preset,
                                       "--out", str(args.data)]),
            ("train", "pano-policy", ["train", "--model", "all", "--env", name, "--preset",
                                      args.preset, *common, "--out", str(args.models),
                                      "--no-progress"]),
            ("eval expert", "pano-policy", [*evals, "--agent", "expert"])]
    runs += [(f"eval {v}", "pano-policy", [*evals, "--models", str(args.models), "--variant", v])
             for v in VARIANTS]
    return runs


def run(tool: str, argv: list[str]) -> None:
    main = dataset_main if tool == "pano-dataset" else policy_main
    code = main(argv)
    if code != 0:
        sys.exit(f"reproduce: `{tool} {shlex.join(argv)}` failed with exit code {code}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", required=True,
                   help=f"an environment (a built-in name or a mesh / ROS map file to import), "
                        f"or all ({', '.join(env_names())})")
    p.add_argument("--preset", default="default", help="tiny, default or paper")
    p.add_argument("--episodes", type=int, default=400)
    p.add_argument("--workers", type=int, help="evaluation workers (default: every core)")
    p.add_argument("--max-steps", type=int, help="step limit per episode (default: 500 in the "
                                                 "houses, 2000 in the areas)")
    p.add_argument("--data", type=Path, default=lerobot_home() / "pano")
    p.add_argument("--models", type=Path, default=models_home())
    p.add_argument("--evals", type=Path, default=eval_home())
    p.add_argument("--out", type=Path, default=Path("reproduce"), help="report folder")
    args = p.parse_args(argv)
    envs = env_names() if args.env == "all" else [args.env]
    lines, timings, results = [], [], {}
    for source in envs:
        env = env_name(source)
        for stage, tool, cmd in commands(source, args):
            print(f"== {env}: {stage}: {tool} {shlex.join(cmd)}", file=sys.stderr, flush=True)
            start = time.perf_counter()
            run(tool, cmd)
            timings.append((env, stage, time.perf_counter() - start))
            lines.append(f"{tool} {shlex.join(cmd)}")
        results[env] = {}
        for agent in ("expert", *(f"navigator-{v}" for v in VARIANTS)):
            folder = args.evals / env / agent
            results[env][agent] = json.loads((folder / "results.json").read_text())
            args.out.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(folder / "trajectories.png", args.out / f"{env}-{agent}.png")
    navigators = {env: {v: r[f"navigator-{v}"] for v in VARIANTS} for env, r in results.items()}
    expert = [(f"{env} expert", r["expert"]["summary"]) for env, r in results.items()]
    text = [f"# Reproduction, preset {args.preset}\n",
            "## Navigator, beside the paper's table\n", comparison_table(navigators),
            "SPL/OOR \"(planner)\" use the expert planner's costmap path, as the paper; "
            "\"(geodesic)\" the shortest path on the eroded map (Habitat's). "
            "95 % intervals bootstrapped by goal.\n",
            "## The expert through the same harness (its upper bound)\n",
            markdown_table(expert),
            "## Trajectories\n",
            *(f"![{env} {agent}]({env}-{agent}.png)\n" for env in results
              for agent in ("navigator-no-loc", "navigator-loc")),
            "## Stages (this invocation; a stage found up to date takes seconds)\n",
            "| environment | stage | seconds |", "|---|---|---|",
            *(f"| {e} | {s} | {t:.0f} |" for e, s, t in timings),
            "\n## Commands\n", "```", *lines, "```"]
    write_text(args.out / "report.md", "\n".join(text) + "\n")
    write_text(args.out / "report.json", json.dumps(
        {"preset": args.preset, "results": results, "commands": lines,
         "timings": timings}, indent=2, default=str))
    print(f"report: {args.out / 'report.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
