"""DAgger rounds for the navigation policy: drive it, let the expert label where it went,
train it again on the trajectories plus those states, and evaluate each round beside the
policy it started from (``pano_policy/training/dagger.py`` says why).

    python pipelines/dagger.py --env house1 [--rounds 1] [--rollouts 1400] [--episodes 400]

Needs the environment's datasets and its three trained models under ``--models``
(``pano-policy train --model all --env ENV``; the goal checker is trained where it is missing).
A round ``r`` (under ``<out>/round-<r>/``):

1. ``rollouts/``: ``pano-policy eval --goals train --variant loc`` with the previous round's
   policy (round 1: the models under ``--models``), ``--rollouts`` episodes of seed ``r``,
   each ended by LOC within ``--stop-radius`` of its goal (default 0.2 m,
   ``dagger.STOP_RADIUS``: inside the 0.5 m success radius, so the policy drives, and is
   labelled, closer in).
   ``--unstick-turns N`` gives the navigator of the rollouts and of every evaluation (round
   0's included) ``pano-policy eval --unstick-turns N``.
2. ``visits/``: each pose where the policy chose an action, labelled by the expert, its frame
   rendered and embedded by the autoencoder.
3. ``models/pano/<env>-pano_nav``: the policy trained on the trajectories and the visits of
   rounds 1..r, beside links to the autoencoder and goal checker it started with.
4. ``eval/``: that policy, LOC and no-LOC, on the test episodes every round shares (round 0's,
   evaluated under ``--evals``). ``--approach`` adds a no-LOC run with ``pano-policy eval
   --approach`` to every round, round 0's included (pano's final approach, not the paper's);
   ``--approach-from X``, ``--guard`` and ``--unstick-drive N`` give that run ``pano-policy
   eval``'s flags of the same names.
   ``--evaluate last`` evaluates the last round only (each round's evaluations cost about
   what its rollouts do); the report gives every round's policy accuracy either way.

Every step finds its output when it is there, so a stopped run started again goes on from
where it was. Longer than a shell allows? ``nohup python pipelines/dagger.py --env house1 >
dagger.log 2>&1 &`` and ``tail -f dagger.log``. The report goes to ``<out>/dagger.md`` with
``dagger.json``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from pano_dataset.build.config import default_workers, lerobot_home
from pano_dataset.errors import PanoError
from pano_policy.cli import main as policy_main
from pano_policy.evaluation.agents import AgentSpec
from pano_policy.evaluation.harness import WorldArgs
from pano_policy.evaluation.report import markdown_table, write_text
from pano_policy.evaluation.run import EvalRequest, episode_set, eval_home
from pano_policy.navigator.navigator import NavigatorConfig
from pano_policy.training import dagger
from pano_policy.training.run import METRICS, Request, load_autoencoder, models_home, train

VARIANTS = ("loc", "no-loc")
PREFIX = "pano"  # the datasets' repo-id prefix, which names the model folders


def model_folder(models: Path, env: str, type_name: str) -> Path:
    return models / PREFIX / f"{env}-{type_name}"


def policy(argv: list[str], log: list[str]) -> None:
    """Run a ``pano-policy`` command (resumable: up to date when its output is there)."""
    line = f"pano-policy {shlex.join(argv)}"
    print(f"== {line}", file=sys.stderr, flush=True)
    if policy_main(argv) != 0:
        sys.exit(f"dagger: `{line}` failed")
    log.append(line)


def run_folder(evals: Path, env: str, variant: str, config: tuple = ()) -> Path:
    return evals / env / AgentSpec("navigator", variant, config=config).tag()


def navigator_config(args: argparse.Namespace) -> tuple:
    """The overrides of the navigator's defaults every run of the pipeline gets."""
    return (("unstick_turns", args.unstick_turns),) if args.unstick_turns else ()


def evaluated(args: argparse.Namespace, r: int, folder: Path) -> Path | None:
    """Where round ``r``'s evaluations go, or None where ``--evaluate`` skips it."""
    return folder if args.evaluate == "every" or r == args.rounds else None


def flags(config: tuple) -> list[str]:
    """The ``pano-policy eval`` flags that give the navigator ``config``'s overrides (a
    ``True`` one is a switch)."""
    return [f"--{name.replace('_', '-')}" + ("" if value is True else f"={value:g}")
            for name, value in config]


