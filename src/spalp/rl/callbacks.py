"""Stable-Baselines3 callbacks for curriculum training.

- :class:`TeacherLoggerCallback`: ``teacher.metrics()`` to SB3's logger under ``teacher/`` (so they
  appear in TensorBoard) after every rollout, plus the last reported task under ``curriculum/``.
- :class:`CurriculumCheckpointCallback`: model, teacher state and curriculum state (tasks in flight,
  step counter) with the same step number in their file names; ``latest.json`` is written last and
  names the newest complete checkpoint.
- :class:`TestSetEvalCallback`: evaluates the policy on a fixed test set every ``eval_every`` env
  steps, logs the result's scalars (``eval/percent_mastered`` for the walker,
  ``eval/catch_rate_target`` ... for ball catching), appends the CSV row and then triggers its
  child callback (the checkpoint), so a checkpoint always follows its evaluation row.
- :class:`ProgressBarCallback`: a tqdm bar with steps/s, episodes and the latest evaluation.
- :class:`MixtureSnapshotCallback`: the teacher's mixture and fit window after every fit, in
  ``mixtures.npz`` (the layout ``spalp plot`` reads).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback, EventCallback

from spalp._atomic import atomic_write_text
from spalp.rl.evaluation import EvaluationLog, EvaluationResult, RateLog, SuccessEvaluation

__all__ = [
    "CurriculumCheckpointCallback",
    "MixtureSnapshotCallback",
    "ProgressBarCallback",
    "TeacherLoggerCallback",
    "TestSetEvalCallback",
    "latest_checkpoint",
]

LATEST = "latest.json"


def _write_json(path: Path, data: dict[str, Any]) -> None:
    atomic_write_text(path, json.dumps(data, indent=1))


def latest_checkpoint(save_dir: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The newest complete checkpoint's state (``None`` if there is none); paths are absolute."""
    save_dir = Path(save_dir)
    latest = save_dir / LATEST
    if not latest.is_file():
        return None
    pointer = json.loads(latest.read_text(encoding="utf-8"))
    state = json.loads((save_dir / pointer["state"]).read_text(encoding="utf-8"))
    for key in ("model", "teacher", "replay_buffer"):
        if state.get(key):
            state[key] = str(save_dir / state[key])
            if not Path(state[key]).is_file():
                raise FileNotFoundError(f"checkpoint file {state[key]} is missing")
    return state


class TeacherLoggerCallback(BaseCallback):
    """Record ``teacher.metrics()`` as ``teacher/<name>`` after each rollout.

    Parameters
    ----------
    teacher:
        The teacher whose metrics are logged.
    curriculum:
        Optional :class:`spalp.rl.vec.CurriculumVecEnv`: its episode count is logged as
        ``curriculum/episodes``.
    prefix:
        Logger key prefix of the teacher's metrics.
    """

    def __init__(self, teacher: Any, curriculum: Any = None, prefix: str = "teacher/"):
        super().__init__()
        self.teacher, self.curriculum, self.prefix = teacher, curriculum, prefix

    def record(self) -> None:
        """Record the metrics now (SB3 writes them at its next ``dump``)."""
        for name, value in self.teacher.metrics().items():
            self.logger.record(f"{self.prefix}{name}", float(value))
        if self.curriculum is not None:
            self.logger.record("curriculum/episodes", self.curriculum.n_reported_)
            last = getattr(self.curriculum, "last_task_", None)
            if last is not None:
                for name, value in zip(self.teacher.task_space.names, last, strict=True):
                    self.logger.record(f"curriculum/last_task/{name}", float(value))

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.record()


