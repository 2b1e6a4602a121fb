"""Curriculum training of a Stable-Baselines3 student (SAC or PPO), resuming, re-evaluation.

A run directory (see :mod:`spalp.rl.run_files`) holds::

    RUN_DIR/run.json          the run's settings (profile, teacher, seed, n_envs, resolved config)
    RUN_DIR/evaluation.csv    one row per evaluation: step, percent_mastered, return_00 ... (walker)
                              or step, catch_rate_target, catch_rate_uniform, mean_return_target,
                              mean_return_uniform (ball catching; rates in percent)
    RUN_DIR/tb/               TensorBoard event files (SB3's, plus teacher/, curriculum/, eval/)
    RUN_DIR/checkpoints/      model_<step>.zip, teacher_<step>.npz, state_<step>.json, latest.json

Every ``eval_every`` env steps (and at the end) the policy is evaluated on the test set, the row is
written, then a checkpoint is saved (:mod:`spalp.rl.checkpoints` lists its files): for SAC right
away, for PPO at the end of that rollout, with the rollout, the random streams and the env
workers. ``resume=True`` continues from the newest complete checkpoint: the model, the teacher
(bit-for-bit), the tasks in flight and the step counter; evaluation rows written after that
checkpoint are dropped and redone. A PPO run goes on bit for bit like the uninterrupted run (the
pending update first, then the saved env workers mid-episode). A SAC run restarts the interrupted
episodes; its replay buffer is restored only when the run saved it (``[checkpoint]
save_replay_buffer = true``); otherwise the resumed student refills an empty buffer (its gradient
steps start again at once, without a new warm-up).

A session's steps: check the arguments, lock the run directory (:func:`spalp.rl.run_files.
run_lock`), plan it (settings and the resume check, :func:`spalp.rl.run_plan.plan_run`), build
or restore the teacher (:mod:`spalp.rl.teachers`), read the evaluation rows, check the device,
build or load the vec env and the model (every checkpoint file read and checked), warn about
futile settings (:mod:`spalp.rl.preflight`); only then write ``run.json``, set up the callbacks
and learn. A refused session leaves the run directory as it was, and one refused before the
device check has not imported torch. The student is the profile's ``algo`` unless ``algo=``
names another (:mod:`spalp.rl.students`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from spalp.records import SUMMARY, evaluation_metrics, teacher_label, write_format, write_json
from spalp.rl.config import TRAIN_ARGS, VEC_ENV_KINDS
from spalp.rl.environment import ProfileEnv, check_env, env_kwargs
from spalp.rl.eval_logs import EvaluationLog, RateLog
from spalp.rl.evaluator import Evaluator
from spalp.rl.gym_profiles import resolve_profile
from spalp.rl.preflight import warn_futile_settings
from spalp.rl.profiles import TrainingProfile
from spalp.rl.reevaluate import evaluate
from spalp.rl.run_files import (
    CKPT_DIR,
    EVAL_FILE,
    REEVAL_FILE,
    RUN_FILE,
    RunLockedError,
    run_lock,
)
from spalp.rl.run_plan import RunPlan, plan_run
from spalp.rl.sac import TORCH_THREADS, init_hold_position, sac_kwargs, using_torch_threads
from spalp.rl.teachers import make_teacher, start_teacher, teacher_options
from spalp.rl.wandb_log import RUN_ID_KEY, WandbSettings, check_wandb
from spalp.schema import check_value
from spalp.teachers import Teacher, get_class

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.callbacks import CallbackList

    from spalp.rl.vec import CurriculumVecEnv

__all__ = [
    "CKPT_DIR",
    "EVAL_FILE",
    "REEVAL_FILE",
    "RUN_FILE",
    "RunLockedError",
    "evaluate",
    "init_hold_position",
    "train",
]

# Names of the modules this one was split into, kept for code that imports them from here
# (benchmarks/ball_catching_speed.py imports _sac_kwargs and _teacher_options).
_make_teacher = make_teacher
_teacher_options = teacher_options
_sac_kwargs = sac_kwargs


@dataclass(frozen=True)
class _Session:
    """The checked arguments of one :func:`train` call (see its parameters)."""

    steps: int
    eval_every: int
    n_envs: int
    seed: int
    reward_bound: float | None
    config: str | os.PathLike[str] | dict[str, Any] | None
    resume: bool
    vec_env: str
    progress: bool
    start_method: str | None
    torch_threads: int
    algo: str
    wandb: WandbSettings | None = None


def train(
    env_id: str | TrainingProfile | None,
    teacher_name: str,
    *,
    steps: int,
    eval_every: int,
    n_envs: int = 1,
    seed: int = 0,
    out: str | os.PathLike[str],
    reward_bound: float | None = None,
    config: str | os.PathLike[str] | dict[str, Any] | None = None,
    resume: bool = False,
    vec_env: str = "dummy",
    progress: bool = True,
    start_method: str | None = None,
    torch_threads: int = 1,
    algo: str | None = None,
    wandb: bool = False, wandb_project: str | None = None, wandb_mode: str | None = None,
) -> Path:  # fmt: skip
    """Train a student (SAC or PPO) with a curriculum teacher; returns the run directory.

    Parameters
    ----------
    env_id:
        A profile's name or Gymnasium id (``"stump-tracks"``), ``"gym:<ID>"`` with the config's
        ``[env.task]``, or a :class:`~spalp.rl.profiles.TrainingProfile` (``gym_profile``).
    teacher_name:
        ``"random"``, ``"alp-gmm"`` or ``"spalp"`` (any registered teacher).
    steps:
        Total env steps (transitions over all workers) of the run, resumed part included.
        Warns (:class:`~spalp.rl.preflight.TrainingSetupWarning`) before training when it
        cannot pass SAC's ``learning_starts`` or may not reach the teacher's first fit.
    eval_every:
        Env steps between test-set evaluations (each followed by a checkpoint).
    n_envs:
        Number of env workers sharing the teacher.
    seed:
        Seed of the teacher, of the SAC student (SB3 seeds torch with it) and of the training envs
        (worker ``i`` starts from ``seed + i``). Test episodes use ``[evaluation] seed``.
    out:
        Run directory (created). An existing run there needs ``resume=True``.
    reward_bound:
        SPALP's ``r_b`` (e.g. ``-0.1``); only for ``teacher_name="spalp"``.
    config:
        Config file (TOML / YAML / JSON) or mapping, see :mod:`spalp.rl.config`.
    resume:
        Continue the run in ``out`` from its newest checkpoint (``steps`` may be larger than
        before; the other settings must match those in ``run.json``).
    vec_env:
        ``"dummy"`` or ``"subproc"``.
    progress:
        Show a tqdm progress bar (and one per test-set evaluation).
    start_method:
        Multiprocessing start method for ``vec_env="subproc"``.
    torch_threads:
        Torch intra-op threads while training (``torch.set_num_threads``; the previous count is
        restored afterwards). Default 1: with one thread per core SB3 SAC ran 5-13x slower here.
    algo:
        The student, ``"sac"`` or ``"ppo"`` (``None``: the profile's; ``"ppo"`` for the point
        mass, ``"sac"`` otherwise). Fixed for the run: a resumed run keeps its algorithm.
    wandb, wandb_project, wandb_mode:
        Log to Weights & Biases, its project and mode (SB3 students; :mod:`spalp.rl.wandb_log`).
    """
    profile = env_id if isinstance(env_id, TrainingProfile) else resolve_profile(
        env_id, config=config, out=out, resume=resume, algo=algo)  # fmt: skip
    session = _check_session(
        algo=profile.algo if algo is None else algo,
        steps=steps, eval_every=eval_every, n_envs=n_envs, seed=seed, reward_bound=reward_bound,
        config=config, resume=resume, vec_env=vec_env, progress=progress,
        start_method=start_method, torch_threads=torch_threads,
        wandb=check_wandb(wandb, wandb_project, wandb_mode),
    )  # fmt: skip
    teacher_key = get_class(teacher_name).name  # canonical name; ValueError if unknown
    own_loop = _own_loop(session, profile, teacher_key, out)
    if own_loop is not None:
        return own_loop
    with run_lock(Path(out), resume=resume):
        return _train_locked(profile, teacher_key, Path(out), session)


def _own_loop(
    s: _Session, profile: TrainingProfile, teacher_key: str, out: Any
) -> Path | None:
    """The run of a student with a loop of its own (``jax-ppo``), or ``None`` for SB3 ones."""
    from spalp.rl.students import get_student

    student = get_student(s.algo)
    if student.trains is None:
        return None
    defaults = {"vec_env": "dummy", "torch_threads": 1, "start_method": None, "wandb": None}
    for name, default in defaults.items():
        value = getattr(s, name)
        if value != default:
            value = True if name == "wandb" else value
            raise ValueError(f"{name} = {value!r} applies to the SB3 students, not {s.algo}")
    return student.trains(
        profile, teacher_key, steps=s.steps, eval_every=s.eval_every, n_envs=s.n_envs,
        seed=s.seed, out=out, reward_bound=s.reward_bound, config=s.config, resume=s.resume,
        progress=s.progress,
    )  # fmt: skip


def _check_session(**kwargs: Any) -> _Session:
    """Validate :func:`train`'s arguments with the shared schema (``ValueError`` naming the key)."""
    from spalp.rl.students import get_student

    get_student(kwargs["algo"])  # ValueError naming the students
    for key in ("steps", "eval_every", "n_envs", "seed"):
        kwargs[key] = check_value(kwargs[key], TRAIN_ARGS[key], key)
    kwargs["torch_threads"] = check_value(kwargs["torch_threads"], TORCH_THREADS, "torch_threads")
    if kwargs["vec_env"] not in VEC_ENV_KINDS:
        raise ValueError(f"vec_env must be one of {VEC_ENV_KINDS}, got {kwargs['vec_env']!r}")
    return _Session(**kwargs)


