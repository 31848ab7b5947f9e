"""The paper's Table III (the comparison methods) beside ours: the navigator (LOC, no-LOC) and
every trained RL baseline evaluated through the same harness, episode files and measures.

    python pipelines/comparison.py --env house2 [--episodes 400]
    python pipelines/comparison.py --env all                  # the paper's five environments
    python pipelines/comparison.py --env house2 --train 200000  # train missing baselines first

Each evaluation is ``pano-policy eval``'s (resumable; one found finished in the eval home is
reused). The navigator needs its models (``pipelines/reproduce.py`` makes them); an RL
baseline is its run under ``<models>/pano/<env>-<method>`` (``pano-policy baseline train``):
one not trained is a row saying so, with the command that trains it. RTABMap's row is empty
(not installable here: docs/baselines.md). The table goes to ``<out>/comparison.md`` with
``comparison.json``, and the RL runs' learning curves (held-out success against frames, one
panel per environment) to ``<out>/curves.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path

from pano_dataset.build.config import default_workers, lerobot_home
from pano_dataset.errors import PanoError
from pano_dataset.scenes import env_name, env_names
from pano_policy.cli import main as policy_main
from pano_policy.evaluation.metrics import MEASURES
from pano_policy.evaluation.paper import COMPARISON
from pano_policy.evaluation.report import cell, write_text
from pano_policy.evaluation.run import eval_home
from pano_policy.training.run import models_home

COLUMNS = ("success", "spl", "oor", "spl_expert", "oor_expert")
"""pano's measures in the table (the paper's SPL and OOR are the planner-path ones)."""
LABELS = {"navigator-loc": "Ours (LOC)", "navigator-no-loc": "Ours (no LOC)", "ppo": "PPO",
          "actor-critic": "target-driven actor-critic (paper: SAC)", "dfp": "DFP",
          "rtabmap": "RTABMap"}
"""Table III's methods in its order, by pano's names."""
STOPS = {"navigator-loc": "true position (≤ 0.5 m)", "navigator-no-loc": "learned goal check",
         "rtabmap": "—"}
"""How each method says done; the RL baselines stop by position, like LOC."""
BY_POSITION = "true position (≤ 0.5 m, like LOC)"
RTABMAP = "not installable here (no Debian package, no PyPI distribution: docs/baselines.md)"


@dataclass
class Row:
    """One method in one environment: its evaluation, or why there is none."""

    env: str
    method: str
    """A key of ``LABELS`` (and of the paper's ``COMPARISON``)."""
    state: str = ""
    """"evaluated (N ep.)", or why not (not trained, with the command; not installable)."""
    budget: str = "—"
    """The RL baselines' training frames (from their run.json)."""
    result: dict | None = None
    """The evaluation's ``results.json``; None: not evaluated."""
    commands: list[str] = field(default_factory=list)
    """The CLI commands this row ran or would run."""


def eval_argv(args: argparse.Namespace, env: str, agent: str, variant: str | None) -> list[str]:
    """``pano-policy eval`` of one agent, as the command line the row records."""
    argv = ["eval", "--env", env, "--agent", agent, "--data", str(args.data), "--models",
            str(args.models), "--out", str(args.evals), "--episodes", str(args.episodes),
            "--workers", str(args.workers or default_workers())]
    if variant:
        argv += ["--variant", variant]
    if args.max_steps is not None:
        argv += ["--max-steps", str(args.max_steps)]
    return argv


def train_argv(args: argparse.Namespace, env: str, name: str, steps: int) -> list[str]:
    return ["baseline", "train", "--method", name, "--env", env, "--data", str(args.data),
            "--out", str(args.models), "--steps", str(steps)]


def evaluate_row(row: Row, args: argparse.Namespace, agent: str,
                 variant: str | None = None) -> None:
    """Evaluate (or find evaluated) ``agent`` through ``pano-policy eval``'s API."""
    from pano_policy.evaluation.agents import AgentSpec
    from pano_policy.evaluation.run import EvalRequest, evaluate

    argv = eval_argv(args, row.env, agent, variant)
    command = "pano-policy " + shlex.join(argv)
    print(f"== {row.env}: {command}", file=sys.stderr, flush=True)
    spec = AgentSpec(name=agent, variant=variant, models=args.models)
    request = EvalRequest(env=row.env, data=args.data, agent=spec, out=args.evals,
                          episodes=args.episodes, step_limit=args.max_steps,
                          workers=args.workers or default_workers(),
                          progress=args.progress, command=command)
    row.commands.append(command)
    try:
        row.result = evaluate(request)
    except PanoError as exc:
        row.state = f"not available: {exc}"
        return
    row.state = f"evaluated ({row.result['summary']['success']['n']} ep.)"


def rl_row(args: argparse.Namespace, env: str, name: str) -> Row:
    """An RL baseline's row: trained (with ``--train``) where missing, then evaluated."""
    from pano_policy.baselines.rl.train import MODEL, read_run, run_folder

    row = Row(env, name)
    folder = run_folder(args.models, env, name)
    if not (folder / MODEL).is_file() and args.train:
        argv = train_argv(args, env, name, args.train)
        print(f"== {env}: pano-policy {shlex.join(argv)}", file=sys.stderr, flush=True)
        row.commands.append("pano-policy " + shlex.join(argv))
        if policy_main(argv) != 0:
            sys.exit(f"comparison: `pano-policy {shlex.join(argv)}` failed")
    if not (folder / MODEL).is_file():
        hint = "pano-policy " + shlex.join(train_argv(args, env, name, 1_000_000))
        row.state = f"not trained (`{hint}`, or --train STEPS here)"
        return row
    budget = read_run(folder).get("budget", {})
    row.budget = (f"{budget.get('done', 0):,} frames (paper: "
                  f"{budget.get('paper_frames', 0):,})")
    evaluate_row(row, args, name)
    return row


def rows_of(args: argparse.Namespace, env: str) -> list[Row]:
    """Every method of Table III in one environment, in its order."""
    rows = []
    for method in LABELS:
        if method.startswith("navigator-"):
            row = Row(env, method)
            evaluate_row(row, args, "navigator", method.removeprefix("navigator-"))
        elif method == "rtabmap":
            row = Row(env, method, state=RTABMAP)
        else:
            row = rl_row(args, env, method)
        rows.append(row)
    return rows


def paper_cells(method: str) -> list[str]:
    sr, spl, oor = COMPARISON[method]
    return [f"{sr:.4f}", f"{spl:.4f}", f"{oor:.3f}" if oor < 10 else f"{oor:.2f}"]


def table(rows: list[Row]) -> str:
    """The Markdown table: a row per environment and method (pano's measures with their 95 %
    intervals, the paper's five-environment averages beside), then pano's average over the
    environments where there are several."""
    head = ["environment", "method", "stops by", "budget", "state",
            *(MEASURES[m].label for m in COLUMNS), "paper Success", "paper SPL", "paper OOR"]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for row in rows:
        ours = [cell(row.result["summary"].get(m)) if row.result else "—" for m in COLUMNS]
        lines.append(f"| {row.env} | {LABELS[row.method]} | "
                     f"{STOPS.get(row.method, BY_POSITION)} | {row.budget} | {row.state} | "
                     + " | ".join(ours + paper_cells(row.method)) + " |")
    envs = sorted({r.env for r in rows})
    if len(envs) > 1:
        for method in LABELS:
            done = [r.result["summary"] for r in rows if r.method == method and r.result]
            means = [math.nan if not done else _mean([s[m]["value"] for s in done])
                     for m in COLUMNS]
            lines.append(f"| **average** | {LABELS[method]} | "
                         f"{STOPS.get(method, BY_POSITION)} | | {len(done)} of {len(envs)} "
                         "envs | " + " | ".join("—" if math.isnan(v) else f"{v:.3f}"
                                                for v in means)
                         + " | " + " | ".join(paper_cells(method)) + " |")
    return "\n".join(lines) + "\n"


def plot_curves(args: argparse.Namespace, envs: list[str], path: Path) -> bool:
    """Every trained RL run's held-out success against frames, a panel per environment, the
    paper's budget noted; False (and no file) when no run has a curve."""
    from pano_policy.baselines.rl.methods import METHODS
    from pano_policy.baselines.rl.train import CURVE, PAPER_FRAMES, run_folder

    curves = {(env, name): json.loads(f.read_text()) for env in envs for name in METHODS
              if (f := run_folder(args.models, env, name) / CURVE).is_file()}
    if not curves:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = [env for env in envs if any(e == env for e, _ in curves)]
    fig, axes = plt.subplots(1, len(shown), figsize=(4.5 * len(shown), 3.4), squeeze=False)
    for ax, env in zip(axes[0], shown, strict=True):
        for (e, name), points in curves.items():
            if e == env:
                ax.plot([p["frames"] for p in points], [p["success"] for p in points], "o-",
                        label=LABELS[name], markersize=3)
        ax.set(title=env, xlabel=f"frames (paper: {PAPER_FRAMES:,})",
               ylabel="held-out success", ylim=(-0.02, 1.02))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def _mean(values: list[float | None]) -> float:
    kept = [v for v in values if v is not None]
    return sum(kept) / len(kept) if kept else math.nan


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", required=True,
                   help=f"an environment, or all ({', '.join(env_names())})")
    p.add_argument("--episodes", type=int, default=400, help="episodes per evaluation")
    p.add_argument("--workers", type=int, help="evaluation workers (default: every core)")
    p.add_argument("--max-steps", type=int, help="step limit per episode (default: 500 in the "
                                                 "houses, 2000 in the areas)")
    p.add_argument("--train", type=int, metavar="STEPS",
                   help="first train every missing RL baseline with this budget in frames "
                        "(pano-policy baseline train --steps STEPS)")
    p.add_argument("--data", type=Path, default=lerobot_home() / "pano")
    p.add_argument("--models", type=Path, default=models_home(),
                   help="models root (the navigator's models and <models>/pano/<env>-<method>)")
    p.add_argument("--evals", type=Path, default=eval_home(), help="evaluation results root")
    p.add_argument("--out", type=Path, default=Path("comparison"), help="report folder")
    p.add_argument("--no-progress", dest="progress", action="store_false",
                   help="no progress bars")
    args = p.parse_args(argv)
    if args.train is not None and args.train < 1:
        p.error("--train must be at least one frame")
    for name in ("workers", "max_steps"):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}")
    from pano_policy.evaluation.agents import load_agents

    load_agents()
    envs = env_names() if args.env == "all" else [env_name(args.env)]
    try:
        rows = [row for env in envs for row in rows_of(args, env)]
    except PanoError as exc:  # a bad count or option: one line, before any table
        print(f"comparison: error: {exc}", file=sys.stderr)
        return 2
    text = [f"# Table III beside ours ({', '.join(envs)})\n",
            table(rows),
            "The paper's columns are its Table III: each method averaged over the five "
            "environments (the navigator's rows are its first table's averages). pano's SPL/OOR "
            "\"(planner)\" use the expert planner's costmap path, as the paper; \"(geodesic)\" "
            "the shortest path on the eroded map. 95 % intervals bootstrapped by goal. The RL "
            "baselines are given their position and the goal coordinate and stop by it (done "
            "within 0.5 m), as the paper set them up: compare them with the LOC row. Their "
            "budget is the frames they trained (run.json); the paper's was 20M.\n",
            "## Commands\n", "```", *(c for r in rows for c in r.commands), "```"]
    if plot_curves(args, envs, args.out / "curves.png"):
        text += ["\n## Learning curves\n", "Held-out success against training frames (each "
                 "run's curve.json: fresh goals, the evaluation's collision rule, "
                 "`--eval-episodes` episodes a point):\n",
                 "![learning curves](curves.png)"]
    write_text(args.out / "comparison.md", "\n".join(text) + "\n")
    write_text(args.out / "comparison.json", json.dumps(
        {"envs": envs, "paper": COMPARISON,
         "rows": [{"env": r.env, "method": r.method, "label": LABELS[r.method],
                   "stops_by": STOPS.get(r.method, BY_POSITION), "state": r.state,
                   "budget": r.budget, "commands": r.commands,
                   "summary": r.result["summary"] if r.result else None,
                   "models": r.result["models"] if r.result else None} for r in rows]},
        indent=2, default=str))
    print(f"report: {args.out / 'comparison.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