class CurriculumCheckpointCallback(BaseCallback):
    """Save model, teacher and curriculum state under ``save_dir`` with the step in the names.

    Files: ``model_<step>.zip``, ``teacher_<step>.npz``, ``state_<step>.json`` (step counter, tasks
    in flight, file names), optionally ``replay_buffer_<step>.pkl`` (only the newest is kept), then
    ``latest.json`` pointing at the state file, written last and atomically: a checkpoint is
    complete once ``latest.json`` names it.

    Parameters
    ----------
    save_dir:
        Folder of the checkpoint files.
    teacher:
        The teacher (``save(path)``).
    curriculum:
        Optional :class:`spalp.rl.vec.CurriculumVecEnv` whose tasks in flight are saved.
    save_freq:
        Save when the env step count crosses a multiple of it; ``None`` saves at every call of
        ``on_step`` (use it as the ``callback_after_eval`` of :class:`TestSetEvalCallback`).
    keep_models:
        Keep only the newest ``keep_models`` model files (0 keeps all); teacher states are all kept.
    save_replay_buffer:
        Also save the replay buffer (large: about 0.4 GB per million walker transitions).
    extra:
        JSON-able data stored in every state file.
    """

    def __init__(
        self,
        save_dir: str | os.PathLike[str],
        teacher: Any,
        curriculum: Any = None,
        *,
        save_freq: int | None = None,
        keep_models: int = 0,
        save_replay_buffer: bool = False,
        extra: dict[str, Any] | None = None,
    ):
        super().__init__()
        if save_freq is not None and save_freq < 1:
            raise ValueError(f"save_freq must be a positive integer or None, got {save_freq!r}")
        self.save_dir = Path(save_dir)
        self.teacher, self.curriculum = teacher, curriculum
        self.save_freq, self.keep_models = save_freq, int(keep_models)
        self.save_replay_buffer = save_replay_buffer
        self.extra = dict(extra or {})
        self.last_saved_step: int | None = None

    def _on_step(self) -> bool:
        n = self.num_timesteps
        if self.save_freq is None:
            self.save(n)
        elif self.last_saved_step is None or n // self.save_freq > self.last_saved_step // (
            self.save_freq
        ):
            if n >= self.save_freq:
                self.save(n)
        return True

    def save(self, step: int) -> Path:
        """Write a checkpoint at env step ``step``; returns the state file's path."""
        d = self.save_dir
        d.mkdir(parents=True, exist_ok=True)
        model_name, teacher_name = f"model_{step}.zip", f"teacher_{step}.npz"
        self.model.save(d / model_name)
        self.teacher.save(d / teacher_name)
        buffer_name = None
        if self.save_replay_buffer:
            buffer_name = f"replay_buffer_{step}.pkl"
            self.model.save_replay_buffer(d / buffer_name)
        state = {
            "step": int(step),
            "model": model_name,
            "teacher": teacher_name,
            "replay_buffer": buffer_name,
            "teacher_episodes": int(getattr(self.teacher, "n_episodes_", 0)),
            "curriculum": self.curriculum.state_dict() if self.curriculum is not None else None,
            **self.extra,
        }
        state_path = d / f"state_{step}.json"
        _write_json(state_path, state)
        _write_json(d / LATEST, {"step": int(step), "state": state_path.name})
        self.last_saved_step = int(step)
        self._prune(step)
        return state_path

    def _prune(self, step: int) -> None:
        def steps(pattern: str) -> list[tuple[int, Path]]:
            rx = re.compile(pattern)
            found = [(rx.fullmatch(p.name), p) for p in self.save_dir.iterdir()]
            return sorted((int(m.group(1)), p) for m, p in found if m)

        if self.keep_models > 0:
            for s, p in steps(r"model_(\d+)\.zip")[: -self.keep_models]:
                if s != step:
                    p.unlink(missing_ok=True)
        for s, p in steps(r"replay_buffer_(\d+)\.pkl"):
            if s != step:
                p.unlink(missing_ok=True)


class TestSetEvalCallback(EventCallback):
    """Evaluate on a fixed test set every ``eval_every`` env steps and at the end of training.

    Parameters
    ----------
    evaluate:
        ``evaluate(model) -> EvaluationResult`` (or :class:`~spalp.rl.evaluation.SuccessEvaluation`:
        anything with ``scalars()`` and ``headline()`` that ``log.append`` takes).
    eval_every:
        Evaluate when the env step count crosses a multiple of it.
    log:
        The CSV (:class:`spalp.rl.evaluation.EvaluationLog` or ``RateLog``).
    callback_after_eval:
        Called (its ``on_step``) right after each evaluation row is written.
    last_step:
        Step of the last evaluation already done (a resumed run passes its checkpoint step).
    final:
        Also evaluate when training ends, unless that step was just evaluated.
    """

    __test__ = False  # not a pytest test class despite its name

    def __init__(
        self,
        evaluate: Callable[[Any], EvaluationResult | SuccessEvaluation],
        eval_every: int,
        log: EvaluationLog | RateLog,
        *,
        callback_after_eval: BaseCallback | None = None,
        last_step: int = 0,
        final: bool = True,
    ):
        super().__init__(callback_after_eval)
        if isinstance(eval_every, bool) or int(eval_every) != eval_every or eval_every < 1:
            raise ValueError(f"eval_every must be a positive integer, got {eval_every!r}")
        self.evaluate_fn, self.eval_every, self.log = evaluate, int(eval_every), log
        self.last_step, self.final = int(last_step), final
        self.last_result: EvaluationResult | SuccessEvaluation | None = None

    def run(self) -> EvaluationResult | SuccessEvaluation:
        """Evaluate now, write the row and trigger the child callback."""
        step = self.num_timesteps
        result = self.evaluate_fn(self.model)
        self.log.append(step, result)
        self.last_result, self.last_step = result, step
        # The result says what it measured: percent_mastered and mean_return for the walker,
        # catch_rate_<set> and mean_return_<set> for ball catching.
        for key, value in result.scalars().items():
            self.logger.record(f"eval/{key}", float(value))
        self.logger.dump(step)
        self._on_event()
        return result

    def _on_step(self) -> bool:
        if self.num_timesteps // self.eval_every > self.last_step // self.eval_every:
            self.run()
        return True

    def _on_training_end(self) -> None:
        if self.final and self.num_timesteps > self.last_step:
            self.run()