def evaluations(args: argparse.Namespace) -> list[tuple[str, str, tuple]]:
    """Each round's evaluations on the test episodes: (the report's name for it, the
    navigator's variant, its overrides in the order ``pano-policy eval`` puts them)."""
    nav = navigator_config(args)
    runs = [(variant, variant, nav) for variant in VARIANTS]
    if args.approach:
        final = (("unstick_drive", args.unstick_drive),) if args.unstick_drive else ()
        final += (("approach", True),)
        final += (() if args.approach_from is None
                  else (("approach_from", args.approach_from),))
        final += (("guard", True),) if args.guard else ()
        name = ("no-loc, approach"
                + ("" if args.approach_from is None else f" from {args.approach_from:g}")
                + (", guard" if args.guard else "")
                + (f", unstick drive {args.unstick_drive}" if args.unstick_drive else ""))
        runs.append((name, "no-loc", nav + final))
    return runs


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", required=True)
    p.add_argument("--rounds", type=int, default=1, help="DAgger rounds (default 1)")
    p.add_argument("--rollouts", type=int, default=1400,
                   help="policy rollouts per round (default 1,400: the default datasets' "
                        "trajectory count)")
    p.add_argument("--stop-radius", type=float, default=dagger.STOP_RADIUS,
                   help="metres: the rollouts end within this distance of their goal "
                        f"(default {dagger.STOP_RADIUS:g}; the success radius is "
                        f"{NavigatorConfig.loc_radius:g})")
    p.add_argument("--unstick-turns", type=int, default=0,
                   help="the navigator's --unstick-turns in the rollouts and every evaluation "
                        "(default 0: argmax throughout)")
    p.add_argument("--approach", action="store_true",
                   help="evaluate every round's no-LOC navigator with --approach too (pano's "
                        "final approach, not the paper's)")
    p.add_argument("--approach-from", type=float,
                   help="the --approach runs' pano-policy eval --approach-from (default: its "
                        "own)")
    p.add_argument("--guard", action="store_true",
                   help="the --approach runs with pano-policy eval --guard too")
    p.add_argument("--unstick-drive", type=int,
                   help="the --approach runs' pano-policy eval --unstick-drive (default: none)")
    p.add_argument("--evaluate", choices=("every", "last"), default="every",
                   help="whose navigator is evaluated on the test episodes: every round's, "
                        "round 0's included (default), or the last round's only")
    p.add_argument("--episodes", type=int, default=400, help="test episodes (default 400)")
    p.add_argument("--preset", default="default", help="tiny, default or paper")
    p.add_argument("--workers", type=int, help="evaluation workers (default: every core)")
    p.add_argument("--max-steps", type=int, help="step limit per episode (rollouts and tests)")
    p.add_argument("--data", type=Path, default=lerobot_home() / "pano")
    p.add_argument("--models", type=Path, default=models_home(),
                   help="the models round 1 starts from")
    p.add_argument("--evals", type=Path, default=eval_home(),
                   help="where the starting models' evaluation is (or goes)")
    p.add_argument("--out", type=Path, default=Path("dagger"), help="rounds and report")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.rounds < 1 or args.rollouts < 1:
        p.error("--rounds and --rollouts must be at least 1")
    if not args.stop_radius > 0:
        p.error(f"--stop-radius must be a positive number of metres, got {args.stop_radius}")
    if args.unstick_turns < 0:
        p.error(f"--unstick-turns must be at least 0, got {args.unstick_turns}")
    if ((args.guard or args.approach_from is not None or args.unstick_drive is not None)
            and not args.approach):
        p.error("--guard, --approach-from and --unstick-drive modify the --approach runs: add "
                "--approach")
    for _, _, config in evaluations(args):
        try:
            NavigatorConfig(**dict(config))
        except PanoError as error:
            p.error(str(error))
    for name in ("workers", "max_steps"):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}")
    # the report's commands: this one (which also labels the visits and trains each round's
    # policy), then each pano-policy step it ran
    env, out = args.env, args.out.resolve()
    log = [shlex.join(["python", "pipelines/dagger.py",
                       *(sys.argv[1:] if argv is None else argv)])]
    common = ["--env", env, "--data", str(args.data)]
    quiet = ["--no-progress"] if args.no_progress else []
    evals = ["--workers", str(args.workers)] if args.workers is not None else []
    evals += ["--max-steps", str(args.max_steps)] if args.max_steps is not None else []
    # overrides of the navigator's defaults name the results folders (AgentSpec.tag), in the
    # order pano-policy eval puts them
    nav = navigator_config(args)
    policy(["train", "--model", "all", *common, "--preset", args.preset, "--out",
            str(args.models), *quiet], log)
    # the test episodes every round shares, made here (under --evals) when none is there yet
    world, visits = WorldArgs(args.data, env).open(), []
    test_file, _ = episode_set(EvalRequest(env, args.data, out=args.evals,
                                           episodes=args.episodes, step_limit=args.max_steps,
                                           progress=not args.no_progress), world)
    rows = {0: {"models": args.models, "evals": evaluated(args, 0, args.evals), "visits": 0}}
    for _, variant, config in evaluations(args) if rows[0]["evals"] else ():
        policy(["eval", *common, "--models", str(args.models), "--out", str(args.evals),
                "--episodes", str(args.episodes), "--variant", variant, *evals, *flags(config),
                *quiet], log)
    autoencoder_folder = model_folder(args.models, env, "pano_autoencoder")
    autoencoder, autoencoder_sha256 = load_autoencoder(autoencoder_folder)
    stop = (() if args.stop_radius == NavigatorConfig.loc_radius
            else (("loc_radius", args.stop_radius),))
    for r in range(1, args.rounds + 1):
        here, before = out / f"round-{r}", rows[r - 1]["models"]
        rollouts = here / "rollouts"
        policy(["eval", *common, "--models", str(before), "--out", str(rollouts), "--goals",
                "train", "--episodes", str(args.rollouts), "--seed", str(r), "--variant",
                "loc", *flags(stop + nav), *evals, *quiet], log)
        print(f"== round {r}: label, render and embed the visits", file=sys.stderr, flush=True)
        visits.append(here / "visits")
        episode_file = EvalRequest(env, args.data, out=rollouts, episodes=args.rollouts,
                                   goals="train", seed=r,
                                   step_limit=args.max_steps).default_episode_file()
        dagger.collect(visits[-1], run_folder(rollouts, env, "loc", stop + nav), episode_file,
                       world, autoencoder, autoencoder_sha256, not args.no_progress,
                       default_workers() if args.workers is None else args.workers)
        models = here / "models"
        for type_name in ("pano_autoencoder", "pano_goal_checker"):
            link = model_folder(models, env, type_name)
            if not link.exists():
                link.parent.mkdir(parents=True, exist_ok=True)
                link.symlink_to(model_folder(args.models, env, type_name).resolve())
        request = Request(model="nav", env=env, data=args.data, out=models, preset=args.preset,
                          autoencoder=autoencoder_folder, dagger=tuple(visits),
                          progress=not args.no_progress,
                          command=f"{log[0]}  # round {r}")
        print(f"== round {r}: train the policy on the trajectories and {len(visits)} "
              "round(s) of visits", file=sys.stderr, flush=True)
        train(request)
        rows[r] = {"models": models, "evals": evaluated(args, r, here / "eval")}
        for _, variant, config in evaluations(args) if rows[r]["evals"] else ():
            policy(["eval", *common, "--models", str(models), "--out", str(here / "eval"),
                    "--episode-file", str(test_file), "--variant", variant, *evals,
                    *flags(config), *quiet], log)
        rows[r]["visits"] = sum(dagger.load(v, autoencoder_sha256).meta["visits"]
                                for v in visits)
    report(args, rows, log)
    return 0


