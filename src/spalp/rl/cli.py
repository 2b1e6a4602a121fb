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
from spalp.rl.wandb_log import PROJECT, WANDB_MODES
from spalp.schema import OUT, Field, flag_type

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


def _task_flag(text: str) -> tuple[str, float, float]:
    """The argparse type of ``--task NAME=LOW:HIGH``."""
    from spalp.rl.gym_profiles import parse_task

    try:
        return parse_task(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _range_flag(text: str) -> tuple[float, float]:
    """The argparse type of ``--return-range LOW:HIGH``."""
    from spalp.rl.gym_profiles import parse_range

    try:
        return parse_range(text, "--return-range")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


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
    p.add_argument(
        "env", nargs="?", default=None,
        help=f"training profile ({', '.join(_profiles())}) or gym:<ID>, any registered "
        "Gymnasium env with --task (default: the config's [env] id)",
    )  # fmt: skip
    g = p.add_argument_group("gym:<ID> envs")
    g.add_argument(
        "--task", action="append", type=_task_flag, default=None, metavar="NAME=LOW:HIGH",
        help="one task dimension: an attribute of env.unwrapped set at every reset, with its "
        "range (repeat for more)",
    )  # fmt: skip
    g.add_argument(
        "--threshold", type=flag_type(Field(float), "threshold"), default=None,
        help="a test task is mastered when its return is above this (default: none; the "
        "evaluation reports the mean test return)",
    )  # fmt: skip
    g.add_argument(
        "--test-set", default=None, metavar="FILE",
        help='test-set JSON file {"tasks": [[...], ...]} (default: 50 tasks drawn uniformly '
        "with a fixed seed); the run records its tasks in test_set.json",
    )  # fmt: skip
    g.add_argument(
        "--return-range", type=_range_flag, default=None, metavar="LOW:HIGH",
        help="episode returns mapped to teacher rewards 0 and 1 (ALP-GMM, SPALP; default: raw "
        "returns)",
    )  # fmt: skip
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
    _add_wandb_flags(p)
    p.set_defaults(func=run_train)
    return p


def _add_wandb_flags(p: argparse.ArgumentParser) -> None:
    """``--wandb``, ``--wandb-project NAME``, ``--wandb-mode MODE`` (:mod:`spalp.rl.wandb_log`)."""
    w = p.add_argument_group("experiment tracking (the wandb extra; SB3 students)")
    w.add_argument(
        "--wandb", action="store_true",
        help="log the run to Weights & Biases: SB3's logger scalars (rollout/, train/, "
        "teacher/, eval/), the run's settings as its config, files in OUT/wandb; --resume "
        "continues the same wandb run",
    )  # fmt: skip
    w.add_argument(
        "--wandb-project", type=flag_type(PROJECT, "wandb_project"), default=None,
        metavar="NAME", help="the wandb project (default: spalp)",
    )  # fmt: skip
    w.add_argument(
        "--wandb-mode", choices=WANDB_MODES, default=None,
        help="wandb's mode (default: wandb's own, WANDB_MODE or online)",
    )  # fmt: skip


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
    from spalp.rl.gym_profiles import resolve_profile
    from spalp.rl.reevaluate import last_evaluation
    from spalp.rl.train import train

    try:
        profile = resolve_profile(
            args.env, tasks=args.task, threshold=args.threshold, test_set=args.test_set,
            return_range=args.return_range, config=args.config, out=args.out,
            resume=args.resume, algo=args.algo,
        )  # fmt: skip
        with _printed_setup_warnings("train"):
            run_dir = train(
                profile,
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
                wandb=args.wandb,
                wandb_project=args.wandb_project,
                wandb_mode=args.wandb_mode,
            )
    except (ValueError, FileNotFoundError, ImportError) as exc:  # ImportError: a missing extra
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
