"""Links left in an output folder never carry a write outside it; every OS error is one line.

Each case builds the trap a user or a script could leave (``<out>/runs -> elsewhere``, a lock file
linked to a precious file, ``--out`` naming a file) and checks that the command refuses with one
line on stderr, exit 2, and that nothing outside the output folder changed.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

from spalp._lock import directory_lock
from spalp._paths import UnsafePathError, os_error_line, safe_dir, safe_file
from spalp.cli import main

PLAIN_SWEEP = 'kind = "toy"\nlength = 100\nseeds = [0]\nteachers = ["random"]\n'


def _tree(root: Path) -> dict[str, str]:
    """Every entry below ``root``: files by content hash, links by target, folders by name."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_symlink():
            out[rel] = "-> " + os.readlink(p)
        elif p.is_file():
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
        else:
            out[rel] = "dir"
    return out


@pytest.fixture
def elsewhere(tmp_path):
    """A folder outside every output folder, with a precious file in it."""
    d = tmp_path / "elsewhere"
    d.mkdir()
    (d / "precious.txt").write_text("keep me\n")
    return d


def _one_line_error(capsys, command: str, *needles: str) -> str:
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"spalp {command}: error: "), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], err
    return lines[0]


def _toy(out: Path) -> list[str]:
    return ["toy", "--teacher", "random", "--episodes", "100", "--seeds", "0", "--jobs", "1",
            "--quiet", "--out", str(out)]  # fmt: skip


def _sweep(tmp_path: Path, out: Path) -> list[str]:
    config = tmp_path / "plain.toml"
    config.write_text(PLAIN_SWEEP)
    return ["sweep", str(config), "--jobs", "1", "--quiet", "--out", str(out)]


# ------------------------------------------------------------------ links inside --out
@pytest.mark.parametrize("command", ["toy", "sweep"])
def test_a_linked_runs_folder_is_refused(tmp_path, elsewhere, capsys, command):
    out = tmp_path / "d"
    out.mkdir()
    (out / "runs").symlink_to(elsewhere, target_is_directory=True)
    before = _tree(elsewhere)
    argv = _toy(out) if command == "toy" else _sweep(tmp_path, out)
    assert main(argv) == 2
    _one_line_error(capsys, command, "symbolic link", str(out / "runs"))
    assert _tree(elsewhere) == before


def test_a_link_deeper_in_the_runs_folder_is_refused(tmp_path, elsewhere, capsys):
    out = tmp_path / "d"
    assert main(_toy(out)) == 0  # makes runs/<env>/<teacher>/seed0
    run_dir = next((out / "runs").glob("*/*/seed0"))
    teacher_dir = run_dir.parent
    moved = tmp_path / "moved"
    teacher_dir.rename(moved)
    teacher_dir.symlink_to(elsewhere, target_is_directory=True)
    before = _tree(elsewhere)
    capsys.readouterr()
    assert main(_toy(out)) == 2
    _one_line_error(capsys, "toy", "symbolic link", str(teacher_dir))
    assert _tree(elsewhere) == before


def test_a_link_to_a_folder_inside_the_sweep_is_refused_too(tmp_path, capsys):
    out = tmp_path / "d"
    inside = out / "runs" / "real"
    inside.mkdir(parents=True)
    assert main(_toy(out)) == 0
    env_dir = next((out / "runs").glob("*/*/seed0")).parents[1]
    env_dir.rename(inside / "env")
    env_dir.symlink_to(inside / "env", target_is_directory=True)
    capsys.readouterr()
    assert main(_toy(out)) == 2
    _one_line_error(capsys, "toy", "symbolic link")


def test_reproduce_beyond_refuses_a_linked_phase_folder(tmp_path, elsewhere, capsys):
    out = tmp_path / "d"
    out.mkdir()
    (out / "tuning").symlink_to(elsewhere, target_is_directory=True)
    before = _tree(elsewhere)
    assert main(["reproduce", "beyond", "--quick", "--quiet", "--no-plots", "--out", str(out)]) == 2
    _one_line_error(capsys, "reproduce", "symbolic link", "tuning")
    assert _tree(elsewhere) == before


@pytest.mark.parametrize("command", ["toy", "sweep"])
def test_a_linked_lock_file_is_never_written_through(tmp_path, elsewhere, capsys, command):
    out = tmp_path / "d"
    out.mkdir()
    (out / ".lock").symlink_to(elsewhere / "precious.txt")
    before = _tree(elsewhere)
    argv = _toy(out) if command == "toy" else _sweep(tmp_path, out)
    assert main(argv) == 2
    _one_line_error(capsys, command, "lock file", "symbolic link")
    assert _tree(elsewhere) == before
    assert (elsewhere / "precious.txt").read_text() == "keep me\n"


def test_a_dangling_lock_link_creates_nothing(tmp_path, elsewhere):
    out = tmp_path / "d"
    out.mkdir()
    (out / ".lock").symlink_to(elsewhere / "new.txt")
    with pytest.raises(UnsafePathError, match="symbolic link"):
        with directory_lock(out, "test directory", "hint"):
            pass
    assert not (elsewhere / "new.txt").exists()


