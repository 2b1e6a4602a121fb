"""Every figure of a run directory, a sweep directory or a folder of ``spalp train`` runs.

:func:`plot_dir` finds the runs with :func:`spalp.records.find_runs`, reads them with
:func:`spalp.records.read_run` and writes:

- ``curves.png``: % mastered over episodes of the toy runs (mean +- SE over seeds);
- ``eval_curve.png``: the test-set evaluations of the RL runs (walker, ball catching);
- ``test_tasks.png``: the walker runs' test tasks at their last evaluation (from the runs'
  ``test_set.json``, or the ``test_tasks=`` the caller passes);
- per (environment, teacher) label, for its lowest seed: ``mixtures_<stem>.png`` (a teacher
  that fits mixtures) and ``alpha_<stem>.png`` (SPALP), ``<stem>`` being
  ``<env>_<teacher>_seed<k>``; a path that is itself a run writes ``mixtures.png`` and
  ``alpha.png``. Of toy runs only the first environment label (sorted) gets these, as a
  Table 1 sweep has 88 teacher configurations.

A figure that cannot be drawn (no rows yet, a random teacher, the bootstrap) is skipped with a
message saying why.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from spalp._paths import safe_dir
from spalp.plots._mpl import PathLike, slug
from spalp.plots._runs import first_seeds
from spalp.plots.curves import plot_curves, plot_eval_curve
from spalp.plots.density import plot_task_density
from spalp.plots.fits import SPALP_COLUMNS, _why_no_fit, plot_alpha
from spalp.plots.mixtures import PAPER_MIXTURE_EPISODES, plot_mixtures
from spalp.plots.tasks import MasteryTasks, plot_test_tasks
from spalp.records import RunRecord, find_runs, publishes_fits, read_run, read_teacher

__all__ = ["plot_dir"]

Skip = Callable[[str], None]


def plot_dir(
    path: PathLike,
    out: PathLike | None = None,
    *,
    on_skip: Skip | None = None,
    test_tasks: Mapping[str, MasteryTasks] | None = None,
) -> list[Path]:
    """Write every figure that applies to the runs at or below ``path``; the PNG paths written.

    ``path``: a run directory (toy, sweep or ``spalp train`` run), a sweep directory or any
    folder with runs below it, or a teacher's state file (``teacher.save``; its figures:
    ``<stem>_density.png``, ``<stem>_mixtures.png``, SPALP's ``<stem>_alpha.png``). ``out``:
    where to write (default ``<path>/figures``; for a state file, beside it in ``figures/``).
    ``on_skip(message)`` hears about each figure or run skipped (default: a ``UserWarning``).
    ``test_tasks``: run kind (``"stump-tracks"``) -> its test tasks, for ``test_tasks.png`` (the
    run records do not hold their coordinates). ``ValueError`` if ``path`` does not exist or
    holds no run.
    """
    p = Path(path)
    if not p.exists():
        raise ValueError(f"{p} does not exist")
    skip = on_skip or _warn
    if p.is_file():  # a teacher's state file
        out_dir = Path(out) if out is not None else safe_dir(p.parent, p.parent / "figures",
                                                             create=False)  # fmt: skip
        return _state_figures(p, out_dir, skip)
    out_dir = Path(out) if out is not None else safe_dir(p, p / "figures", create=False)
    records = _read_all(p, skip)
    toy = [r for r in records if _is_toy(r)]
    rl = [r for r in records if not _is_toy(r)]
    written: list[Path] = []
    if toy:
        _try(written, skip, "curves.png", lambda: plot_curves(toy, out_dir / "curves.png"))
    if rl:
        written += _rl_figures(rl, out_dir, skip, test_tasks or {})
    detail = [r for r in toy if r.env == min(t.env for t in toy)] + rl
    single = len(records) == 1 and records[0].path == p
    for record in first_seeds(detail):
        written += _teacher_figures(record, out_dir, single, skip)
    return written


def _state_figures(path: Path, out_dir: Path, skip: Skip) -> list[Path]:
    """The figures of one teacher state file (read once): density, mixtures and (SPALP) alpha."""
    record = read_teacher(path)
    stem = slug(path.stem)
    written: list[Path] = []
    for name, draw in (("density", plot_task_density), ("mixtures", plot_mixtures),
                       ("alpha", plot_alpha)):  # fmt: skip
        png = out_dir / f"{stem}_{name}.png"
        _try(written, skip, png.name, lambda draw=draw, png=png: draw(record, png))
    return written


def _warn(message: str) -> None:
    warnings.warn(message, UserWarning, stacklevel=4)


def _read_all(p: Path, skip: Skip) -> list[RunRecord]:
    """The records of the runs at or below ``p``; an unreadable run is skipped with a message."""
    paths = find_runs(p)
    if not paths:
        raise ValueError(
            f"{p} is neither a run directory (config.json or run.json) nor a folder with runs "
            "below it"
        )
    records = []
    for run in paths:
        try:
            records.append(read_run(run))
        except ValueError as exc:
            skip(f"{run} skipped: {exc}")
    if not records:
        raise ValueError(f"none of the {len(paths)} runs below {p} could be read")
    return records


def _is_toy(record: RunRecord) -> bool:
    """A run whose curve counts episodes (a toy run), not env steps (an RL run)."""
    return record.kind == "toy"


def _try(written: list[Path], skip: Skip, name: str, draw: Callable[[], Path]) -> None:
    """Append ``draw()``'s PNG to ``written``, or report why ``name`` was skipped."""
    try:
        written.append(draw())
    except ValueError as exc:
        skip(f"{name} skipped: {exc}")


