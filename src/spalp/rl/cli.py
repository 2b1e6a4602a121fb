"""The ``spalp train`` and ``spalp evaluate`` sub-commands.

The main ``spalp`` command hooks them in with::

    sub = parser.add_subparsers(dest="command")
    add_train_parser(sub)
    add_evaluate_parser(sub)
    args = parser.parse_args()
    sys.exit(args.func(args))

Each handler returns an exit code: 0 on success, 2 on bad input (the message goes to stderr).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from spalp.rl.config import TRAIN_ARGS
from spalp.schema import OUT, flag_type

__all__ = ["add_evaluate_parser", "add_train_parser", "run_evaluate", "run_train"]

TEACHERS = ("random", "alp-gmm", "spalp")


def _profiles() -> list[str]:
    from spalp.rl.profiles import PROFILES

    return sorted(PROFILES)


def _arg(key: str) -> Any:
    """The argparse type of ``--<key>``: the same checks as the config files (TRAIN_ARGS)."""
    return flag_type(TRAIN_ARGS[key], key)


def add_train_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``train ENV --teacher T --steps N --eval-every E ...`` to argparse ``subparsers``."""
    p = subparsers.add_parser(
        "train",
        help="train SAC with a curriculum teacher",
        description="Train Stable-Baselines3 SAC on ENV with a curriculum teacher; evaluates on "
        "the fixed test set every --eval-every steps and checkpoints after each evaluation.",
    )
    p.add_argument("env", help=f"training profile: {', '.join(_profiles())}")
    p.add_argument("--teacher", required=True, help=f"one of {', '.join(TEACHERS)}")
    p.add_argument(
        "--reward-bound",
        type=_arg("reward_bound"),
        default=None,
        metavar="RB",
        help="SPALP's reward bound r_b in (-1, 0) (spalp only; default: the profile's, -0.1 "
        "for stump-tracks as in the SPALP paper)",
    )
    p.add_argument("--steps", type=_arg("steps"), required=True, help="total env steps of the run")
    p.add_argument(
        "--eval-every", type=_arg("eval_every"), required=True,
        help="env steps between evaluations",
    )  # fmt: skip
    p.add_argument("--n-envs", type=_arg("n_envs"), default=1, help="env workers (default 1)")
    p.add_argument("--seed", type=_arg("seed"), default=0, help="seed (default 0)")
    p.add_argument("--out", type=flag_type(OUT, "out"), required=True, help="run directory")
    p.add_argument("--config", default=None, help="TOML / YAML / JSON config file")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--vec-env", choices=("dummy", "subproc"), default="dummy")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_train)
    return p


def add_evaluate_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``evaluate RUN_DIR [--n-tasks N]`` to an argparse subparsers object."""
    p = subparsers.add_parser(
        "evaluate",
        help="re-run the test set on a run's saved model",
        description="Evaluate the newest checkpoint of RUN_DIR on the test set; the row is "
        "appended to RUN_DIR/reevaluation.csv.",
    )
    p.add_argument("run_dir", help="a directory written by 'spalp train'")
    p.add_argument("--n-tasks", type=_arg("n_tasks"), default=None, help="first N test tasks only")
    p.set_defaults(func=run_evaluate)
    return p


def run_train(args: argparse.Namespace) -> int:
    """Handler of ``spalp train``."""
    from spalp.rl.train import train

    try:
        run_dir = train(
            args.env,
            args.teacher,
            steps=args.steps,
            eval_every=args.eval_every,
            n_envs=args.n_envs,
            seed=args.seed,
            out=args.out,
            reward_bound=args.reward_bound,
            config=args.config,
            resume=args.resume,
            vec_env=args.vec_env,
            progress=not args.no_progress,
        )
    except (ValueError, FileNotFoundError) as exc:
        print(f"spalp train: error: {exc}", file=sys.stderr)
        return 2
    print(f"run directory: {run_dir}")
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    """Handler of ``spalp evaluate``."""
    from spalp.rl.train import evaluate

    try:
        result = evaluate(args.run_dir, n_tasks=args.n_tasks)
    except (ValueError, FileNotFoundError) as exc:
        print(f"spalp evaluate: error: {exc}", file=sys.stderr)
        return 2
    n = int(result.mastered.sum())
    print(
        f"{result.percent_mastered:.1f}% mastered ({n}/{result.mastered.size} test tasks), "
        f"mean return {result.returns.mean():.1f}"
    )
    return 0
