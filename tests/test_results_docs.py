"""scripts/results_docs.py: the tables of docs/results equal what their committed data give."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "results_docs.py"
_spec = importlib.util.spec_from_file_location("results_docs", SCRIPT)
docs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(docs)


def test_every_generated_table_equals_its_data(capsys):
    assert docs.main(["--check"]) == 0
    assert "equal to their data" in capsys.readouterr().out


def test_a_changed_number_is_caught(tmp_path, monkeypatch, capsys):
    doc = tmp_path / "harder_toy.md"
    text = (docs.DOCS / "harder_toy.md").read_text(encoding="utf-8")
    doc.write_text(text.replace("15.88", "15.89"), encoding="utf-8")
    monkeypatch.setattr(docs, "DOCS", tmp_path)
    monkeypatch.setattr(docs, "BLOCKS", {"harder_toy": docs.BLOCKS["harder_toy"]})
    monkeypatch.setattr(docs, "DATA", SCRIPT.parents[1] / "docs" / "results" / "data")
    assert docs.main(["--check"]) == 1
    assert "harder_toy" in capsys.readouterr().err
    assert docs.main(["--write"]) == 0
    assert doc.read_text(encoding="utf-8") == text


def test_a_block_awaiting_its_data_is_pending_until_its_markers_appear(tmp_path, monkeypatch,
                                                                         capsys):  # fmt: skip
    """A block of AWAITING is skipped while neither its data nor its markers exist; markers
    without the data are an error (exit 2), and so are the data without the markers."""
    name = "point_mass_zoo"
    monkeypatch.setattr(docs, "AWAITING", {name: "point_mass_zoo.csv"})
    monkeypatch.setattr(docs, "BLOCKS", {name: docs.BLOCKS[name]})
    monkeypatch.setattr(docs, "DATA", tmp_path / "data")
    monkeypatch.setattr(docs, "DOCS", tmp_path)
    doc = tmp_path / docs.BLOCKS[name][0]
    doc.write_text("prose only\n", encoding="utf-8")
    assert docs.main(["--check"]) == 0
    assert "pending" in capsys.readouterr().out
    doc.write_text(f"<!-- results:{name} -->\nold\n<!-- /results:{name} -->\n", encoding="utf-8")
    assert docs.main(["--check"]) == 2
    assert "data file" in capsys.readouterr().err
    doc.write_text("prose only\n", encoding="utf-8")
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / docs.AWAITING[name]).write_text("run\n", encoding="utf-8")
    assert docs.main(["--check"]) == 2
    assert "markers" in capsys.readouterr().err


def test_a_block_without_markers_is_an_error():
    with pytest.raises(ValueError, match="markers"):
        docs.regenerate("table1", "no markers here\n")


def test_the_data_draw_the_table1_curves(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    monkeypatch.setattr(docs, "DOCS", tmp_path)
    (path,) = docs.table1_figures()
    assert path == tmp_path / "toy" / "curves.png" and path.stat().st_size > 10_000


def test_the_data_draw_the_point_mass_teacher_curves(tmp_path, monkeypatch):
    """jax_curves.png comes from the committed data, not from run folders."""
    pytest.importorskip("matplotlib")
    monkeypatch.setattr(docs, "DOCS", tmp_path)
    (path,) = docs.FIGURES["point_mass_jax"]()
    assert path == tmp_path / "point_mass" / "jax_curves.png" and path.stat().st_size > 10_000


def test_the_walker_and_ball_data_are_their_evaluation_files(tmp_path):
    """data/walker.csv and data/ball.csv are what --collect-evaluations makes of the committed
    evaluation files, byte for byte."""
    from spalp.experiments.data import evaluation_rows, write_data

    for name, kind in (("walker", "stump-tracks"), ("ball", "ball-catching")):
        runs, curves = evaluation_rows(docs.DOCS / name / "csv", kind)
        for path in write_data(tmp_path, name, runs, curves):
            assert path.read_bytes() == (docs.DATA / path.name).read_bytes()


def test_evaluation_rows_refuse_other_file_names(tmp_path):
    from spalp.experiments.data import evaluation_rows

    (tmp_path / "walker.csv").write_text("step,percent_mastered\n1,0\n")
    with pytest.raises(ValueError, match=r"teacher.*seed"):
        evaluation_rows(tmp_path, "stump-tracks")
    with pytest.raises(ValueError, match="no <teacher>"):
        evaluation_rows(tmp_path / "empty", "stump-tracks")


@pytest.fixture(scope="module")
def two_sweeps(tmp_path_factory):
    """Two small toy sweeps with different names (so different run paths), as two rows of a
    comparison run in two sessions."""
    from spalp.experiments import toy  # noqa: F401 (registers the toy run kind)
    from spalp.experiments.config import sweep_config
    from spalp.experiments.sweep import run_sweep

    folders = []
    for name in ("a", "b"):
        out = tmp_path_factory.mktemp(f"sweep-{name}")
        config = {"kind": "toy", "name": name, "length": 1000, "seeds": [0, 1],
                  "teachers": ["random", "alp-gmm"]}  # fmt: skip
        assert run_sweep(sweep_config(config).specs, out, jobs=1, progress=False).ok
        folders.append(out)
    return folders


def test_pieces_merge_to_what_one_collection_writes(two_sweeps, tmp_path, monkeypatch, capsys):
    """--collect-part per sweep folder, then --merge: the same bytes as one --collect of both."""
    monkeypatch.setattr(docs, "DATA", tmp_path / "whole")
    (tmp_path / "whole").mkdir()
    whole = docs.collect("t", two_sweeps)
    monkeypatch.setattr(docs, "DATA", tmp_path / "pieces")
    (tmp_path / "pieces").mkdir()
    for part, folder in zip(("a", "b"), two_sweeps, strict=True):
        assert docs.main(["--collect-part", "t", part, str(folder)]) == 0
    assert sorted(p.name for p in (tmp_path / "pieces" / "t_parts").iterdir()) == [
        "a.csv", "a_curves.csv", "a_wall.csv", "b.csv", "b_curves.csv", "b_wall.csv"]
    assert docs.main(["--merge", "t"]) == 0
    assert "wrote" in capsys.readouterr().out
    for path in whole:
        assert (tmp_path / "pieces" / path.name).read_bytes() == path.read_bytes(), path.name


def test_a_run_in_two_pieces_and_bad_pieces_are_refused(two_sweeps, tmp_path, monkeypatch,
                                                        capsys):  # fmt: skip
    monkeypatch.setattr(docs, "DATA", tmp_path)
    assert docs.main(["--merge", "t"]) == 2  # no pieces yet
    assert "no pieces" in capsys.readouterr().err
    assert docs.main(["--collect-part", "t", "a", str(two_sweeps[0])]) == 0
    assert docs.main(["--collect-part", "t", "again", str(two_sweeps[0])]) == 0
    assert docs.main(["--merge", "t"]) == 2
    assert "in both" in capsys.readouterr().err
    (tmp_path / "t_parts" / "again_wall.csv").unlink()
    (tmp_path / "t_parts" / "again.csv").write_text("run,split\n", encoding="utf-8")
    assert docs.main(["--merge", "t"]) == 2
    assert "not a run table" in capsys.readouterr().err
    for bad in (["--collect-part", "../t", "a", str(two_sweeps[0])],
                ["--collect-part", "t", "../a", str(two_sweeps[0])],
                ["--collect-part", "t", "c", str(tmp_path)], ["--merge", "a/b"]):
        assert docs.main(bad) == 2, bad
        assert capsys.readouterr().err.count("\n") == 1
    assert not (tmp_path.parent / "t_parts").exists()