class ProgressBarCallback(BaseCallback):
    """tqdm bar over env steps, with steps/s, the teacher's episode count and the last evaluation.

    Parameters
    ----------
    total:
        Total env steps of the run; ``initial`` those already done (resume).
    evaluation:
        Optional :class:`TestSetEvalCallback` whose last result is shown.
    teacher:
        Optional teacher whose ``n_episodes_`` is shown.
    """

    def __init__(
        self,
        total: int,
        initial: int = 0,
        evaluation: TestSetEvalCallback | None = None,
        teacher: Any = None,
    ):
        super().__init__()
        self.total, self.initial = int(total), int(initial)
        self.evaluation, self.teacher = evaluation, teacher
        self.bar: Any = None
        self._shown = 0

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(total=self.total, initial=self.initial, unit="step", dynamic_ncols=True)
        self._shown = self.initial

    def _on_step(self) -> bool:
        n = self.num_timesteps
        self.bar.update(n - self._shown)
        self._shown = n
        return True

    def _on_rollout_end(self) -> None:
        post: dict[str, Any] = {}
        if self.teacher is not None:
            post["episodes"] = int(getattr(self.teacher, "n_episodes_", 0))
        if self.evaluation is not None and self.evaluation.last_result is not None:
            post["eval"] = self.evaluation.last_result.headline()
        if post:
            self.bar.set_postfix(post, refresh=False)

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self._on_rollout_end()
            self.bar.close()


class MixtureSnapshotCallback(BaseCallback):
    """Keep every teacher fit's mixture and fit window in ``mixtures.npz`` (for ``spalp plot``).

    At each step, a grown ``len(teacher.fits_)`` means the teacher has refitted: its new mixture
    (``gmm_``) and the fit window (tasks in unit-cube coordinates and the ALP the teacher fitted,
    rebuilt by :func:`spalp.experiments.plots.fit_window`, equal to ``window_alps()`` at the fit)
    are added, and the whole file is rewritten atomically. Layout (the toy runner's):
    ``fit_episodes`` (n,) int64, ``fit_steps`` (n,) int64 (env step at which it was seen),
    ``fit{i}_weights`` (k,), ``fit{i}_means`` (k, d + 1), ``fit{i}_covariances`` (k, d + 1, d + 1),
    ``fit{i}_X`` (w, d + 1), ``task_low`` / ``task_high`` (d,). Only the last fit's mixture is
    kept by a teacher, so of several fits seen in one step only the newest is stored.

    On a resumed run the snapshots of fits up to the checkpoint's last fit are kept and the later
    ones (to be redone) dropped. A teacher without ``fits_`` (random) makes this a no-op.

    Parameters
    ----------
    path:
        The ``mixtures.npz`` file to write (``RUN_DIR/mixtures.npz``).
    teacher:
        The teacher being trained.
    """

    def __init__(self, path: str | os.PathLike[str], teacher: Any):
        super().__init__()
        self.path, self.teacher = Path(path), teacher
        self.snapshots: dict[str, Any] = {}
        self.fit_episodes: list[int] = []
        self.fit_steps: list[int] = []
        self.n_fits_seen = 0
        self.active = getattr(teacher, "fits_", None) is not None
        if self.active:
            self._load_existing()

    def _load_existing(self) -> None:
        """Keep the stored snapshots that the (resumed) teacher's fits still account for."""
        import numpy as np

        fits = self.teacher.fits_
        self.n_fits_seen = len(fits)
        if not self.path.is_file():
            return
        last = int(fits[-1]["episode"]) if fits else -1
        with np.load(self.path) as npz:
            data = {k: npz[k] for k in npz.files}
        episodes = [int(e) for e in data.get("fit_episodes", [])]
        steps = [int(s) for s in data.get("fit_steps", [-1] * len(episodes))]
        for i, (e, s) in enumerate(zip(episodes, steps, strict=True)):
            if e > last:
                break
            for key in ("weights", "means", "covariances", "X"):
                name = f"fit{i}_{key}"
                if name in data:
                    self.snapshots[name] = data[name]
            self.fit_episodes.append(e)
            self.fit_steps.append(s)

    def _on_step(self) -> bool:
        if self.active and len(self.teacher.fits_) > self.n_fits_seen:
            self.n_fits_seen = len(self.teacher.fits_)
            self.snapshot()
        return True

    def snapshot(self) -> Path:
        """Add the teacher's last fit and rewrite the file; returns its path."""
        import io

        import numpy as np

        from spalp._atomic import atomic_write_bytes
        from spalp.experiments.plots import snapshot_arrays

        i = len(self.fit_episodes)
        snapshot_arrays(self.teacher, self.snapshots, i)
        self.fit_episodes.append(int(self.teacher.fits_[-1]["episode"]))
        self.fit_steps.append(int(self.num_timesteps))
        data = {
            **self.snapshots,
            "fit_episodes": np.asarray(self.fit_episodes, dtype=np.int64),
            "fit_steps": np.asarray(self.fit_steps, dtype=np.int64),
            "task_low": np.asarray(self.teacher.task_space.low, dtype=np.float64),
            "task_high": np.asarray(self.teacher.task_space.high, dtype=np.float64),
        }
        buf = io.BytesIO()
        np.savez_compressed(buf, **data)
        return atomic_write_bytes(self.path, buf.getvalue())
