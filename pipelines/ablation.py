"""The paper's ablation table: each policy variant trained and evaluated with the LOC goal
check (as the paper ran it), plus the policy-done variant (no goal checker).

    python pipelines/ablation.py --env house1 [--preset default] [--episodes 400]

Needs the environment's datasets and autoencoder (``pipelines/reproduce.py`` makes them; the
first command below trains the autoencoder where it is missing). Every step is a resumable CLI
command found up to date when its output is there. The report goes to
``<out>/ablation.md`` with ``ablation.json``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from pano_dataset.build.config import lerobot_home
from pano_policy.cli import main as policy_main
from pano_policy.evaluation.agents import AgentSpec, load_agents
from pano_policy.evaluation.report import ablation_table, write_text
from pano_policy.evaluation.run import eval_home
from pano_policy.training.run import models_home

POLICIES = ("1h1g", "5h1g", "5h8g", "5h8g2s", "5h8g-conv", "15h8g-conv", "15h8g-lstm",
            "25h8g-conv")
"""The paper's ablation rows, as ``pano_nav`` variants."""
DEFAULT_POLICY, DONE_POLICY = "5h8g", "5h8g-done"


def commands(args: argparse.Namespace, policies: list[str]) -> list[tuple[str, list[str]]]:
    """(row, argv) in order: the autoencoder, then per row its policy and its evaluation."""
    env = ["--env", args.env, "--data", str(args.data)]
    train = ["train", *env, "--preset", args.preset, "--out", str(args.models), "--no-progress"]
    evals = ["eval", *env, "--models", str(args.models), "--out", str(args.evals),
             "--episodes", str(args.episodes), "--no-progress"]
    if args.workers:
        evals += ["--workers", str(args.workers)]
    if args.max_steps:
        evals += ["--max-steps", str(args.max_steps)]
    out = [("", [*train, "--model", "autoencoder"])]
    for policy in policies:
        out.append((policy, [*train, "--model", "nav", "--variant", policy]))
        if policy == DONE_POLICY:
            out.append((policy, [*evals, "--variant", "policy-done"]))
        else:
            pick = [] if policy == DEFAULT_POLICY else ["--policy-variant", policy]
            out.append((policy, [*evals, "--variant", "loc", *pick]))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", required=True)
    p.add_argument("--preset", default="default", help="tiny, default or paper")
    p.add_argument("--episodes", type=int, default=400)
    p.add_argument("--policies", nargs="+", default=[*POLICIES, DONE_POLICY],
                   help="the rows (pano_nav variants; 5h8g-done is the policy-done row)")
    p.add_argument("--workers", type=int, help="evaluation workers (default: every core)")
    p.add_argument("--max-steps", type=int, help="step limit per episode")
    p.add_argument("--data", type=Path, default=lerobot_home() / "pano")
    p.add_argument("--models", type=Path, default=models_home())
    p.add_argument("--evals", type=Path, default=eval_home())
    p.add_argument("--out", type=Path, default=Path("ablation"), help="report folder")
    args = p.parse_args(argv)
    lines, results, accuracy = [], {}, {}
    for row, cmd in commands(args, args.policies):
        print(f"== {row or 'autoencoder'}: pano-policy {shlex.join(cmd)}", file=sys.stderr,
              flush=True)
        if policy_main(cmd) != 0:
            sys.exit(f"ablation: `pano-policy {shlex.join(cmd)}` failed")
        lines.append(f"pano-policy {shlex.join(cmd)}")
    load_agents()
    for row in args.policies:
        spec = AgentSpec(variant="policy-done" if row == DONE_POLICY else "loc",
                         policy_variant=None if row in (DEFAULT_POLICY, DONE_POLICY) else row)
        folder = args.evals / args.env / spec.tag()
        results[row] = json.loads((folder / "results.json").read_text())
        metrics = Path(results[row]["models"]["policy"]["folder"]) / "metrics.json"
        accuracy[row] = json.loads(metrics.read_text())["test"]["test_accuracy"]
    text = [f"# Ablation, {args.env}, preset {args.preset}\n",
            "Each policy with the LOC goal check (done within 0.5 m of the true goal), as the "
            "paper ran its ablation; 5h8g-done decides done with its own output (no goal "
            "checker). The policy's accuracy is its actions' on its test split "
            "(`metrics.json`; four classes for 5h8g-done). 95 % intervals bootstrapped by "
            "goal.\n",
            ablation_table(results, accuracy), "## Commands\n", "```", *lines, "```"]
    write_text(args.out / "ablation.md", "\n".join(text) + "\n")
    report = {"results": results, "accuracy": accuracy, "commands": lines}
    write_text(args.out / "ablation.json", json.dumps(report, indent=2, default=str))
    print(f"report: {args.out / 'ablation.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
