"""The ``spalp`` command line: toy runs, sweeps, the Table 1 reproduction, plots, RL training."""

from __future__ import annotations

import argparse
import logging
import shlex
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from spalp._paths import os_error_line

__all__ = ["build_parser", "main"]


#: ``spalp toy`` flags -> config keys (flags that are ``None`` were not given).
TOY_FLAGS = (
    "teacher", "reward_bound", "dims", "cubes", "growth", "transfer", "unlock", "episodes",
    "seeds", "out", "jobs",
)  # fmt: skip


def _cmd_toy(args: argparse.Namespace) -> int:
    from spalp.experiments import toy  # noqa: F401  (registers the run kind)
    from spalp.experiments.config import check_specs, load_config, merge_toy_config, toy_specs
    from spalp.experiments.sweep import run_sweep

    file_cfg = load_config(args.config) if args.config is not None else {}
    flags = {key: getattr(args, key) for key in TOY_FLAGS}
    where = f"config file {args.config}" if args.config is not None else "toy config"
    cfg = merge_toy_config(file_cfg, flags, where=where)
    if cfg["out"] is None:
        raise ValueError("give an output directory with --out (or 'out' in the config file)")
    specs = toy_specs(cfg)
    check_specs(specs, cfg.where("teacher", "teacher_options"))
    result = run_sweep(specs, cfg["out"], jobs=cfg["jobs"], progress=not args.quiet)
    _print_table(result.summaries, cfg["out"])
    _write_data(Path(cfg["out"]), "runs")
    print(f"\n{len(result.summaries)} runs in {cfg['out']} ({result.skipped} already done)")
    return _report_failures(result)


def _print_table(summaries: list[dict[str, Any]], out: str | Path) -> None:
    """The one results table of the finished runs, printed and written to ``<out>/table.md``."""
    from spalp._atomic import atomic_write_text
    from spalp.experiments.results import (
        DEFAULT_BY,
        aggregate_rows,
        damaged_runs,
        format_table,
        headline_metrics,
        summary_rows,
    )
    from spalp.records import TABLE

    rows = summary_rows(summaries)
    _report_damaged(damaged_runs(rows))
    if not any(r["status"] == "ok" for r in rows):
        return
    metrics = headline_metrics(rows)
    table = format_table(aggregate_rows(rows, metrics=metrics), metrics, DEFAULT_BY)
    atomic_write_text(Path(out) / TABLE, table)
    print(table, end="")


def _write_data(
    out: Path,
    name: str,
    splits: dict[str, Path] | None = None,
    curves: tuple[str, ...] | None = None,
) -> list[Path]:
    """``<out>/data/<name>.csv`` (one row per finished run) and ``<name>_curves.csv``: the
    results as data (:mod:`spalp.experiments.data`); ``splits``: split -> sweep directory;
    ``curves``: the splits whose curves are kept (default: all)."""
    from spalp._paths import safe_dir
    from spalp.experiments.data import write_sweep_data

    sweeps = (splits or {"all": out}).items()
    return write_sweep_data(safe_dir(out, out / "data"), name, sweeps, curves)


def _report_failures(result) -> int:
    if not result.failures:
        return 0
    print(f"\n{len(result.failures)} run(s) failed:", file=sys.stderr)
    for spec, err in result.failures:
        print(f"  {spec.relpath}: {err}", file=sys.stderr)
    system = sum(err.startswith("system failure") for _, err in result.failures)
    if system < len(result.failures):
        print(
            "tracebacks: runs/<run>/failed.json; rerunning the same command keeps runs that "
            "raised failed, 'spalp sweep ... --retry-failed' (or deleting a failed.json) reruns "
            "them",
            file=sys.stderr,
        )
    if system:
        print(
            f"{system} of them lost a worker or node (no failed.json): rerunning the same "
            "command runs them again",
            file=sys.stderr,
        )
    return 1


