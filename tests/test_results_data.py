"""Results as data: the per-run CSV files give back the tables the run directories give."""

from __future__ import annotations

import pytest

from spalp.cli import main
from spalp.experiments import toy  # noqa: F401 (registers the toy run kind)
from spalp.experiments.config import sweep_config
from spalp.experiments.data import curve_rows, read_data, run_rows, summaries, write_data
from spalp.experiments.sweep import run_sweep
from spalp.experiments.table1 import table1_markdown

SPALP = {"name": "spalp", "reward_bound": [-0.3, -0.4]}
SWEEP = {"kind": "toy", "length": 1500, "seeds": [0, 1], "teachers": ["random", "alp-gmm", SPALP]}


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    result = run_sweep(sweep_config(SWEEP).specs, out, jobs=1, progress=False)
    assert result.ok
    return out, result.summaries


def test_the_data_give_back_the_summaries_tables_use(sweep, tmp_path):
    out, original = sweep
    write_data(tmp_path, "t", run_rows(out / "runs"), curve_rows(out / "runs"))
    rows = read_data(tmp_path / "t.csv")
    assert len(rows) == len(original) == 8
    assert table1_markdown(summaries(rows)) == table1_markdown(original)
    by_run = {(s["labels"]["teacher"], s["seed"]): s for s in original}
    for s in summaries(rows):
        o = by_run[(s["labels"]["teacher"], s["seed"])]
        assert s["final_mastered"] == o["final_mastered"]  # the same bits (repr round trip)
        assert s["episodes"] == o["episodes"] and s["teacher"] == o["teacher"]
        assert "wall_seconds" not in s


def test_the_files_do_not_depend_on_the_order_of_runs(sweep, tmp_path):
    out, _ = sweep
    rows, curves = run_rows(out / "runs"), curve_rows(out / "runs")
    a = write_data(tmp_path / "a", "t", rows, curves)
    b = write_data(tmp_path / "b", "t", rows[::-1], curves[::-1])
    assert [p.read_bytes() for p in a] == [p.read_bytes() for p in b]
    text = a[1].read_text().splitlines()
    assert text[0] == "run,split,x,metric,value"
    assert len(text) == 1 + 8 * 3  # episodes 0, 1000, 1500 of every run


def test_splits_are_kept_apart(sweep, tmp_path):
    out, _ = sweep
    rows = run_rows(out / "runs", "tuning") + run_rows(out / "runs", "heldout")
    write_data(tmp_path, "t", rows)
    back = read_data(tmp_path / "t.csv")
    assert len(summaries(back, "tuning")) == len(summaries(back, "heldout")) == 8
    assert not (tmp_path / "t_curves.csv").exists()


def test_sweep_data_keep_the_curves_of_the_splits_asked_for(sweep, tmp_path):
    from spalp.experiments.data import read_curves, write_sweep_data

    out, _ = sweep
    write_sweep_data(tmp_path, "t", [("tuning", out), ("heldout", out)], curve_splits=("heldout",))
    assert len(summaries(read_data(tmp_path / "t.csv"), "tuning")) == 8
    assert {split for split, _ in read_curves(tmp_path / "t_curves.csv")} == {"heldout"}
    write_sweep_data(tmp_path, "u", [("tuning", out), ("heldout", out)])
    assert {split for split, _ in read_curves(tmp_path / "u_curves.csv")} == {"tuning", "heldout"}


@pytest.mark.parametrize("name", ["", "../x", "a b", "a/b"])
def test_bad_data_names_are_refused(tmp_path, name):
    with pytest.raises(ValueError, match="data name"):
        write_data(tmp_path, name, [])


def test_a_bad_split_is_refused(tmp_path):
    with pytest.raises(ValueError, match="split"):
        run_rows(tmp_path, "test")


def test_a_damaged_table_names_the_file_and_line(tmp_path):
    bad = tmp_path / "t.csv"
    bad.write_text("run,split\nx,all\n")
    with pytest.raises(ValueError, match="not a run table"):
        read_data(bad)
    from spalp.experiments.data import RUN_COLUMNS

    bad.write_text(",".join(RUN_COLUMNS) + "\n" + ",".join(["x"] * len(RUN_COLUMNS)) + "\n")
    with pytest.raises(ValueError, match="line 2"):
        read_data(bad)


