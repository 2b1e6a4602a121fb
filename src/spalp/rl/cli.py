"""The ``spalp train`` and ``spalp evaluate`` sub-commands.

The main ``spalp`` command hooks them in with::

    sub = parser.add_subparsers(dest="command")
    add_train_parser(sub)
    add_evaluate_parser(sub)
    args = parser.parse_args()
    sys.exit(args.func(args))

Each handler returns an exit code: 0 on success, 2 on bad input (the message goes to stderr).
``spalp train`` prints the warnings about futile settings (:mod:`spalp.rl.preflight`) as
``spalp train: warning: ...`` before training, and the final evaluation when done; ``spalp
evaluate`` shows each test set's progress and prints the result.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from spalp.rl.config import ALGOS, TRAIN_ARGS
from spalp.rl.sac import TORCH_THREADS
from spalp.schema import OUT, flag_type

__all__ = ["add_evaluate_parser", "add_train_parser", "run_evaluate", "run_train"]


def _teachers() -> list[str]:
    """The registered teachers (:mod:`spalp.teachers.registry`), for the help text."""
    from spalp.teachers import available

    return available()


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
        help="train SAC or PPO (SB3, or PPO in JAX) with a curriculum teacher",
        description="Train a Stable-Baselines3 student (SAC, or PPO with --algo ppo), or PPO in "
        "JAX on the point mass (--algo jax-ppo, the jax extra), on ENV with "
        "a curriculum teacher; evaluates on the fixed test set every --eval-every steps and "
        "checkpoints after each evaluation.",
    )
    p.add_argument("env", help=f"training profile: {', '.join(_profiles())}")
    p.add_argument(
        "--teacher", required=True, help=f"the curriculum teacher: {', '.join(_teachers())}"
    )
    p.add_argument(
        "--reward-bound",
        type=_arg("reward_bound"),
        default=None,
        metavar="RB",
        help="SPALP's reward bound r_b in (-1, 0) (spalp only; default: the profile's, -0.1 "
        "for stump-tracks as in the SPALP paper)",
    )
    p.add_argument(
        "--algo", choices=(*ALGOS, "jax-ppo"), default=None,
        help="the student (default: the profile's, ppo for point-mass, sac otherwise; jax-ppo: "
        "PPO in JAX for point-mass, the jax extra)",
    )  # fmt: skip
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
    p.add_argument(
        "--vec-env", choices=("dummy", "subproc"), default="dummy",
        help="env workers in this process (dummy, default) or one process each (subproc)",
    )  # fmt: skip
    p.add_argument(
        "--torch-threads", type=flag_type(TORCH_THREADS, "torch_threads"), default=1,
        metavar="N", help="torch threads while training (default 1: faster for these small "
        "networks, and fair to other runs on the machine)",
    )  # fmt: skip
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
    p.add_argument("--no-progress", action="store_true", help="no per-test-set progress")
    p.set_defaults(func=run_evaluate)
    return p


@contextmanager
def _printed_setup_warnings(command: str) -> Iterator[None]:
    """Print each :class:`~spalp.rl.preflight.TrainingSetupWarning` as ``spalp CMD: warning: ...``.

    Other warnings are shown as Python shows them.
    """
    from spalp.rl.preflight import TrainingSetupWarning

    with warnings.catch_warnings():
        warnings.simplefilter("always", TrainingSetupWarning)
        show = warnings.showwarning

        def showwarning(message: Any, category: type[Warning], *args: Any, **kw: Any) -> None:
            if issubclass(category, TrainingSetupWarning):
                print(f"spalp {command}: warning: {message}", file=sys.stderr, flush=True)
            else:
                show(message, category, *args, **kw)

        warnings.showwarning = showwarning
        yield


def run_train(args: argparse.Namespace) -> int:
    """Handler of ``spalp train``: train, then print the final evaluation and the run directory."""
    from spalp.rl.reevaluate import last_evaluation
    from spalp.rl.train import train

    try:
        with _printed_setup_warnings("train"):
            run_dir = train(
                args.env,
                args.teacher,
                steps=args.steps,
                eval_every=args.eval_every,
                n_envs=args.n_envs,
                seed=args.seed,
                out=args.out,
                reward_bound=args.reward_bound,
                algo=args.algo,
                config=args.config,
                resume=args.resume,
                vec_env=args.vec_env,
                progress=not args.no_progress,
                torch_threads=args.torch_threads,
            )
    except (ValueError, FileNotFoundError) as exc:
        print(f"spalp train: error: {exc}", file=sys.stderr)
        return 2
    final = last_evaluation(run_dir)
    if final is not None:
        print(f"final evaluation (step {final[0]}): {final[1]}")
    print(f"run directory: {run_dir}")
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    """Handler of ``spalp evaluate``: progress per test set (stderr), then the result line."""
    from spalp.rl.reevaluate import evaluate_run

    progress = not args.no_progress
    if progress:
        print(f"evaluating the newest checkpoint of {args.run_dir}", file=sys.stderr, flush=True)
    try:
        step, result = evaluate_run(args.run_dir, n_tasks=args.n_tasks, progress=progress)
    except (ValueError, FileNotFoundError) as exc:
        print(f"spalp evaluate: error: {exc}", file=sys.stderr)
        return 2
    print(f"step {step} (newest checkpoint): {result.summary()}")
    return 0