def _cmd_table1(args: argparse.Namespace) -> int:
    from spalp.experiments import toy  # noqa: F401
    from spalp.experiments.config import check_value
    from spalp.experiments.sweep import run_sweep
    from spalp.experiments.table1 import (
        QUICK,
        TABLE1_DEFAULTS,
        TABLE1_FLAGS,
        table1_specs,
        write_table1,
    )

    given = {key: getattr(args, key) for key in TABLE1_FLAGS}
    defaults = {**TABLE1_DEFAULTS, **(QUICK if args.quick else {})}
    values = {key: defaults[key] if v is None else v for key, v in given.items()}
    for key, value in given.items():  # list-level checks (each value was checked by argparse)
        if value is not None:
            check_value(value, TABLE1_FLAGS[key], "--" + key.replace("_", "-"))
    out = Path(args.out)
    specs = table1_specs(
        seeds=range(values["n_seeds"]),
        episodes=values["episodes"],
        reward_bounds=values["reward_bounds"],
    )
    start = time.perf_counter()
    result = run_sweep(specs, out, jobs=args.jobs, progress=not args.quiet)
    wall = time.perf_counter() - start
    command = "spalp " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv else None
    table = write_table1(out / "table1.md", result.summaries, command=command)
    _write_data(out, "table1")
    print(table.read_text(encoding="utf-8"), end="")
    print(f"\n{len(result.summaries)} runs ({result.skipped} already done) in {wall:.0f} s")
    print(f"report: {table}")
    if not args.no_plots:
        figures = _plot(out)
        if figures:
            print(f"figures: {figures[0].parent}/ ({len(figures)} files)")
    return _report_failures(result)


def _plot(path: Path) -> list[Path]:
    """The figures of ``path``, or none (saying why) without matplotlib."""
    skipped: list[str] = []
    try:
        from spalp.plots import plot_dir

        written = plot_dir(path, on_skip=skipped.append)
    except ImportError as exc:  # matplotlib is imported only when the first figure is drawn
        print(f"(no figures: {exc}; install the 'plot' extra)", file=sys.stderr)
        return []
    for message in skipped:
        print(f"(figure {message})", file=sys.stderr)
    return written


def _cmd_results(args: argparse.Namespace) -> int:
    from spalp.experiments import results as res

    if not Path(args.dir).is_dir():
        print(f"error: {args.dir} is not a directory", file=sys.stderr)
        return 2
    rows = res.load_rows(args.dir)
    res.check_outputs(args.dir, rows, csv=args.csv, runs_csv=args.runs_csv)  # before any write
    metrics = args.metric if args.metric is not None else res.headline_metrics(rows)
    by = args.by if args.by is not None else list(res.DEFAULT_BY)
    agg = res.aggregate_rows(rows, by=by, metrics=metrics)
    if args.runs_csv:
        res.write_rows(args.runs_csv, rows)
    if args.csv:
        res.write_rows(args.csv, agg)
    print(res.format_table(agg, metrics, by), end="")
    counts = {s: sum(r["status"] == s for r in rows) for s in ("ok", "failed", "unfinished")}
    print(
        f"\n{len(rows)} runs: {counts['ok']} finished, {counts['failed']} failed, "
        f"{counts['unfinished']} unfinished, {len(res.damaged_runs(rows))} damaged"
    )
    _report_damaged(res.damaged_runs(rows))
    for path in (args.csv, args.runs_csv):
        if path:
            print(f"wrote {path}")
    return 0


def _report_damaged(problems: list[str]) -> None:
    """Name every run that could not be read (left out of the table, never silently)."""
    for problem in problems:
        print(f"warning: damaged run left out of the table: {problem}", file=sys.stderr)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from spalp.experiments.config import load_sweep_config
    from spalp.experiments.sweep import run_sweep

    cfg = load_sweep_config(args.config)
    out = args.out if args.out is not None else cfg.out
    if out is None:
        raise ValueError("give an output directory with --out (or 'out' in the config file)")
    backend = args.backend if args.backend is not None else cfg.backend
    ray_options = dict(cfg.ray)
    if args.address is not None:
        ray_options["address"] = args.address
    if args.transfer is not None:
        ray_options["transfer"] = args.transfer
    if backend != "ray" and (args.address is not None or args.transfer is not None):
        raise ValueError("--address and --transfer apply to --backend ray only")
    if backend != "ray" and cfg.backend != "ray" and cfg.ray:  # --backend local may override
        raise ValueError(
            f"sweep config {args.config}: a [ray] table ({', '.join(sorted(cfg.ray))}) applies to "
            f"the ray backend only, and this sweep runs on the {backend} backend; use "
            '--backend ray (or backend = "ray" in the file), or drop the table'
        )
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
    _print_table(result.summaries, out)
    _write_data(Path(out), "runs")
    print(
        f"\n{len(result.summaries)}/{len(result.specs)} runs finished in {out} "
        f"({result.skipped} already done, {wall:.1f} s, backend {backend})"
    )
    return _report_failures(result)


