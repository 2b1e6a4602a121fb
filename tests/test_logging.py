"""The library logs through ``logging`` (issue #22 item 7); the CLI shows what it logs; progress
off a terminal is log lines, not tqdm's ``\\r`` redraws."""

from __future__ import annotations

import ast
import logging
from pathlib import Path

import pytest

import spalp
from spalp import _progress
from spalp.cli import _library_log_on_stderr, main

SRC = Path(spalp.__file__).resolve().parent
#: Modules whose output is the command line's own (they print by design).
CLI_MODULES = {"cli.py", "rl/cli.py", "plots/cli.py"}


def test_the_package_logger_has_a_null_handler():
    handlers = logging.getLogger("spalp").handlers
    assert any(isinstance(h, logging.NullHandler) for h in handlers)


def test_library_modules_do_not_print():
    offenders = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC).as_posix()
        if rel in CLI_MODULES:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name)
                and node.func.id == "print"
            ):
                offenders.append(f"{rel}:{node.lineno}")
    assert offenders == []


def test_line_progress_logs_a_line_per_tenth(caplog):
    bar = _progress.LineProgress(200, desc="runs", unit="run", initial=0)
    with caplog.at_level(logging.INFO, logger="spalp"):
        for _ in range(200):
            bar.update(1)
        bar.set_postfix({"mastered": "12.5%"})
        bar.close()
        bar.close()
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 10 and lines[0] == "runs: 20/200 run (10 %)"
    assert lines[-1] == "runs: 200/200 run (100 %)"
    assert all("\r" not in line for line in lines)
    assert {r.name for r in caplog.records} == {"spalp._progress"}


def test_line_progress_logs_where_it_stopped(caplog):
    bar = _progress.LineProgress(1000, desc="training", unit="step", initial=500)
    with caplog.at_level(logging.INFO, logger="spalp"):
        bar.update(30)
        bar.set_postfix_str("episodes=12")
        bar.close()
    assert [r.getMessage() for r in caplog.records] == [
        "training: 530/1000 step (53 %) episodes=12"
    ]


def test_progress_bar_is_tqdm_only_on_a_terminal(monkeypatch):
    pytest.importorskip("tqdm")

    class Stream:
        def __init__(self, tty):
            self.tty = tty

        def isatty(self):
            return self.tty

        def write(self, s):
            pass

        def flush(self):
            pass

    assert isinstance(_progress.progress_bar(5, file=Stream(False)), _progress.LineProgress)
    bar = _progress.progress_bar(5, file=Stream(True))
    assert not isinstance(bar, _progress.LineProgress)
    bar.close()
    assert _progress.progress_bar(5, enabled=False) is None


def test_the_cli_shows_the_library_log_on_stderr_and_restores_the_logger(capsys):
    logger = logging.getLogger("spalp")
    before = (logger.level, logger.propagate, list(logger.handlers))
    with _library_log_on_stderr():
        logging.getLogger("spalp.rl.eval_progress").info("evaluating target: %d tasks ...", 3)
        logging.getLogger("spalp.rl").debug("not shown")
    assert capsys.readouterr().err == "evaluating target: 3 tasks ...\n"
    assert (logger.level, logger.propagate, list(logger.handlers)) == before


def test_a_toy_run_off_a_terminal_logs_its_progress_lines(tmp_path, capsys):
    argv = ["toy", "--teacher", "random", "--episodes", "200", "--seeds", "0",
            "--out", str(tmp_path / "toy")]  # fmt: skip
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "\r" not in err
    assert "runs: 1/1 run (100 %)" in err
