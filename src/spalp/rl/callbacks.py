"""Stable-Baselines3 callbacks for curriculum training.

- :class:`TeacherLoggerCallback`: ``teacher.metrics()`` to SB3's logger under ``teacher/`` (so they
  appear in TensorBoard) after every rollout, plus the last reported task under ``curriculum/``.
- :class:`CurriculumCheckpointCallback`: model, teacher state and curriculum state (tasks in flight,
  step counter) with the same step number in their file names; ``latest.json`` is written last and
  names the newest complete checkpoint.
- :class:`RolloutCheckpointCallback`: takes an on-policy student's (PPO's) checkpoint after each
  evaluation where nothing is in flight: at the end of the rollout (the rollout saved with it,
  before the update it feeds), or at the end of training.
- :class:`TestSetEvalCallback`: evaluates the policy on a fixed test set every ``eval_every`` env
  steps, logs the result's scalars (``eval/percent_mastered`` for the walker,
  ``eval/catch_rate_target`` ... for ball catching), appends the CSV row and then triggers its
  child callback (the checkpoint), so a checkpoint always follows its evaluation row.
- :class:`TrainingProgressCallback`: a tqdm bar with steps/s, episodes and the latest evaluation.
- :class:`FitLogCallback`: every teacher fit in the run's ``fits.csv`` and ``mixtures.npz``
  (:mod:`spalp.records.fits`, the files ``spalp plot`` reads).
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from stable_baselines3.common.callbacks import BaseCallback, EventCallback

from spalp._atomic import atomic_write_bytes
from spalp._paths import check_not_link, safe_dir
from spalp._progress import progress_bar
from spalp.records import LATEST, FitLog, checkpoint_file, checkpoint_steps, write_json, write_npz
from spalp.rl.checkpoints import env_states_array, latest_checkpoint, student_state
from spalp.rl.evaluation import EvaluationLog, EvaluationResult, RateLog, SuccessEvaluation
from spalp.teachers import FitRecord, Teacher

if TYPE_CHECKING:
    from spalp.rl.vec import CurriculumVecEnv

__all__ = [
    "CurriculumCheckpointCallback",
    "FitLogCallback",
    "RolloutCheckpointCallback",
    "TeacherLoggerCallback",
    "TestSetEvalCallback",
    "TrainingProgressCallback",
    "latest_checkpoint",
]

def _save_atomically(save: Any, path: Path) -> None:
    """``save(file)`` (SB3's ``save`` / ``save_replay_buffer``) into memory, then atomically to
    ``path``: a killed process never leaves half a zip, and a link at ``path`` is replaced."""
    buf = io.BytesIO()
    save(buf)
    atomic_write_bytes(path, buf.getvalue())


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

    def __init__(self, teacher: Teacher, curriculum: Any = None, prefix: str = "teacher/"):
        super().__init__()
        self.teacher, self.curriculum, self.prefix = teacher, curriculum, prefix

    def record(self) -> None:
        """Record the metrics now (SB3 writes them at its next ``dump``).

        Non-finite values are left out rather than drawn as spikes: SPALP's ``alpha`` is ``inf``
        while its squashing is off, which ``teacher/regularized`` (0) shows.
        """
        for name, value in self.teacher.metrics().items():
            if math.isfinite(value):
                self.logger.record(f"{self.prefix}{name}", float(value))
        if self.curriculum is not None:
            self.logger.record("curriculum/episodes", self.curriculum.n_reported_)
            last = self.curriculum.last_task_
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
    in flight, file names), optionally ``replay_buffer_<step>.pkl`` (only the newest is kept), and
    ``vecnormalize_<step>.pkl`` when a ``VecNormalize`` is in the model's env stack (its running
    statistics, SB3's format; reload them with ``VecNormalize.load(path, venv)``; only the newest
    is kept), then ``latest.json`` pointing at the state file, written last and atomically: a
    checkpoint is complete once ``latest.json`` names it.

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
    save_student_state:
        Also save ``student_<step>.npz`` (the global random streams and, when :meth:`save` is
        told so, the rollout awaiting its update; :func:`spalp.rl.checkpoints.student_state`) and
        ``envs_<step>.npz`` (the env workers mid-episode, when they can be pickled with their
        state): what an on-policy student needs to go on bit for bit. Only the newest is kept.
    extra:
        JSON-able data stored in every state file.
    """

    def __init__(
        self,
        save_dir: str | os.PathLike[str],
        teacher: Teacher,
        curriculum: CurriculumVecEnv | None = None,
        *,
        save_freq: int | None = None,
        keep_models: int = 0,
        save_replay_buffer: bool = False,
        save_student_state: bool = False,
        extra: dict[str, Any] | None = None,
    ):
        super().__init__()
        if save_freq is not None and save_freq < 1:
            raise ValueError(f"save_freq must be a positive integer or None, got {save_freq!r}")
        self.save_dir = Path(save_dir)
        self.teacher, self.curriculum = teacher, curriculum
        self.save_freq, self.keep_models = save_freq, int(keep_models)
        self.save_replay_buffer = save_replay_buffer
        self.save_student_state = save_student_state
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

    def save(self, step: int, *, rollout_pending: bool = False) -> Path:
        """Write a checkpoint at env step ``step``; returns the state file's path.

        ``rollout_pending``: the model's rollout buffer holds a rollout not yet trained on (saved
        in ``student_<step>.npz``; only with ``save_student_state``).
        """
        d = safe_dir(self.save_dir.parent, self.save_dir)  # never a link left in the run dir
        model_name, teacher_name = checkpoint_file("model", step), checkpoint_file("teacher", step)
        _save_atomically(self.model.save, d / model_name)
        self.teacher.save(d / teacher_name)
        buffer_name = None
        if self.save_replay_buffer:
            buffer_name = checkpoint_file("replay_buffer", step)
            _save_atomically(self.model.save_replay_buffer, d / buffer_name)
        normalize_name = self._save_vec_normalize(d, step)
        student_name = envs_name = None
        if self.save_student_state:
            student_name = checkpoint_file("student", step)
            write_npz(d / student_name, student_state(self.model, rollout_pending=rollout_pending))
            workers = self.curriculum.worker_states() if self.curriculum is not None else None
            if workers is not None:
                envs_name = checkpoint_file("envs", step)
                write_npz(d / envs_name, env_states_array(workers))
        state = {
            "step": int(step),
            "model": model_name,
            "teacher": teacher_name,
            "replay_buffer": buffer_name,
            "vecnormalize": normalize_name,
            "student": student_name,
            "envs": envs_name,
            "teacher_episodes": int(self.teacher.n_episodes_),
            "curriculum": self.curriculum.state_dict() if self.curriculum is not None else None,
            **self.extra,
        }
        state_path = d / checkpoint_file("state", step)
        write_json(state_path, state)
        write_json(d / LATEST, {"step": int(step), "state": state_path.name})
        self.last_saved_step = int(step)
        self._prune(step)
        return state_path

    def _save_vec_normalize(self, d: Path, step: int) -> str | None:
        """``VecNormalize`` statistics (SB3's own file) when one is in the model's env stack."""
        from stable_baselines3.common.vec_env import unwrap_vec_normalize

        env = self.model.get_env()
        normalize = unwrap_vec_normalize(env) if env is not None else None
        if normalize is None:
            return None
        name = checkpoint_file("vecnormalize", step)
        normalize.save(str(check_not_link(d / name, d)))  # SB3 opens the path itself
        return name

    def _prune(self, step: int) -> None:
        if self.keep_models > 0:
            for s, p in checkpoint_steps(self.save_dir, "model")[: -self.keep_models]:
                if s != step:
                    p.unlink(missing_ok=True)
        # Large, or useless once superseded.
        for kind in ("replay_buffer", "vecnormalize", "student", "envs"):
            for s, p in checkpoint_steps(self.save_dir, kind):
                if s != step:
                    p.unlink(missing_ok=True)


class RolloutCheckpointCallback(BaseCallback):
    """Checkpoints of an on-policy student (PPO), taken where nothing is in flight.

    SB3's PPO evaluates (``on_step``, through :class:`TestSetEvalCallback`) in the middle of
    collecting a rollout: the last transition is not yet stored, the update it feeds not yet
    made. A checkpoint taken there loses the rollout. This callback takes the checkpoint of an
    evaluation at the end of its rollout instead (``on_rollout_end``: the buffer full, its
    advantages computed, the policy still the one evaluated), with the rollout and the random
    streams (``student_<step>.npz``) and the env workers (``envs_<step>.npz``); a resumed run
    makes the update first and then collects on. When the rollout is the session's last and
    the final evaluation (after the last update, at ``on_training_end``) is still to come, the
    checkpoint waits for it and is taken at ``on_training_end``, with no rollout pending: a
    checkpoint's model is always the policy its newest evaluation row evaluated.

    Parameters
    ----------
    checkpoint:
        The :class:`CurriculumCheckpointCallback` writing the files (``save_student_state=True``).
    evaluation:
        The :class:`TestSetEvalCallback` (its ``last_step`` says when it last evaluated).
    total_steps:
        The env step count at which this ``learn`` ends (SB3 stops after the rollout reaching it).
    saved_step:
        Step of the newest checkpoint already written (a resumed run's start, 0 for a new one).
    """

    def __init__(
        self,
        checkpoint: CurriculumCheckpointCallback,
        evaluation: TestSetEvalCallback,
        total_steps: int,
        saved_step: int = 0,
    ):
        super().__init__()
        self.checkpoint, self.evaluation = checkpoint, evaluation
        self.total_steps, self.saved_step = int(total_steps), int(saved_step)

    def _init_callback(self) -> None:
        self.checkpoint.init_callback(self.model)

    def _save(self, rollout_pending: bool) -> None:
        if self.evaluation.last_step > self.saved_step:
            self.checkpoint.save(self.num_timesteps, rollout_pending=rollout_pending)
            self.saved_step = self.num_timesteps

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        n, ev = self.num_timesteps, self.evaluation
        final_follows = n >= self.total_steps and ev.final and n > ev.last_step
        if not final_follows:
            self._save(rollout_pending=True)

    def _on_training_end(self) -> None:
        self._save(rollout_pending=False)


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


class TrainingProgressCallback(BaseCallback):
    """Progress over env steps (a tqdm bar on a terminal, a log line per tenth elsewhere: see
    :mod:`spalp._progress`), with steps/s, the teacher's episode count and the last evaluation.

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
        teacher: Teacher | None = None,
    ):
        super().__init__()
        self.total, self.initial = int(total), int(initial)
        self.evaluation, self.teacher = evaluation, teacher
        self.bar: Any = None
        self._shown = 0

    def _on_training_start(self) -> None:
        self.bar = progress_bar(
            self.total, initial=self.initial, desc="training", unit="step", dynamic_ncols=True
        )
        self._shown = self.initial

    def _on_step(self) -> bool:
        n = self.num_timesteps
        if self.bar is not None:
            self.bar.update(n - self._shown)
        self._shown = n
        return True

    def _on_rollout_end(self) -> None:
        post: dict[str, Any] = {}
        if self.teacher is not None:
            post["episodes"] = int(self.teacher.n_episodes_)
        if self.evaluation is not None and self.evaluation.last_result is not None:
            post["eval"] = self.evaluation.last_result.headline()
        if post and self.bar is not None:
            self.bar.set_postfix(post, refresh=False)

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self._on_rollout_end()
            self.bar.close()


class FitLogCallback(BaseCallback):
    """The run's fit log: ``fits.csv`` and ``mixtures.npz`` from every fit the teacher makes.

    It listens to the teacher's fits (:meth:`spalp.teachers.Teacher.add_fit_listener`) and writes
    each :class:`~spalp.teachers.FitRecord` through :class:`spalp.records.FitLog`, the same writer
    as the toy runs' (layout in :mod:`spalp.records.fits`); ``fits.csv`` gets a ``step`` column
    (the env step at which the fit happened). Both files are rewritten at each fit. On a resumed
    run the stored fits the restored teacher had made are kept and the later ones (to be made
    again) dropped. A teacher that never fits (random) writes an empty log.

    Parameters
    ----------
    run_dir: the run directory.
    teacher: the teacher being trained (restored from its checkpoint when resuming).
    """

    def __init__(self, run_dir: str | os.PathLike[str], teacher: Teacher):
        super().__init__()
        self.teacher = teacher
        self.log = FitLog(run_dir, teacher.task_space)
        self.log.resume(teacher.n_episodes_)
        teacher.add_fit_listener(self._on_fit)

    def _on_fit(self, record: FitRecord) -> None:
        self.log(record)
        step = self.model.num_timesteps if self.model is not None else 0
        self.log.rows[-1]["step"] = float(step)
        self.log.flush()

    def _on_training_start(self) -> None:
        self.log.flush()  # a resumed run drops the fits it will make again at once

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self.teacher.remove_fit_listener(self._on_fit)
        self.log.flush()