class _RenamedFlag(argparse.Action):
    """``reproduce table1 --seeds``: renamed ``--n-seeds`` (a count, where ``toy --seeds`` takes a
    list); refused with the new name rather than silently read as one or the other."""

    def __call__(self, parser: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> None:
        parser.error(
            "--seeds is now --n-seeds N (a number of seeds, 0 .. N-1); spalp toy --seeds takes "
            "the seeds themselves"
        )


def _flag(schema: dict[str, Any], key: str, **extra: Any) -> dict[str, Any]:
    """argparse keywords of the flag of ``key``: the schema's type (same checks as the files)."""
    from spalp.experiments.config import flag_type

    return {"type": flag_type(schema[key], key), "metavar": key.upper(), **extra}


def _teacher_names() -> list[str]:
    """Every registered teacher (the registry, never a hand-written list)."""
    from spalp.teachers import available

    return available()


def _add_toy_parser(sub: argparse._SubParsersAction) -> None:
    from spalp.experiments.config import TOY_SCHEMA as S

    toy = sub.add_parser("toy", help="teachers on the toy hypercube")
    toy.add_argument("--config", help="TOML/YAML/JSON file with the same keys; flags override it")
    toy.add_argument(
        "--teacher",
        nargs="+",
        **_flag(S, "teacher"),
        help=f"teacher name(s): {', '.join(_teacher_names())}",
    )
    toy.add_argument(
        "--reward-bound", nargs="+", **_flag(S, "reward_bound"), help="SPALP r_b value(s)"
    )
    toy.add_argument("--dims", **_flag(S, "dims"), help="relevant dimensions d (default 2)")
    toy.add_argument(
        "--cubes", **_flag(S, "cubes"), help="cubes per dimension (default 10 for d=2, 5 for d=3)"
    )
    toy.add_argument(
        "--growth", choices=S["growth"].choices,
        help="how a cube's competence grows with practice (default linear)",
    )  # fmt: skip
    toy.add_argument(
        "--transfer", action=argparse.BooleanOptionalAction, default=None,
        help="transfer learning between cubes (--no-transfer: off, overriding the file)",
    )  # fmt: skip
    toy.add_argument(
        "--unlock", choices=S["unlock"].choices,
        help="which mastered neighbours unlock a cube (default face)",
    )  # fmt: skip
    toy.add_argument("--episodes", **_flag(S, "episodes"), help="episodes per run")
    toy.add_argument("--seeds", nargs="+", **_flag(S, "seeds"), help="seeds (default 0 1 2)")
    toy.add_argument("--out", **_flag(S, "out"), help="sweep directory")
    toy.add_argument("--jobs", **_flag(S, "jobs"), help="worker processes (default: cores)")
    toy.add_argument("--quiet", action="store_true", help="no progress bar")
    toy.set_defaults(func=_cmd_toy)


def _add_table1_parser(sub: argparse._SubParsersAction) -> None:
    from spalp.experiments.config import TOY_SCHEMA
    from spalp.experiments.table1 import TABLE1_FLAGS as F

    rep = sub.add_parser("reproduce", help="reproduce a table of the paper")
    rep_sub = rep.add_subparsers(dest="what", required=True)
    t1 = rep_sub.add_parser("table1", help="the toy table: 8 configurations x teachers x r_b")
    t1.add_argument(
        "--n-seeds", **_flag(F, "n_seeds"), help="number of seeds: 0 .. N-1 (default 3)"
    )
    t1.add_argument("--seeds", nargs="*", help=argparse.SUPPRESS, action=_RenamedFlag)
    t1.add_argument("--episodes", **_flag(F, "episodes"), help="episodes per run (default 40000)")
    t1.add_argument(
        "--reward-bounds", nargs="+", **_flag(F, "reward_bounds"), help="default -0.1 ... -0.9"
    )
    t1.add_argument(
        "--quick", action="store_true",
        help="defaults of 2 seeds, 10000 episodes, r_b -0.2/-0.4/-0.6 (flags given still win)",
    )  # fmt: skip
    t1.add_argument("--jobs", **_flag(TOY_SCHEMA, "jobs"))
    t1.add_argument("--out", **_flag(TOY_SCHEMA, "out"), required=True)
    t1.add_argument("--no-plots", action="store_true")
    t1.add_argument("--quiet", action="store_true")
    t1.set_defaults(func=_cmd_table1)
    bey = rep_sub.add_parser(
        "beyond", help="SPALP's proposed improvements vs the best-tuned ALP-GMM, held-out seeds"
    )
    bey.add_argument("--quick", action="store_true", help="2 rows, 2+2 seeds, 4000 episodes")
    bey.add_argument("--rows", nargs="+", help="only these rows (default: all of the protocol)")
    bey.add_argument("--jobs", **_flag(TOY_SCHEMA, "jobs"))
    bey.add_argument("--out", **_flag(TOY_SCHEMA, "out"), required=True)
    bey.add_argument("--quiet", action="store_true")
    bey.add_argument("--no-plots", action="store_true", help="no figures in OUT/figures")
    bey.set_defaults(func=_cmd_beyond)
    from spalp.experiments.point_mass import add_parser as add_point_mass_parser

    add_point_mass_parser(rep_sub, _cmd_point_mass)


def _cmd_beyond(args: argparse.Namespace) -> int:
    from spalp.experiments.beyond import (
        PROTOCOL,
        QUICK_PROTOCOL,
        PhaseFailedError,
        only_rows,
        run_protocol,
    )

    command = "spalp " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv else ""
    protocol = QUICK_PROTOCOL if args.quick else PROTOCOL
    if args.rows is not None:
        protocol = only_rows(protocol, args.rows)
    try:
        report = run_protocol(
            protocol, Path(args.out), jobs=args.jobs, progress=not args.quiet, command=command
        )
    except PhaseFailedError as exc:
        print(f"spalp reproduce: error: {exc}", file=sys.stderr)
        return 1
    out = Path(args.out)
    # The held-out curves only: the figures draw them; the tuning runs' 1760 curves (7.7 MB) are
    # in their run directories, and the protocol chooses on the final % mastered.
    _write_data(out, "beyond", {"tuning": out / "tuning", "heldout": out / "heldout"},
                curves=("heldout",))  # fmt: skip
    print(report.read_text(encoding="utf-8"), end="")
    print(f"report: {report}")
    if not args.no_plots:
        try:
            from spalp.plots import plot_beyond

            figures = plot_beyond(Path(args.out))
        except ImportError as exc:  # matplotlib is imported only when the first figure is drawn
            print(f"(no figures: {exc}; install the 'plot' extra)", file=sys.stderr)
        else:
            print(f"figures: {figures[0].parent}/ ({len(figures)} files)")
    return 0


def _cmd_point_mass(args: argparse.Namespace) -> int:
    from spalp.experiments.point_mass import run_point_mass

    seeds = list(range(args.first_seed, args.first_seed + args.n_seeds))
    out = Path(args.out)
    try:
        report = run_point_mass(
            args.teachers, seeds, iterations=args.iterations, eval_every=args.eval_every,
            width=args.width, jobs=args.jobs, out=out, progress=not args.quiet,
            bootstrap_truncation=args.bootstrap_truncation,
        )  # fmt: skip
    except ValueError as exc:
        print(f"spalp reproduce point-mass: error: {exc}", file=sys.stderr)
        return 2
    print(report.read_text(encoding="utf-8"), end="")
    print(f"report: {report}\ndata: {out / 'data'}")
    if not args.no_plots:
        try:
            from spalp.plots.point_mass import plot_point_mass

            figure = plot_point_mass(out)
        except ImportError as exc:
            print(f"(no figures: {exc}; install the 'plot' extra)", file=sys.stderr)
        else:
            print(f"figure: {figure}")
    return 0


def _add_sweep_parser(sub: argparse._SubParsersAction) -> None:
    from spalp.experiments.config import RAY_SCHEMA, SWEEP_SCHEMA

    sw = sub.add_parser(
        "sweep", help="a grid of runs (toy or RL) from a config file, local pool or Ray"
    )
    sw.add_argument("config", help="sweep config (TOML/YAML/JSON), see docs/sweeps.md")
    sw.add_argument(
        "--backend", choices=SWEEP_SCHEMA["backend"].choices, help="default: the config's, or local"
    )
    sw.add_argument(
        "--address",
        **_flag(RAY_SCHEMA, "address"),
        help="Ray cluster to join: 'auto' (this node's) or 'ray://host:10001' (default: a fresh "
        "local instance, never an existing cluster)",
    )
    sw.add_argument(
        "--transfer",
        choices=RAY_SCHEMA["transfer"].choices,
        help="Ray: tasks return the run files to the driver (default), or write a shared --out",
    )
    sw.add_argument(
        "--jobs", **_flag(SWEEP_SCHEMA, "jobs"),
        help="local: worker processes; ray: CPUs of a local instance",
    )  # fmt: skip
    sw.add_argument(
        "--out", **_flag(SWEEP_SCHEMA, "out"), help="sweep directory (default: the config's 'out')"
    )
    sw.add_argument(
        "--retry-failed", action="store_true", help="rerun runs that failed before (failed.json)"
    )
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=_cmd_sweep)


