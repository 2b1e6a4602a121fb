"""The ``spalp`` command line: toy runs, sweeps, the Table 1 reproduction, plots, RL training."""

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
    print(
        "tracebacks: runs/<run>/failed.json; rerunning the same command keeps them failed, "
        "'spalp sweep ... --retry-failed' (or deleting a failed.json) reruns them",
        file=sys.stderr,
    )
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


#: Metrics shown by default by ``spalp sweep`` / ``spalp results``, where the runs have them.
HEADLINE_METRICS = ("final_mastered", "final_catch_rate_target", "final_catch_rate_uniform")


def _cmd_results(args: argparse.Namespace) -> int:
    if not Path(args.dir).is_dir():
        print(f"error: {args.dir} is not a directory", file=sys.stderr)
        return 2
    try:
        import pandas  # noqa: F401
    except ImportError:
        if args.csv or args.runs_csv or args.by:
            raise ValueError(
                "--csv, --runs-csv and --by need pandas: pip install 'spalp-rl[results]'"
            ) from None
        return _results_without_pandas(args)
    from spalp.experiments.results import (
        DEFAULT_BY,
        aggregate_results,
        format_table,
        load_results,
        metric_columns,
    )

    df = load_results(args.dir)
    if args.runs_csv:
        df.to_csv(args.runs_csv, index=False)
    metrics = args.metric
    if metrics is None:
        available = metric_columns(df)
        metrics = [m for m in HEADLINE_METRICS if m in available] or available
    by = args.by or list(DEFAULT_BY)
    agg = aggregate_results(df, by=by, metrics=metrics)
    if args.csv:
        agg.to_csv(args.csv, index=False)
    print(format_table(agg, metrics, by), end="")
    counts = df["status"].value_counts().to_dict()
    print(
        f"\n{len(df)} runs: {counts.get('ok', 0)} finished, {counts.get('failed', 0)} failed, "
        f"{counts.get('unfinished', 0)} unfinished"
    )
    for path in (args.csv, args.runs_csv):
        if path:
            print(f"wrote {path}")
    return 0


def _results_without_pandas(args: argparse.Namespace) -> int:
    from spalp.experiments.sweep import aggregate, load_summaries, markdown_table

    summaries = load_summaries(args.dir)
    if not summaries:
        print(f"error: no finished runs (summary.json) under {args.dir}", file=sys.stderr)
        return 2
    for metric in args.metric or ["final_mastered"]:
        print(markdown_table(aggregate(summaries, metric), metric), end="")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from spalp.experiments.config import load_sweep_config
    from spalp.experiments.sweep import aggregate, markdown_table, run_sweep

    cfg = load_sweep_config(args.config)
    out = args.out or cfg.out
    if out is None:
        raise ValueError("give an output directory with --out (or 'out' in the config file)")
    backend = args.backend or cfg.backend
    ray_options = dict(cfg.ray)
    if args.address is not None:
        ray_options["address"] = args.address
    if args.transfer is not None:
        ray_options["transfer"] = args.transfer
    if backend != "ray" and (args.address is not None or args.transfer is not None):
        raise ValueError("--address and --transfer apply to --backend ray only")
    start = time.perf_counter()
    result = run_sweep(
        cfg.specs,
        out,
        jobs=args.jobs if args.jobs is not None else cfg.jobs,
        progress=not args.quiet,
        backend=backend,
        retry_failed=args.retry_failed,
        resources=cfg.resources,
        ray_options=ray_options if backend == "ray" else None,
    )
    wall = time.perf_counter() - start
    if result.summaries:
        # The headline metric of the kind: % mastered (toy, Stump Tracks) or the catch rate.
        metric = next(
            (m for m in HEADLINE_METRICS if all(m in s for s in result.summaries)), None
        )
        if metric is not None:
            table = markdown_table(aggregate(result.summaries, metric), metric)
            Path(out, "table.md").write_text(table, encoding="utf-8")
            print(table, end="")
    print(
        f"\n{len(result.summaries)}/{len(result.specs)} runs finished in {out} "
        f"({result.skipped} already done, {wall:.1f} s, backend {backend})"
    )
    return _report_failures(result)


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

    sw = sub.add_parser(
        "sweep", help="a grid of runs (toy or RL) from a config file, local pool or Ray"
    )
    sw.add_argument("config", help="sweep config (TOML/YAML/JSON), see docs/sweeps.md")
    sw.add_argument("--backend", choices=["local", "ray"], help="default: the config's, or local")
    sw.add_argument(
        "--address", help="Ray cluster: 'auto' or 'ray://host:10001' (default: a local instance)"
    )
    sw.add_argument(
        "--transfer",
        choices=["return", "shared"],
        help="Ray: tasks return the run files to the driver (default), or write a shared --out",
    )
    sw.add_argument(
        "--jobs", type=int, help="local: worker processes; ray: CPUs of a local instance"
    )
    sw.add_argument("--out", help="sweep directory (default: the config's 'out')")
    sw.add_argument(
        "--retry-failed", action="store_true", help="rerun runs that failed before (failed.json)"
    )
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=_cmd_sweep)

    res = sub.add_parser("results", help="table of the runs under a sweep directory")
    res.add_argument("dir")
    res.add_argument(
        "--metric", nargs="+", help="metric column(s) (default final_mastered, else all)"
    )
    res.add_argument(
        "--by", nargs="+", help="grouping columns (default: kind env teacher), e.g. env.growth"
    )
    res.add_argument("--csv", help="write the aggregated table (mean, se, n) to this CSV file")
    res.add_argument("--runs-csv", help="write the per-run table to this CSV file")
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
            "interrupted; finished runs and checkpoints are kept: rerun the same command to "
            "continue (spalp train needs --resume)",
            file=sys.stderr,
        )
        return 130


if __name__ == "__main__":
    sys.exit(main())