def _train_locked(
    profile: TrainingProfile, teacher_key: str, run_dir: Path, session: _Session
) -> Path:
    """The body of :func:`train`, run while this process holds the run directory's lock.

    Everything is checked before anything in ``run_dir`` is written: the arguments and the
    config (before torch and Stable-Baselines3 are imported), then every file a resume reads
    (the checkpoint's model, teacher, student state and env workers, ``evaluation.csv``, the fit
    log). A refused session leaves the run directory as it was.
    """
    from spalp.rl.students import check_device

    s = session
    plan = plan_run(
        profile, teacher_key, run_dir, steps=s.steps, n_envs=s.n_envs, seed=s.seed,
        reward_bound=s.reward_bound, config=s.config, resume=s.resume, algo=s.algo,
        eval_every=s.eval_every,
    )  # fmt: skip
    _check_student_config(s.algo, plan.cfg)
    options = teacher_options(profile, teacher_key, s.reward_bound, plan.cfg)
    evaluator = Evaluator(profile, plan.cfg, progress=s.progress)
    max_episode_steps = check_env(profile, plan.cfg)
    # Build the teacher before writing anything, so that bad options leave no half-made run.
    try:
        teacher = start_teacher(profile, teacher_key, options, s.seed, plan.checkpoint)
    except ValueError as exc:
        if plan.checkpoint is not None:  # a damaged checkpoint: the message names the file
            raise
        where = (
            f"the {profile.name} profile's {teacher_key} teacher"
            if plan.source == "no config"
            else f"{plan.source}, [teacher] / [teacher.{teacher_key}]"
        )
        raise ValueError(f"{where}: {exc}") from None
    log = evaluator.log(run_dir / EVAL_FILE)  # reads and checks the rows already there
    check_device(plan.cfg[s.algo]["device"], plan.device_source(s.algo))  # imports torch
    with using_torch_threads(s.torch_threads):
        student = _open_student(profile, plan, teacher, s)
        try:
            learning_starts = plan.cfg["sac"]["learning_starts"] if s.algo == "sac" else None
            warn_futile_settings(
                steps=s.steps, start=plan.start, n_envs=s.n_envs, teacher=teacher,
                learning_starts=learning_starts, max_episode_steps=max_episode_steps,
            )  # fmt: skip
            callbacks = _callbacks(run_dir, plan, teacher, student, evaluator, log, s)
            # Everything is read and checked: from here on the run directory changes.
            settings = _write_run_file(run_dir, profile, plan, options, s)
            evaluator.write_record(run_dir)
            with _tracker(run_dir, settings, s) as tracker:
                _learn(run_dir, plan, student, log, callbacks, s, tracker)
        finally:
            student.venv.close()
    _write_summary(run_dir, profile, teacher_key, options, s)
    return run_dir