def report(args: argparse.Namespace, rows: dict[int, dict], log: list[str]) -> None:
    """``dagger.md`` and ``dagger.json``: per round the policy's accuracy and the navigator."""
    env, results, table = args.env, {}, []
    lines = ["| round | visits trained on | policy accuracy (test goals) |", "|---|---|---|"]
    for r, row in rows.items():
        nav = json.loads((model_folder(row["models"], env, "pano_nav") / METRICS).read_text())
        runs = evaluations(args) if row["evals"] else []
        results[r] = {name: json.loads((run_folder(row["evals"], env, variant, config)
                                        / "results.json").read_text())
                      for name, variant, config in runs}
        results[r]["policy_accuracy"] = nav["test"]["test_accuracy"]
        lines.append(f"| {r} | {row['visits']:,} | {nav['test']['test_accuracy']:.3f} |")
        table += [(f"round {r}, {name}", results[r][name]["summary"]) for name, _, _ in runs]
    text = [f"# DAgger, {env}, preset {args.preset}\n",
            f"Round 0 is the policy trained on the expert trajectories alone; round r adds the "
            f"states the policy of round r - 1 reached in {args.rollouts} rollouts to training "
            f"goals (LOC saying done within {args.stop_radius:g} m of the goal), labelled by "
            "the expert. Every round on the same test episodes; 95 % intervals bootstrapped by "
            "goal."
            + (f" The navigator draws its actions from the policy's softmax after "
               f"{args.unstick_turns} turns in place in a row (--unstick-turns)."
               if args.unstick_turns else "")
            + (" The no-loc, approach rows add pano's final approach to the no-LOC navigator "
               "(--approach, not the paper's; docs/evaluation.md)"
               + ("" if args.approach_from is None
                  else f", driving after checks of a mean over {args.approach_from:g}")
               + (" and the depth guard (--guard)" if args.guard else "")
               + (f", and looking around and driving up to {args.unstick_drive} steps the "
                  "clear way after the turns in place (--unstick-drive)"
                  if args.unstick_drive else "") + "."
               if args.approach else "")
            + (f" Only round {args.rounds}'s navigator was evaluated (--evaluate last)."
               if args.evaluate == "last" else "")
            + "\n", *lines, "", markdown_table(table, env),
            "## Commands\n", "```", *log, "```"]
    write_text(args.out / "dagger.md", "\n".join(text) + "\n")
    write_text(args.out / "dagger.json", json.dumps({"results": results, "commands": log},
                                                    indent=2, default=str))
    print(f"report: {args.out / 'dagger.md'}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