def test_spalp_toy_leaves_its_data(tmp_path):
    out = tmp_path / "toy"
    argv = ["toy", "--teacher", "random", "--episodes", "500", "--seeds", "0", "--jobs", "1",
            "--quiet", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    (row,) = read_data(out / "data" / "runs.csv")
    assert row["teacher"] == "random" and row["budget"] == 500 and row["split"] == "all"
    assert (out / "data" / "runs_curves.csv").is_file()


def test_records_from_the_data_carry_their_curves(sweep, tmp_path):
    from spalp.experiments.data import read_curves, records

    out, _ = sweep
    write_data(tmp_path, "t", run_rows(out / "runs"), curve_rows(out / "runs"))
    runs = records(read_data(tmp_path / "t.csv"), read_curves(tmp_path / "t_curves.csv"))
    assert len(runs) == 8
    for r in runs:
        x, y, name = r.curve()
        on_disk = next((out / "runs").glob(f"*/{r.path.parent.name}/{r.path.name}"))
        from spalp.records import read_run

        dx, dy, _ = read_run(on_disk).curve()
        assert name == "episodes" and x.tolist() == dx.tolist() and y.tolist() == dy.tolist()


def test_a_damaged_curves_file_is_named(tmp_path):
    from spalp.experiments.data import read_curves

    bad = tmp_path / "c.csv"
    bad.write_text("run,x\n")
    with pytest.raises(ValueError, match="not a curves file"):
        read_curves(bad)
    bad.write_text("run,split,x,metric,value\nr,all,zero,mastered,1\n")
    with pytest.raises(ValueError, match="line 2"):
        read_curves(bad)


def test_wall_times_are_kept_apart_from_the_run_table(sweep, tmp_path):
    from spalp.experiments.data import read_wall_times, write_wall_times

    out, original = sweep
    path = write_wall_times(tmp_path, "t", [out])
    assert path == tmp_path / "t_wall.csv"
    rows = read_wall_times(path)
    assert len(rows) == len(original) == 8
    walls = sorted(s["wall_seconds"] for s in original)
    assert sorted(r["wall_seconds"] for r in rows) == walls  # the same bits
    assert {r["teacher"] for r in rows} == {"random", "alp-gmm", "spalp(rb=-0.3)", "spalp(rb=-0.4)"}
    assert all(isinstance(r["seed"], int) for r in rows)


def test_wall_times_refuse_a_folder_that_is_not_a_sweep_and_bad_names(tmp_path):
    from spalp.experiments.data import write_wall_times

    with pytest.raises(ValueError, match="not a sweep folder"):
        write_wall_times(tmp_path, "t", [tmp_path])
    with pytest.raises(ValueError, match="data name"):
        write_wall_times(tmp_path, "../t", [])


@pytest.mark.parametrize(
    ("text", "match"),
    [("run,teacher\nx,y\n", "not a wall-time table"),
     ("run,env,teacher,seed,wall_seconds\na,e,t,1,nan\n", "line 2.*finite"),
     ("run,env,teacher,seed,wall_seconds\na,e,t,1,-3\n", "line 2.*>= 0"),
     ("run,env,teacher,seed,wall_seconds\na,e,t,one,3\n", "line 2")],
)  # fmt: skip
def test_a_damaged_wall_time_table_names_the_file_and_line(tmp_path, text, match):
    from spalp.experiments.data import read_wall_times

    bad = tmp_path / "t_wall.csv"
    bad.write_text(text)
    with pytest.raises(ValueError, match=match):
        read_wall_times(bad)


def test_the_wall_table_gives_per_teacher_medians_and_totals():
    from spalp.experiments.data import wall_table

    rows = [{"teacher": t, "wall_seconds": w, "env": "d2c20", "run": f"{t}{i}", "seed": i}
            for t, ws in (("setter-solver", (200.0, 240.0, 220.0)), ("random", (1.0, 3.0)),
                          ("poet", (7.2,)))
            for i, w in enumerate(ws)]  # fmt: skip
    lines = wall_table(rows, ("random", "setter-solver"), (40_000, "episode")).splitlines()
    assert lines[0] == ("| teacher | runs | median s / run | range s | ms / episode (median) "
                        "| total h |")  # fmt: skip
    assert lines[2] == "| random | 2 | 2.0 | 1.0-3.0 | 0.050 | 0.00 |"
    assert lines[3] == "| setter-solver | 3 | 220.0 | 200.0-240.0 | 5.500 | 0.18 |"
    assert lines[4].startswith("| poet | 1 |")  # a teacher not in the order comes last
    assert lines[-1] == "All 6 runs: 0.19 h of wall time."
    plain = wall_table(rows).splitlines()
    assert plain[1] == "|---|---:|---:|---|---:|" and plain[2].startswith("| poet |")