def _check_student_config(algo: str, cfg: dict[str, Any]) -> None:
    """``ValueError`` for settings the run's student cannot honour."""
    from spalp.rl.students import get_student

    if cfg["checkpoint"]["save_replay_buffer"] and not get_student(algo).off_policy:
        raise ValueError(
            f"[checkpoint] save_replay_buffer = true, but the {algo} student has no replay buffer"
        )


def _write_summary(
    run_dir: Path, profile: TrainingProfile, teacher_key: str, options: dict[str, Any], s: _Session
) -> None:
    """``summary.json`` (the run is complete): the final evaluation's metrics and the run's keys,
    as a sweep run's summary has them, so ``spalp results`` reads a training directory too."""
    label = teacher_label(teacher_key, options)
    write_json(run_dir / SUMMARY, {
        **evaluation_metrics(run_dir), "kind": profile.name, "teacher": teacher_key,
        "seed": s.seed, "episodes": s.steps, "algo": s.algo,
        "labels": {"env": profile.name, "teacher": label},
    })  # fmt: skip


def _write_run_file(
    run_dir: Path,
    profile: TrainingProfile,
    plan: RunPlan,
    options: dict[str, Any],
    session: _Session,
) -> dict[str, Any]:
    """``run.json``: the run's fixed settings and what this session was started with; returned.

    Also marks the directory's records format, and removes the ``summary.json`` of an earlier
    session: the run is complete again only when this session has reached ``steps``. The wandb
    run id of an earlier session is kept (a new one is made for a first ``wandb`` session).
    """
    run_id = _stored_wandb_id(run_dir)  # a fresh run has no run.json (plan_run checks)
    if run_id is None and session.wandb is not None:
        from spalp.rl.wandb_log import new_run_id

        run_id = new_run_id()
    run_dir.mkdir(parents=True, exist_ok=True)
    write_format(run_dir, profile.name)
    (run_dir / SUMMARY).unlink(missing_ok=True)
    settings = {
        **plan.settings,
        "env_id": profile.env_id,
        "teacher_options": options,
        "steps": session.steps,
        "eval_every": session.eval_every,
        "vec_env": session.vec_env,
        "resolved_config": plan.cfg,
        "profile_source": profile.source,
        **({} if run_id is None else {RUN_ID_KEY: run_id}),
    }
    write_json(run_dir / RUN_FILE, settings)
    return settings