def test_a_train_resume_never_writes_through_a_linked_lock(tmp_path, elsewhere, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.json").write_text("{}\n")
    (run / ".lock").symlink_to(elsewhere / "precious.txt")
    before = _tree(elsewhere)
    argv = ["train", "point-mass", "--algo", "ppo", "--teacher", "random", "--steps", "4096",
            "--eval-every", "2048", "--out", str(run), "--resume"]  # fmt: skip
    assert main(argv) == 2
    capsys.readouterr()
    assert _tree(elsewhere) == before


def test_figures_never_go_through_a_linked_figures_folder(tmp_path, elsewhere, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "d"
    assert main(_toy(out)) == 0
    (out / "figures").symlink_to(elsewhere, target_is_directory=True)
    before = _tree(elsewhere)
    capsys.readouterr()
    assert main(["plot", str(out)]) == 2
    _one_line_error(capsys, "plot", "symbolic link")
    assert _tree(elsewhere) == before


# ------------------------------------------------------------------ the primitives
def test_safe_dir_makes_missing_folders_and_refuses_links_and_files(tmp_path, elsewhere):
    root = tmp_path / "root"
    assert safe_dir(root, root / "a" / "b") == root / "a" / "b"
    assert (root / "a" / "b").is_dir()
    (root / "link").symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(UnsafePathError, match="symbolic link"):
        safe_dir(root, root / "link" / "x")
    assert not (elsewhere / "x").exists()
    (root / "file").write_text("")
    with pytest.raises(UnsafePathError, match="in the way"):
        safe_dir(root, root / "file" / "x")
    with pytest.raises(UnsafePathError, match="not inside"):
        safe_dir(root, tmp_path / "other")
    with pytest.raises(UnsafePathError, match=r"'\.\.'"):
        safe_dir(root, root / ".." / "escape")
    assert not (tmp_path / "escape").exists()


def test_safe_dir_without_create_checks_only_what_exists(tmp_path, elsewhere):
    root = tmp_path / "root"
    root.mkdir()
    assert safe_dir(root, root / "missing" / "deeper", create=False) == root / "missing" / "deeper"
    assert not (root / "missing").exists()
    (root / "link").symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(UnsafePathError):
        safe_dir(root, root / "link", create=False)


def test_a_linked_root_is_the_users_choice(tmp_path, elsewhere):
    root = tmp_path / "root"
    root.symlink_to(elsewhere, target_is_directory=True)
    safe_dir(root, root / "runs")
    assert (elsewhere / "runs").is_dir()


def test_safe_file_refuses_a_linked_file(tmp_path, elsewhere):
    root = tmp_path / "root"
    root.mkdir()
    (root / "table.md").symlink_to(elsewhere / "precious.txt")
    with pytest.raises(UnsafePathError, match="symbolic link"):
        safe_file(root, root / "table.md")
    assert safe_file(root, root / "sub" / "x.csv") == root / "sub" / "x.csv"


# ------------------------------------------------------------------ OS errors: one line
@pytest.mark.parametrize("command", ["toy", "sweep", "reproduce", "train"])
def test_an_out_that_is_a_file_is_one_line(tmp_path, capsys, command):
    out = tmp_path / "a-file"
    out.write_text("not a folder\n")
    argv = {
        "toy": _toy(out),
        "sweep": _sweep(tmp_path, out),
        "reproduce": ["reproduce", "beyond", "--quick", "--quiet", "--out", str(out)],
        "train": ["train", "point-mass", "--algo", "ppo", "--teacher", "random", "--steps",
                  "2048", "--eval-every", "2048", "--out", str(out)],
    }[command]  # fmt: skip
    assert main(argv) == 2
    _one_line_error(capsys, command, str(out))
    assert out.read_text() == "not a folder\n"


def test_an_out_below_a_file_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert main(_toy(blocker / "sub")) == 2
    _one_line_error(capsys, "toy", "not a directory", str(blocker))


@pytest.mark.parametrize("length", [300, 5000])
def test_names_too_long_are_one_line(tmp_path, capsys, length):
    out = tmp_path / ("x" * length) if length < 1000 else tmp_path / "/".join(["y" * 200] * 25)
    assert main(_toy(out)) == 2
    _one_line_error(capsys, "toy", "too long")


def test_an_out_in_a_folder_nobody_may_write_is_one_line(tmp_path, capsys):
    # /proc refuses new folders even to root: a stand-in for a read-only folder.
    assert main(_toy(Path("/proc/spalp-test-out"))) == 2
    line = _one_line_error(capsys, "toy", "/proc/spalp-test-out")
    assert line.count(":") >= 3  # spalp toy: error: <what> (<path>): <reason>


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_an_out_in_a_read_only_folder_is_one_line(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert main(_toy(ro / "out")) == 2
        _one_line_error(capsys, "toy", "no permission", str(ro / "out"))
    finally:
        ro.chmod(0o755)


def test_results_csv_into_a_directory_is_one_line(tmp_path, capsys):
    pytest.importorskip("pandas")
    out = tmp_path / "d"
    assert main(_toy(out)) == 0
    capsys.readouterr()
    target = tmp_path / "a-dir"
    target.mkdir()
    assert main(["results", str(out), "--csv", str(target)]) == 2
    _one_line_error(capsys, "results", str(target))


def test_results_csv_into_a_missing_folder_is_one_line(tmp_path, capsys):
    pytest.importorskip("pandas")
    out = tmp_path / "d"
    assert main(_toy(out)) == 0
    capsys.readouterr()
    assert main(["results", str(out), "--csv", "/proc/spalp-test/t.csv"]) == 2
    _one_line_error(capsys, "results", "/proc/spalp-test")


def test_a_beyond_report_that_is_a_directory_is_one_line(tmp_path, capsys):
    out = tmp_path / "d"
    (out / "beyond.md").mkdir(parents=True)
    argv = ["reproduce", "beyond", "--quick", "--quiet", "--no-plots", "--out", str(out),
            "--jobs", "2"]  # fmt: skip
    assert main(argv) == 2
    _one_line_error(capsys, "reproduce", "beyond.md")
    assert (out / "beyond.md").is_dir()


def test_os_error_line_format():
    exc = FileExistsError(17, "File exists", "/x/y")
    assert os_error_line(exc) == "a file is in the way (/x/y): File exists"
    exc = OSError(18, "Invalid cross-device link", "/a", None, "/b")
    assert os_error_line(exc) == "cannot read or write a file (/a -> /b): Invalid cross-device link"
    assert os_error_line(FileNotFoundError("no test set named x")) == "no test set named x"
    assert json.dumps(os_error_line(PermissionError(13, "Permission denied")))


def test_python_m_spalp_plots_errors_are_one_line(tmp_path, capsys):
    from spalp.plots.cli import main as plots_main

    assert plots_main([str(tmp_path / "missing")]) == 2
    _one_line_error(capsys, "plot", "missing")
    out = tmp_path / "a-file"
    out.write_text("")
    assert plots_main([str(tmp_path), "--out", str(out / "figs")]) == 2
    capsys.readouterr()


def test_every_registered_teacher_is_in_the_help(capsys):
    from spalp.teachers import available

    assert main(["--help"]) == 0
    top = capsys.readouterr().out
    assert main(["toy", "--help"]) == 0
    toy_help = " ".join(capsys.readouterr().out.split())
    for name in available():
        assert name in top and name in toy_help, name


def test_a_ray_table_with_the_local_backend_is_refused(tmp_path, capsys):
    config = tmp_path / "ray.toml"
    config.write_text(PLAIN_SWEEP + '\n[ray]\ntransfer = "shared"\n')
    assert main(["sweep", str(config), "--jobs", "1", "--quiet", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "sweep", "[ray]", str(config))
    assert not (tmp_path / "o").exists()


def test_the_printed_table_names_a_damaged_summary(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(_toy(out)) == 0
    summary = next((out / "runs").glob("*/*/seed0")) / "summary.json"
    data = json.loads(summary.read_text())
    summary.write_text(json.dumps({**data, "final_mastered": "lots"}))
    capsys.readouterr()
    assert main(_toy(out)) == 0  # the run is complete: not redone, but its summary is damaged
    err = capsys.readouterr().err
    assert "damaged" in err and "final_mastered" in err


def test_a_list_option_with_repeats_explains_grid_axes(tmp_path, capsys):
    config = tmp_path / "spdl.toml"
    config.write_text('kind = "toy"\nlength = 100\nseeds = [0]\n'
                      '[[teachers]]\nname = "spdl"\ntarget_mean = [5, 5]\n')  # fmt: skip
    assert main(["sweep", str(config), "--jobs", "1", "--quiet", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "sweep", "grid axis", "[[5, 5]]")


@pytest.mark.parametrize("resume", [False, True])
def test_a_linked_checkpoints_folder_is_refused(tmp_path, elsewhere, capsys, resume):
    run = tmp_path / "run"
    run.mkdir()
    if resume:
        (run / "run.json").write_text("{}\n")
    (run / "checkpoints").symlink_to(elsewhere, target_is_directory=True)
    before = _tree(elsewhere)
    argv = ["train", "point-mass", "--algo", "ppo", "--teacher", "random", "--steps", "2048",
            "--eval-every", "2048", "--out", str(run)]  # fmt: skip
    argv += ["--resume"] if resume else []
    assert main(argv) == 2
    _one_line_error(capsys, "train", "symbolic link", "checkpoints")
    assert _tree(elsewhere) == before


def test_checkpoint_saves_never_follow_a_link(tmp_path, elsewhere):
    pytest.importorskip("stable_baselines3")
    from spalp.rl.callbacks import _save_atomically

    target = tmp_path / "model.zip"
    target.symlink_to(elsewhere / "precious.txt")
    _save_atomically(lambda f: f.write(b"zip bytes"), target)
    assert not target.is_symlink() and target.read_bytes() == b"zip bytes"
    assert (elsewhere / "precious.txt").read_text() == "keep me\n"