def _rl_figures(
    records: list[RunRecord], out_dir: Path, skip: Skip, test_tasks: Mapping[str, MasteryTasks]
) -> list[Path]:
    """``eval_curve.png`` of the RL runs and ``test_tasks.png`` of those with % mastered rows
    (``test_tasks_<kind>.png`` when several run kinds have them)."""
    written: list[Path] = []
    for r in records:
        if not np.size(r.evaluation().get("step", [])):
            skip(f"{r.path}: no evaluation rows yet (no evaluation.csv, or it is empty)")
    _try(
        written,
        skip,
        "eval_curve.png",
        lambda: plot_eval_curve(records, out_dir / "eval_curve.png"),
    )
    kinds: dict[str, list[RunRecord]] = {}
    for r in records:
        if np.size(r.evaluation().get("percent_mastered", [])):
            kinds.setdefault(r.kind, []).append(r)
    for kind, group in kinds.items():
        name = "test_tasks.png" if len(kinds) == 1 else f"test_tasks_{slug(kind)}.png"
        tasks = test_tasks.get(kind) or _recorded_tasks(group)
        if tasks is None:
            skip(
                f"{name} skipped: the {kind} runs hold no test_set.json (written by spalp train "
                "since records format 1); pass the test tasks to plot_dir as test_tasks"
            )
            continue
        _try(
            written,
            skip,
            name,
            lambda g=group, t=tasks, n=name: plot_test_tasks(g, out_dir / n, t),
        )
    return written


def _recorded_tasks(group: list[RunRecord]) -> MasteryTasks | None:
    """The mastery test tasks the first run of ``group`` recorded (``test_set.json``), if any."""
    for record in group:
        data = record.test_set()
        if data is not None and data.get("metric") == "mastery" and "test" in data["sets"]:
            return MasteryTasks(data["sets"]["test"], data["names"], data.get("threshold"))
    return None


def _teacher_figures(record: RunRecord, out_dir: Path, single: bool, skip: Skip) -> list[Path]:
    """``mixtures`` and (SPALP) ``alpha`` figures of one run, or the reason they are skipped."""
    stem = "" if single else "_" + slug(f"{record.env}_{record.teacher}_seed{record.seed}")
    fits = record.fits()
    if fits is None or (not fits["episode"].size and not publishes_fits(record)):
        skip(f"mixtures{stem}.png skipped: {record.title}: no fit log ({_why_no_fit(record)})")
        return []
    written: list[Path] = []
    episodes = None if _is_toy(record) else PAPER_MIXTURE_EPISODES
    _try(
        written,
        skip,
        f"mixtures{stem}.png",
        lambda: plot_mixtures(record, out_dir / f"mixtures{stem}.png", episodes),
    )
    if record.teacher_name == "spalp" or all(c in fits for c in SPALP_COLUMNS):
        _try(
            written,
            skip,
            f"alpha{stem}.png",
            lambda: plot_alpha(record, out_dir / f"alpha{stem}.png"),
        )
    return written