def _stored_wandb_id(run_dir: Path) -> str | None:
    """The wandb run id in ``run_dir``'s ``run.json`` (a run resumed), or ``None``."""
    from spalp.records import read_json

    path = run_dir / RUN_FILE
    if not path.is_file():
        return None
    run_id = read_json(path).get(RUN_ID_KEY)
    return run_id if isinstance(run_id, str) and run_id.isascii() and run_id.isalnum() else None


def _tracker(run_dir: Path, settings: dict[str, Any], s: _Session) -> Any:
    """The session's wandb run (:func:`~spalp.rl.wandb_log.wandb_run`), or a null context."""
    from contextlib import nullcontext

    if s.wandb is None:
        return nullcontext(None)
    from spalp.rl.wandb_log import wandb_run

    return wandb_run(s.wandb, run_dir, settings, settings[RUN_ID_KEY])


@dataclass
class _OpenStudent:
    """The student of a session: its vec env, its model and where it starts.

    ``state``: the checkpoint's ``student_<step>.npz`` (random streams, pending rollout) when
    there is one, checked against ``model``.
    """

    venv: CurriculumVecEnv
    model: BaseAlgorithm
    start: int
    state: dict[str, Any] | None


def _open_student(
    profile: TrainingProfile, plan: RunPlan, teacher: Teacher, s: _Session
) -> _OpenStudent:
    """The curriculum vec env and the student (new, or the checkpoint's), all files checked.

    Writes nothing. A checkpoint with the env workers' state (``envs_<step>.npz``) rebuilds the
    workers mid-episode; without it the interrupted episodes restart on their tasks.
    """
    from spalp.rl.checkpoints import read_env_states, read_student_state
    from spalp.rl.students import get_student
    from spalp.rl.vec import make_curriculum_vec_env

    ckpt = plan.checkpoint
    workers = None
    if ckpt is not None and ckpt["envs"] is not None:
        workers = read_env_states(ckpt["envs"], s.n_envs)
    kwargs = env_kwargs(plan.cfg, profile, evaluation=False)
    venv = make_curriculum_vec_env(
        ProfileEnv(profile, kwargs) if profile.task_params else profile.env_id, teacher,
        s.n_envs, vec_env=s.vec_env,
        # A resumed run must not replay the env randomness of the run's beginning.
        seed=s.seed + plan.start, env_kwargs=kwargs, start_method=s.start_method,
        discount=profile.return_discount, worker_states=workers,
    )  # fmt: skip
    student = get_student(s.algo)
    try:
        if ckpt is None:
            hold = profile.hold_position_init
            model = student.new(venv, plan.cfg, s.n_envs, s.seed, hold_position=hold)
            return _OpenStudent(venv, model, 0, None)
        try:
            venv.load_state_dict(ckpt["curriculum"], running=workers is not None)
        except ValueError as exc:
            raise ValueError(f"{ckpt['state_file']}: {exc}") from None
        model = _load_student(student, ckpt, venv, plan.cfg)
        if workers is None:
            # SB3's load reseeds the envs with the run's seed: reseed them with seed + step, so
            # that the restarted episodes do not replay the env randomness of the run's start.
            venv.seed(s.seed + plan.start)
        state = None if ckpt["student"] is None else read_student_state(ckpt["student"], model)
        return _OpenStudent(venv, model, plan.start, state)
    except BaseException:
        venv.close()
        raise


