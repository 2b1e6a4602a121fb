"""The ``spalp`` command line: toy runs, the Table 1 reproduction, plots, RL training."""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path

__all__ = ["build_parser", "main"]


def _cmd_toy(args: argparse.Namespace) -> int:
    from spalp.experiments import toy  # noqa: F401  (registers the run kind)
    from spalp.experiments.config import check_specs, load_config, merge_toy_config, toy_specs
    from spalp.experiments.sweep import aggregate, markdown_table, run_sweep

    file_cfg = load_config(args.config) if args.config else {}
    flags = {
        "teacher": args.teacher,
        "reward_bound": args.reward_bound,
        "dims": args.dims,
        "cubes": args.cubes,
        "growth": args.growth,
        "transfer": args.transfer,
        "unlock": args.unlock,
        "episodes": args.episodes,
        "seeds": args.seeds,
        "out": args.out,
        "jobs": args.jobs,
    }
    cfg = merge_toy_config(file_cfg, flags)
    if cfg["out"] is None:
        raise ValueError("give an output directory with --out (or 'out' in the config file)")
    specs = toy_specs(cfg)
    check_specs(specs)
    result = run_sweep(specs, cfg["out"], jobs=cfg["jobs"], progress=not args.quiet)
    table = markdown_table(aggregate(result.summaries))
    Path(cfg["out"], "table.md").write_text(table, encoding="utf-8")
    print(table, end="")
    print(f"\n{len(result.summaries)} runs in {cfg['out']} ({result.skipped} already done)")
    return _report_failures(result)


def _report_failures(result) -> int:
    if not result.failures:
        return 0
    print(f"\n{len(result.failures)} run(s) failed:", file=sys.stderr)
    for spec, err in result.failures:
        print(f"  {spec.relpath}: {err}", file=sys.stderr)
    return 1


def _cmd_table1(args: argparse.Namespace) -> int:
    from spalp.experiments import toy  # noqa: F401
    from spalp.experiments.sweep import run_sweep
    from spalp.experiments.table1 import REWARD_BOUNDS, table1_specs, write_table1

    seeds, episodes, bounds = args.seeds, args.episodes, args.reward_bounds
    if args.quick:
        seeds = seeds or 2
        episodes = episodes or 10_000
        bounds = bounds or [-0.2, -0.4, -0.6]
    seeds = seeds or 3
    episodes = episodes or 40_000
    bounds = bounds or list(REWARD_BOUNDS)
    if seeds < 1 or episodes < 1:
        raise ValueError(f"need --seeds >= 1 and --episodes >= 1, got {seeds} and {episodes}")
    if any(not -1 < b < 0 for b in bounds):
        raise ValueError(f"reward bounds must lie in (-1, 0), got {bounds}")
    out = Path(args.out)
    specs = table1_specs(seeds=range(seeds), episodes=episodes, reward_bounds=bounds)
    start = time.perf_counter()
    result = run_sweep(specs, out, jobs=args.jobs, progress=not args.quiet)
    wall = time.perf_counter() - start
    command = "spalp " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv else None
    table = write_table1(out / "table1.md", result.summaries, command=command)
    print(table.read_text(encoding="utf-8"), end="")
    print(f"\n{len(result.summaries)} runs ({result.skipped} already done) in {wall:.0f} s")
    print(f"report: {table}")
    if not args.no_plots:
        figures = _plot(out)
        if figures:
            print(f"figures: {figures[0].parent}/ ({len(figures)} files)")
    return _report_failures(result)


def _plot(path: Path) -> list[Path]:
    try:
        from spalp.experiments.plots import plot_dir
    except ImportError as exc:
        print(f"(no figures: {exc}; install the 'plot' extra)", file=sys.stderr)
        return []
    return plot_dir(path)


def _cmd_results(args: argparse.Namespace) -> int:
    from spalp.experiments.sweep import aggregate, load_summaries, markdown_table

    summaries = load_summaries(args.dir)
    if not summaries:
        print(f"error: no finished runs (summary.json) under {args.dir}", file=sys.stderr)
        return 2
    print(markdown_table(aggregate(summaries, args.metric)), end="")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="spalp", description="Curriculum teachers (Random, ALP-GMM, SPALP) for RL."
    )
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", required=True)

    toy = sub.add_parser("toy", help="teachers on the toy hypercube")
    toy.add_argument("--config", help="TOML/YAML/JSON file with the same keys; flags override it")
    toy.add_argument("--teacher", nargs="+", choices=["random", "alp-gmm", "spalp"])
    toy.add_argument("--reward-bound", type=float, nargs="+", help="SPALP r_b value(s)")
    toy.add_argument("--dims", type=int, help="relevant dimensions d (default 2)")
    toy.add_argument(
        "--cubes", type=int, help="cubes per dimension (default 10 for d=2, 5 for d=3)"
    )
    toy.add_argument("--growth", choices=["linear", "sigmoid"])
    toy.add_argument("--transfer", action="store_true", default=None)
    toy.add_argument("--unlock", choices=["face", "diagonal"])
    toy.add_argument("--episodes", type=int)
    toy.add_argument("--seeds", type=int, nargs="+")
    toy.add_argument("--out", help="sweep directory")
    toy.add_argument("--jobs", type=int, help="worker processes (default: number of cores)")
    toy.add_argument("--quiet", action="store_true", help="no progress bar")
    toy.set_defaults(func=_cmd_toy)

    rep = sub.add_parser("reproduce", help="reproduce a table of the paper")
    rep_sub = rep.add_subparsers(dest="what", required=True)
    t1 = rep_sub.add_parser("table1", help="the toy table: 8 configurations x teachers x r_b")
    t1.add_argument("--seeds", type=int, help="number of seeds (default 3)")
    t1.add_argument("--episodes", type=int, help="episodes per run (default 40000)")
    t1.add_argument("--reward-bounds", type=float, nargs="+", help="default -0.1 ... -0.9")
    t1.add_argument(
        "--quick", action="store_true", help="2 seeds, 10000 episodes, r_b -0.2/-0.4/-0.6"
    )
    t1.add_argument("--jobs", type=int)
    t1.add_argument("--out", required=True)
    t1.add_argument("--no-plots", action="store_true")
    t1.add_argument("--quiet", action="store_true")
    t1.set_defaults(func=_cmd_table1)

    res = sub.add_parser("results", help="aggregated table of the finished runs under a directory")
    res.add_argument("dir")
    res.add_argument("--metric", default="final_mastered")
    res.set_defaults(func=_cmd_results)

    for module, fns in (
        ("spalp.experiments.plots", ("add_plot_parser",)),
        ("spalp.rl.cli", ("add_train_parser", "add_evaluate_parser")),
    ):
        try:
            mod = __import__(module, fromlist=list(fns))
        except ImportError:
            continue
        for fn in fns:
            getattr(mod, fn)(sub)
    return parser


def _version() -> str:
    from spalp import __version__

    return f"spalp {__version__}"


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, TypeError) as exc:
        print(f"spalp {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            "interrupted; finished runs are kept, rerun the same command to resume", file=sys.stderr
        )
        return 130


if __name__ == "__main__":
    sys.exit(main())