def _add_results_parser(sub: argparse._SubParsersAction) -> None:
    from spalp.experiments.config import SWEEP_SCHEMA

    res = sub.add_parser(
        "results", help="table of the runs under a folder: a sweep, toy runs, spalp train runs"
    )
    res.add_argument(
        "dir", help="a sweep or toy output folder, a spalp train directory, or a folder of them"
    )
    res.add_argument(
        "--metric", nargs="+",
        help="metric column(s) (default: each run kind's headline metrics: final_mastered for "
        "toy and stump-tracks, the catch rates for ball-catching, the target set's success rate "
        "and discounted return for point-mass, final_mastered and final_mean_return for gym; "
        "else all)",
    )
    res.add_argument(
        "--by", nargs="+", help="grouping columns (default: kind env teacher), e.g. env.growth"
    )
    csv = _flag(SWEEP_SCHEMA, "out", metavar="FILE")
    res.add_argument("--csv", **csv, help="write the aggregated table (mean, se, n) to this file")
    res.add_argument("--runs-csv", **csv, help="write the per-run table to this CSV file")
    res.set_defaults(func=_cmd_results)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="spalp",
        description=f"Curriculum teachers for RL ({', '.join(_teacher_names())}): toy runs, "
        "sweeps, the paper's reproductions, RL training, results and plots.",
    )
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", required=True)

    for add in (_add_toy_parser, _add_table1_parser, _add_sweep_parser, _add_results_parser):
        add(sub)
    for module, fns in (
        ("spalp.plots.cli", ("add_plot_parser",)),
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


class _StderrHandler(logging.StreamHandler):  # type: ignore[type-arg]
    """Writes to whatever ``sys.stderr`` is when a record comes (tests swap it)."""

    @property  # type: ignore[override]
    def stream(self) -> Any:
        return sys.stderr

    @stream.setter
    def stream(self, value: Any) -> None:
        pass


@contextmanager
def _library_log_on_stderr() -> Iterator[None]:
    """While a command runs, the library's INFO lines (logger ``spalp``) go to stderr as bare
    messages, as its prints did; the logger is left as it was afterwards."""
    logger = logging.getLogger("spalp")
    handler = _StderrHandler()
    handler.setFormatter(logging.Formatter("%(message)s"))
    level, propagate = logger.level, logger.propagate
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    logger.propagate = False
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
        logger.propagate = propagate


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # bad flags (argparse printed why), --help, --version
        return exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    with _library_log_on_stderr():
        return _dispatch(args)


def _dispatch(args: argparse.Namespace) -> int:
    """Run the command's handler; user and OS errors become one line and exit code 2."""
    try:
        return int(args.func(args) or 0)
    except OSError as exc:  # before ValueError: every file-system error is one line, exit 2
        print(f"spalp {args.command}: error: {os_error_line(exc)}", file=sys.stderr)
        return 2
    except (ValueError, TypeError) as exc:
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
