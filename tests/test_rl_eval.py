"""Tests of the evaluation modules: named rates, row summaries, progress, the re-export module."""

from __future__ import annotations

import logging
import os

import numpy as np
import pytest

pytestmark = pytest.mark.rl

pytest.importorskip("gymnasium")

from spalp import TaskSpace, _progress  # noqa: E402
from spalp.rl import eval_progress  # noqa: E402
from spalp.rl.eval_logs import EvaluationLog, RateLog  # noqa: E402
from spalp.rl.metrics import EvaluationResult, SuccessEvaluation  # noqa: E402
from spalp.rl.probe import EchoTaskEnv  # noqa: E402
from spalp.rl.rollouts import evaluate_tasks  # noqa: E402

os.environ.setdefault("OMP_NUM_THREADS", "1")
SPACE = TaskSpace.unit(2)
TASKS = np.array([[0.1, 0.2], [0.9, 0.9], [0.5, 0.6]])


def _zero(obs: np.ndarray) -> np.ndarray:
    return np.zeros((len(obs), 1), np.float32)


def _catches(flags: list[int]) -> EvaluationResult:
    return EvaluationResult(np.arange(4.0), np.zeros(4, bool), np.array(flags, bool))


# ---------------------------------------------------------------------- names and texts
def test_success_evaluation_names_its_rate_for_what_it_is(tmp_path):
    ev = SuccessEvaluation({"target": _catches([1, 0, 0, 0]), "uniform": _catches([1, 1, 0, 0])},
                           prefix="catch_rate")  # fmt: skip
    assert ev.success_rate == 25.0 and ev.label == "catch rate"
    assert not hasattr(ev, "percent_mastered") and not hasattr(ev, "mastered")
    assert ev.headline() == "catch rate (target) 25%, (uniform) 50%"
    assert ev.summary() == (
        "catch rate (target) 25.0% (1/4 episodes), mean return 1.5; "
        "catch rate (uniform) 50.0% (2/4 episodes), mean return 1.5"
    )
    log = RateLog(tmp_path / "e.csv", ["target", "uniform"], prefix="catch_rate")
    assert log.last_row() is None
    log.append(10, ev)
    assert log.summary(log.last_row()) == (
        "catch rate (target) 25.0%, mean return 1.5; catch rate (uniform) 50.0%, mean return 1.5"
    )


def test_mastery_result_and_row_say_the_same(tmp_path):
    result = EvaluationResult(np.array([1.0, 300.0]), np.array([False, True]))
    assert result.headline() == "mastered 50%"
    assert result.summary() == "50.0% mastered (1/2 test tasks), mean return 150.5"
    log = EvaluationLog(tmp_path / "e.csv", 2)
    log.append(7, result)
    log.append(9, EvaluationResult(np.array([240.0, 300.0]), np.array([True, True])))
    assert log.last_row()["step"] == 9
    assert log.summary(log.rows()[0]) == result.summary()


# ---------------------------------------------------------------------- progress
def test_evaluation_shows_progress_and_keeps_its_numbers(capsys, caplog, monkeypatch):
    def run(**kw):
        make = lambda: EchoTaskEnv(SPACE, 1, 6)  # noqa: E731
        return evaluate_tasks(_zero, make, TASKS, threshold=5.0, seed=3, batch=2, **kw)

    quiet = run()
    assert capsys.readouterr().err == ""  # silent by default
    monkeypatch.setattr(_progress, "_is_terminal", lambda stream: True)
    shown = run(progress=True, desc="evaluating probe")
    err = capsys.readouterr().err
    assert "evaluating probe" in err and "3/3" in err  # the tqdm bar, on a terminal
    np.testing.assert_array_equal(shown.returns, quiet.returns)
    # Without tqdm, or off a terminal (a log file): a log line when the evaluation starts and
    # one when it ends, no tqdm redraws.
    for patch in ("progress_bar", "_is_terminal"):
        with monkeypatch.context() as m, caplog.at_level(logging.INFO, logger="spalp"):
            if patch == "progress_bar":
                m.setattr(eval_progress, "progress_bar", lambda *a, **k: None)
            else:
                m.setattr(_progress, "_is_terminal", lambda stream: False)
            caplog.clear()
            run(progress=True, desc="evaluating probe")
        assert capsys.readouterr().err == ""
        assert [r.getMessage() for r in caplog.records] == [
            "evaluating probe: 3 tasks ...", "evaluating probe: 3/3 tasks done",
        ]  # fmt: skip
        assert {r.name for r in caplog.records} == {"spalp.rl.eval_progress"}


def test_task_progress_counts_finished_episodes(monkeypatch):
    updates = []

    class Bar:
        def update(self, n):
            updates.append(n)

        def close(self):
            updates.append("closed")

    monkeypatch.setattr(eval_progress, "progress_bar", lambda *a, **k: Bar())
    make = lambda: EchoTaskEnv(SPACE, 1, 6)  # noqa: E731
    evaluate_tasks(_zero, make, TASKS, batch=2, progress=True)
    assert sum(u for u in updates if u != "closed") == 3 and updates[-1] == "closed"


# ---------------------------------------------------------------------- old import paths
def test_old_import_paths_name_the_new_objects():
    from spalp.rl import evaluation, metrics, rollouts, sac, teachers, test_sets, train

    assert evaluation.SuccessEvaluation is metrics.SuccessEvaluation
    assert evaluation.evaluate_tasks is rollouts.evaluate_tasks
    assert evaluation.load_test_set is test_sets.load_test_set
    assert evaluation.EvaluationLog is EvaluationLog and evaluation.RateLog is RateLog
    assert set(evaluation.__all__) <= set(dir(evaluation))
    # benchmarks/ball_catching_speed.py imports these from spalp.rl.train
    assert train._teacher_options is teachers.teacher_options
    assert train._sac_kwargs is sac.sac_kwargs
    assert train.init_hold_position is sac.init_hold_position
    assert train.RUN_FILE == "run.json"