def _load_student(student: Any, ckpt: dict[str, Any], venv: Any, cfg: dict[str, Any]) -> Any:
    """``student.load`` of the checkpoint's model, checked against the state file's step."""
    from spalp.rl.checkpoints import CheckpointError

    model = student.load(ckpt, venv, cfg)  # CheckpointError naming a damaged file
    if int(model.num_timesteps) != int(ckpt["step"]):
        raise CheckpointError(
            f"checkpoint file {ckpt['model']} holds a model at step {model.num_timesteps}, "
            f"{ckpt['state_file']} says {ckpt['step']}; the checkpoint is damaged"
        )
    return model


def _learn(
    run_dir: Path,
    plan: RunPlan,
    student: _OpenStudent,
    log: EvaluationLog | RateLog,
    callbacks: CallbackList,
    s: _Session,
    tracker: Any = None,
) -> None:
    """Drop the evaluation rows to be redone, then train up to ``s.steps`` env steps.

    ``tracker``: an extra SB3 logger output format (the wandb run's), or ``None``.
    """
    from spalp.rl.checkpoints import restore_student_state
    from spalp.rl.sac import set_run_logger

    model, start = student.model, student.start
    # Rows after the checkpoint are redone (all of them in a fresh run, or one killed before
    # its first checkpoint).
    log.truncate_after(plan.start if plan.checkpoint is not None else -1)
    set_run_logger(model, run_dir, plan.cfg, start)
    if tracker is not None:
        model.logger.output_formats.append(tracker)
    if s.steps > start:
        if student.state is not None:  # the random streams, then the update still to be made
            restore_student_state(model, student.state, s.steps)
        model.learn(
            total_timesteps=s.steps - start,
            callback=callbacks,
            reset_num_timesteps=plan.checkpoint is None,
            progress_bar=False,
        )


def _callbacks(
    run_dir: Path,
    plan: RunPlan,
    teacher: Teacher,
    student: _OpenStudent,
    evaluator: Evaluator,
    log: EvaluationLog | RateLog,
    s: _Session,
) -> CallbackList:
    """Teacher metrics, evaluation + checkpoint, mixture snapshots, progress: a ``CallbackList``.

    An off-policy student (SAC) is checkpointed right after each evaluation; an on-policy one
    (PPO) at the end of that evaluation's rollout (:class:`~spalp.rl.callbacks.
    RolloutCheckpointCallback`). Reads the fit log (``fits.csv``) of a resumed run; writes
    nothing.
    """
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    from spalp.rl.callbacks import (
        CurriculumCheckpointCallback,
        FitLogCallback,
        RolloutCheckpointCallback,
        TeacherLoggerCallback,
        TestSetEvalCallback,
        TrainingProgressCallback,
    )
    from spalp.rl.students import get_student

    start, venv = student.start, student.venv
    off_policy = get_student(s.algo).off_policy
    checkpoint = CurriculumCheckpointCallback(
        run_dir / CKPT_DIR,
        teacher,
        venv,
        keep_models=plan.cfg["checkpoint"]["keep_models"],
        save_replay_buffer=plan.cfg["checkpoint"]["save_replay_buffer"],
        save_student_state=not off_policy,
    )
    evaluation = TestSetEvalCallback(
        evaluator, s.eval_every, log, callback_after_eval=checkpoint if off_policy else None,
        last_step=start,
    )  # fmt: skip
    callbacks: list[BaseCallback] = [TeacherLoggerCallback(teacher, venv), evaluation]
    # Every teacher fit in fits.csv and mixtures.npz (the records layer's fit log).
    callbacks.append(FitLogCallback(run_dir, teacher))
    if s.progress:
        callbacks.append(TrainingProgressCallback(s.steps, start, evaluation, teacher))
    if not off_policy:  # last: after the evaluation's own end-of-training row
        callbacks.append(
            RolloutCheckpointCallback(checkpoint, evaluation, s.steps, saved_step=start)
        )
    return CallbackList(callbacks)
