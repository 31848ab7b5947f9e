"""``pano-policy``: train the paper's three networks on the datasets ``pano-dataset`` built,
and evaluate the navigator (or any agent) in the environment.

User mistakes raise ``PanoError``: one line, exit code 2, before any work starts.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path

from pano_dataset.build.config import default_workers
from pano_dataset.errors import PanoError

MODELS = ["autoencoder", "nav", "goal_checker", "all"]


def cmd_train(args: argparse.Namespace) -> int:
    from pano_dataset.build.config import lerobot_home
    from pano_policy.training.run import Request, models_home, train

    request = Request(
        model=args.model, env=args.env, data=Path(args.data or lerobot_home() / "pano"),
        out=Path(args.out or models_home()), preset=args.preset, variant=args.variant,
        split=args.split, epochs=args.epochs, batch_size=args.batch_size,
        learning_rate=args.lr, lr_schedule=args.lr_schedule, seed=args.seed, device=args.device,
        progress=not args.no_progress,
        autoencoder=Path(args.autoencoder) if args.autoencoder else None,
        encoder_layers=args.encoder_layers, compression=args.compression,
        command=args.command_line)
    train(request)
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    from pano_dataset.build.config import lerobot_home
    from pano_policy.evaluation.agents import AgentSpec
    from pano_policy.evaluation.run import EvalRequest, eval_home, evaluate
    from pano_policy.training.run import models_home

    spec = AgentSpec(name=args.agent, variant=args.variant,
                     models=Path(args.models or models_home()),
                     policy=Path(args.policy) if args.policy else None,
                     policy_variant=args.policy_variant, seed=args.seed,
                     config=tuple((k, v) for k, v in (("check_trigger", args.check_trigger),
                                                      ("check_accept", args.check_accept),
                                                      ("loc_radius", args.loc_radius),
                                                      ("unstick_turns", args.unstick_turns),
                                                      ("unstick_drive", args.unstick_drive),
                                                      ("approach", args.approach or None),
                                                      ("approach_from", args.approach_from),
                                                      ("guard", args.guard or None))
                                  if v is not None))
    request = EvalRequest(
        env=args.env, data=Path(args.data or lerobot_home() / "pano"), agent=spec,
        out=Path(args.out or eval_home()), episodes=args.episodes, goals=args.goals,
        episode_file=Path(args.episode_file) if args.episode_file else None, seed=args.seed,
        step_limit=args.max_steps,
        workers=default_workers() if args.workers is None else args.workers,
        renderer=args.renderer, progress=not args.no_progress, overwrite=args.overwrite,
        command=args.command_line)
    evaluate(request)
    return 0


def cmd_baseline_train(args: argparse.Namespace) -> int:
    from pano_dataset.build.config import lerobot_home
    from pano_policy.baselines.rl.envs import WorldSpec
    from pano_policy.baselines.rl.train import TrainRequest, train
    from pano_policy.training.run import models_home

    world = WorldSpec(args.env, Path(args.data or lerobot_home() / "pano"), args.resolution,
                      args.renderer)
    train(TrainRequest(
        method=args.method, world=world, out=Path(args.out or models_home()), steps=args.steps,
        seed=args.seed, envs=default_workers() if args.envs is None else args.envs,
        checkpoint_every=args.checkpoint_every, eval_every=args.eval_every,
        eval_episodes=args.eval_episodes, eval_max_steps=args.eval_max_steps,
        collisions=args.collisions, progress=not args.no_progress))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pano-policy", description=__doc__.splitlines()[0])
    parser.add_argument("--debug", action="store_true",
                        help="show tracebacks for user errors too (also PANO_DEBUG=1)")
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train a model (or all three) on an environment's datasets")
    t.add_argument("--model", required=True, choices=MODELS,
                   help="which network; 'all' trains the autoencoder, the policy and the goal "
                        "checker in that order")
    t.add_argument("--env", required=True, help="the environment the datasets were built for")
    t.add_argument("--data", help="folder holding the <env>-<kind> dataset roots (default: "
                                  "$HF_LEROBOT_HOME/pano, where pano-dataset build writes)")
    t.add_argument("--out", help="models root (default: $PANO_MODELS_HOME, else "
                                 "~/.cache/pano/models); a model goes to <out>/<prefix>/<name>")
    t.add_argument("--preset", default="default", help="tiny, default or paper (epochs, batch "
                                                        "sizes, encoder layers)")
    t.add_argument("--variant", help="pano_nav ablation (default 5h8g): 1h1g, 5h1g, 5h8g2s, "
                                     "5h8g-conv, 15h8g-conv, 25h8g-conv, 15h8g-lstm, 5h8g-done")
    t.add_argument("--split", default="goal", help="goal (the datasets' own: test goals never "
                                                   "seen) or paper (random, as the paper)")
    t.add_argument("--autoencoder", help="the autoencoder folder to embed with (default: the "
                                         "one trained for --env under --out)")
    t.add_argument("--encoder-layers", type=int,
                   help="autoencoder: stride-2 layers (default: the preset's, the paper's 6; "
                        "the resolution must divide by 2^N)")
    t.add_argument("--compression", type=int,
                   help="autoencoder: input numbers per latent number (default 64, the "
                        "paper's)")
    t.add_argument("--epochs", type=int, help="override the preset's epochs")
    t.add_argument("--batch-size", type=int, help="override the preset's batch size")
    t.add_argument("--lr", type=float, help="override the learning rate (the paper's 1e-3)")
    t.add_argument("--lr-schedule", help="override the preset's learning-rate schedule: "
                                         "constant (the paper's) or cosine (down half a "
                                         "cosine towards 0 at the end)")
    t.add_argument("--seed", type=int, default=0, help="seed of every random choice")
    t.add_argument("--device", default="auto", help="auto (a GPU where there is one), cpu, cuda")
    t.add_argument("--no-progress", action="store_true", help="no progress bars")
    t.set_defaults(func=cmd_train)

    e = sub.add_parser("eval", help="evaluate an agent (the navigator by default) on an "
                                    "environment's episodes: Success, SPL, OOR, plots")
    e.add_argument("--env", required=True, help="the environment (its datasets give the scene, "
                                                "robot, resolution and goal set)")
    e.add_argument("--agent", default="navigator",
                   help="navigator (default), expert, random, lerobot (any LeRobot policy "
                        "folder, with --policy), ppo, actor-critic or dfp (a pano-policy baseline "
                        "train run under --models, or --policy RUN_FOLDER)")
    e.add_argument("--variant", help="the navigator's goal check: no-loc (default: the learned "
                                     "goal checker), loc (the true position), policy-done")
    e.add_argument("--policy-variant", help="the pano_nav ablation the navigator drives with "
                                            "(default 5h8g; 5h8g-done for policy-done)")
    e.add_argument("--check-trigger", type=float,
                   help="navigator: P(at goal) that starts a 360° check (default 0.99, the "
                        "paper's)")
    e.add_argument("--check-accept", type=float,
                   help="navigator: mean P(at goal) over the check that says done (default "
                        "0.9, the paper's)")
    e.add_argument("--loc-radius", type=float,
                   help="navigator, loc: metres from the goal within which it says done "
                        "(default 0.5, the success radius)")
    e.add_argument("--unstick-turns", type=int,
                   help="navigator: after this many turns in place in a row the policy's "
                        "actions are drawn from its softmax until it drives forward (default 0: "
                        "argmax throughout, the paper's)")
    e.add_argument("--unstick-drive", type=int,
                   help="navigator, --unstick-turns: instead of the softmax draw, look around "
                        "(in no-loc a 360° check) and drive up to this many steps the clear way "
                        "nearest the heading (default 0: the draw; pano's, not the paper's)")
    e.add_argument("--approach", action="store_true",
                   help="navigator, no-loc: after a 360° check drive to where the goal views' "
                        "depth puts the goal, then say done (accepted) or check again "
                        "(pano's, not the paper's)")
    e.add_argument("--approach-from", type=float,
                   help="navigator, --approach: mean P(at goal) over which a declined check "
                        "still approaches and checks again, or says done where its match puts "
                        "the robot at the goal (default 0.5)")
    e.add_argument("--guard", action="store_true",
                   help="navigator: turn instead of a forward that the current depth frame "
                        "shows blocked (pano's, not the paper's)")
    e.add_argument("--models", help="models root (default: $PANO_MODELS_HOME, else "
                                    "~/.cache/pano/models)")
    e.add_argument("--policy", help="a LeRobot policy folder, for --agent lerobot")
    e.add_argument("--data", help="folder holding the <env>-<kind> dataset roots (default: "
                                  "$HF_LEROBOT_HOME/pano)")
    e.add_argument("--episodes", type=int, default=400, help="start-goal pairs (default 400)")
    e.add_argument("--goals", default="fresh", help="fresh (new goal locations, the default), "
                                                    "test (the goal set's test goals) or train "
                                                    "(its training goals)")
    e.add_argument("--episode-file", help="a pano episode file (json.gz) to use instead")
    e.add_argument("--max-steps", type=int, help="step limit per episode (default: 500 in the "
                                                 "houses, 2000 in the areas)")
    e.add_argument("--out", help="results root (default: $PANO_EVAL_HOME, else "
                                 "~/.cache/pano/eval)")
    e.add_argument("--workers", type=int, help="worker processes (default: every core)")
    e.add_argument("--seed", type=int, default=0, help="seed of the episodes (and of the random "
                                                       "agent's and --unstick-turns' draws)")
    e.add_argument("--renderer", default="auto", help="auto, tiny or egl")
    e.add_argument("--overwrite", action="store_true",
                   help="replace a results folder that holds another run")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.set_defaults(func=cmd_eval)

    b = sub.add_parser("baseline", help="the paper's RL comparison methods (docs/baselines.md)")
    bsub = b.add_subparsers(dest="baseline_command", required=True)
    bt = bsub.add_parser("train", help="train an RL baseline in the environment (resumable); "
                                       "evaluate it with pano-policy eval --agent METHOD")
    bt.add_argument("--method", required=True,
                    help="ppo (RecurrentPPO after Habitat's PointNav baseline), actor-critic "
                         "(A2C, Zhu et al.'s target-driven siamese actor-critic) or dfp "
                         "(direct future prediction)")
    bt.add_argument("--env", required=True, help="a built-in environment or a scene file")
    bt.add_argument("--steps", type=int, default=1_000_000,
                    help="budget in frames (default 1M; the paper's: 20M); a larger one "
                         "continues a finished run")
    bt.add_argument("--out", help="models root (default: $PANO_MODELS_HOME, else "
                                  "~/.cache/pano/models); the run goes to "
                                  "<out>/pano/<env>-<method>")
    bt.add_argument("--data", help="folder of the <env>-<kind> datasets, whose scene, robot and "
                                   "resolution are trained at when built (default: "
                                   "$HF_LEROBOT_HOME/pano)")
    bt.add_argument("--resolution", type=int, help="frame size without datasets (default 64)")
    bt.add_argument("--seed", type=int, default=0, help="seed of the model and the episodes")
    bt.add_argument("--envs", type=int, help="env worker processes (default: every core)")
    bt.add_argument("--checkpoint-every", type=int, default=50_000, help="frames between "
                                                                         "checkpoints")
    bt.add_argument("--eval-every", type=int, default=50_000,
                    help="frames between the learning curve's points")
    bt.add_argument("--eval-episodes", type=int, default=10,
                    help="held-out episodes per curve point (default 10)")
    bt.add_argument("--eval-max-steps", type=int,
                    help="step limit of the held-out episodes (default: the evaluation's, "
                         "from the map's size)")
    bt.add_argument("--collisions", default="block",
                    help="in training episodes a collision blocks the move and the episode goes "
                         "on (block, Habitat's rule, the default) or ends it (end, the "
                         "evaluation's rule)")
    bt.add_argument("--renderer", default="auto", help="auto, tiny or egl")
    bt.add_argument("--no-progress", action="store_true", help="no progress bar")
    bt.set_defaults(func=cmd_baseline_train)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)
    # what a model card and results.json record: the command as run, from a shell or a pipeline
    args.command_line = shlex.join(["pano-policy", *argv])
    debug = args.debug or os.environ.get("PANO_DEBUG") == "1"
    try:
        return args.func(args)
    except PanoError as exc:
        if debug:
            raise
        print(f"pano-policy: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        kept = {"eval": "finished episodes are kept",
                "baseline": "the last checkpoint is kept"}.get(args.command,
                                                               "the last finished epoch is kept")
        print(f"pano-policy: interrupted ({kept}: the same command resumes)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
