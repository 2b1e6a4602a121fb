"""Curriculum training of Stable-Baselines3 SAC, resuming, and re-evaluation of a run.

A run directory holds::

    RUN_DIR/run.json          the run's settings (profile, teacher, seed, n_envs, resolved config)
    RUN_DIR/evaluation.csv    one row per evaluation: step, percent_mastered, return_00 ... (walker)
                              or step, catch_rate_target, catch_rate_uniform, mean_return_target,
                              mean_return_uniform (ball catching; rates in percent)
    RUN_DIR/tb/               TensorBoard event files (SB3's, plus teacher/, curriculum/, eval/)
    RUN_DIR/checkpoints/      model_<step>.zip, teacher_<step>.npz, state_<step>.json, latest.json

Every ``eval_every`` env steps (and at the end) the policy is evaluated on the test set, the row is
written, then a checkpoint is saved. ``resume=True`` continues from the newest complete checkpoint:
the model, the teacher (bit-for-bit), the tasks in flight and the step counter; evaluation rows
written after that checkpoint are dropped and redone. The replay buffer is restored only when the
run saved it (``[checkpoint] save_replay_buffer = true``); otherwise the resumed student refills
an empty buffer (its gradient steps start again at once, without a new warm-up).
"""

from __future__ import annotations

import inspect
import json
import os
from pathlib import Path
from typing import Any

from spalp._atomic import atomic_write_text
from spalp._lock import DirectoryLockedError, directory_lock
from spalp.rl.config import load_config, resolve_config
from spalp.rl.profiles import TrainingProfile, get_profile

__all__ = ["RunLockedError", "evaluate", "init_hold_position", "train"]

RUN_FILE = "run.json"
EVAL_FILE = "evaluation.csv"
REEVAL_FILE = "reevaluation.csv"
CKPT_DIR = "checkpoints"


class RunLockedError(DirectoryLockedError):
    """Another process trains in the run directory (holds ``<run_dir>/.lock``)."""


# Settings that must not change when a run is resumed.
_FIXED_ON_RESUME = ("env", "teacher", "n_envs", "seed", "reward_bound", "config")


def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return value


def _teacher_options(
    profile: TrainingProfile, teacher_name: str, reward_bound: float | None, cfg: dict[str, Any]
) -> dict[str, Any]:
    from spalp.teachers import get_class

    cls = get_class(teacher_name)  # ValueError naming the available teachers
    params = inspect.signature(cls.__init__).parameters
    # Profile defaults < [teacher] options for every teacher < [teacher.<name>] for this one.
    from spalp.teachers import available

    shared = {k: v for k, v in cfg["teacher"].items() if not isinstance(v, dict)}
    for key, value in cfg["teacher"].items():
        if isinstance(value, dict) and key not in available():
            raise ValueError(
                f"config: [teacher.{key}] names no teacher; teachers: {', '.join(available())}"
            )
    own = cfg["teacher"].get(cls.name, {})
    options = {**profile.teacher_options.get(cls.name, {}), **shared, **own}
    if "reward_range" in params and "reward_range" not in options:
        options["reward_range"] = list(profile.reward_range)
    if reward_bound is not None:
        if "reward_bound" not in params:
            raise ValueError(
                f"reward_bound (--reward-bound) applies to the spalp teacher only, not to "
                f"{teacher_name!r}"
            )
        options["reward_bound"] = float(reward_bound)
    if "reward_range" in options:
        options["reward_range"] = tuple(options["reward_range"])
    return options


def _make_teacher(
    profile: TrainingProfile, name: str, options: dict[str, Any], seed: int
) -> Any:
    from spalp.teachers import make

    try:
        return make(name, profile.task_space, seed=seed, **options)
    except TypeError as exc:
        raise ValueError(f"bad [teacher] options {options!r}: {exc}") from exc


def _env_kwargs(cfg: dict[str, Any], profile: TrainingProfile, *, evaluation: bool) -> dict:
    kwargs = {**profile.env_kwargs, **cfg["env"]["kwargs"]}
    limit = cfg["env"]["max_episode_steps"]
    if evaluation and cfg["evaluation"]["max_episode_steps"] is not None:
        limit = cfg["evaluation"]["max_episode_steps"]
    if limit is not None:
        kwargs["max_episode_steps"] = limit
    return kwargs


def _make_env(profile: TrainingProfile, kwargs: dict[str, Any]) -> Any:
    import gymnasium as gym

    import spalp.envs  # noqa: F401 - registers the spalp ids

    return gym.make(profile.env_id, **kwargs)


def _test_tasks(name: str, n: int | None, profile: TrainingProfile) -> Any:
    from spalp.rl.evaluation import load_test_set

    tasks, _ = load_test_set(name)
    if n is not None:
        if n > len(tasks):
            raise ValueError(
                f"[evaluation] n_tasks = {n} but the {profile.name} test set {name} has "
                f"{len(tasks)} tasks"
            )
        tasks = tasks[:n]
    return tasks


def _evaluator(profile: TrainingProfile, cfg: dict[str, Any]) -> tuple[Any, Any]:
    """``(evaluate(model) -> result, make_log(path) -> CSV log)`` for the profile's metric.

    ``"mastery"``: an :class:`~spalp.rl.evaluation.EvaluationResult` on the test set, logged by an
    ``EvaluationLog``. ``"success"``: a :class:`~spalp.rl.evaluation.SuccessEvaluation` over the
    profile's named test sets, logged by a ``RateLog``. Stochastic evaluations draw their action
    noise from ``numpy.random.default_rng([evaluation] seed)``, fresh at every evaluation.
    """
    import numpy as np

    from spalp.rl.evaluation import (
        EvaluationLog,
        RateLog,
        SuccessEvaluation,
        evaluate_tasks,
        sac_predictor,
    )

    n = cfg["evaluation"]["n_tasks"]
    kwargs = _env_kwargs(cfg, profile, evaluation=True)
    seed = cfg["evaluation"]["seed"]
    deterministic = cfg["evaluation"]["deterministic"]
    deterministic = profile.deterministic_eval if deterministic is None else deterministic

    def predictor(model: Any) -> Any:
        rng = None if deterministic else np.random.default_rng(seed)
        return sac_predictor(model, deterministic=deterministic, rng=rng)

    if profile.metric == "mastery":
        tasks = _test_tasks(profile.test_set, n, profile)
        threshold = cfg["evaluation"]["threshold"]
        threshold = profile.mastery_threshold if threshold is None else float(threshold)

        def run(model: Any) -> Any:
            return evaluate_tasks(
                predictor(model),
                lambda: _make_env(profile, kwargs),
                tasks,
                threshold=threshold,
                seed=seed,
            )

        return run, lambda path: EvaluationLog(path, len(tasks))

    sets = {key: _test_tasks(name, n, profile) for key, name in profile.test_sets.items()}

    def run_sets(model: Any) -> Any:
        predict = predictor(model)  # one noise stream over all sets, in order
        results = {
            key: evaluate_tasks(
                predict, lambda: _make_env(profile, kwargs), tasks, seed=seed, batch=100
            )
            for key, tasks in sets.items()
        }
        return SuccessEvaluation(results, prefix=profile.rate_name)

    return run_sets, lambda path: RateLog(path, list(sets), prefix=profile.rate_name)


def init_hold_position(model: Any) -> None:
    """Make a fresh SB3 SAC policy's mean action exactly zero for every observation.

    Zeroes the weights and bias of the actor's mean output layer (``model.policy.actor.mu``, an
    ``nn.Linear``): the pre-squash mean is then 0, ``tanh(0) = 0``, and SB3 maps the squashed 0 to
    the middle of the action box, i.e. to 0 for a symmetric box (ball catching: zero desired
    joint velocities, "hold position"). The log-std head and the critics are left as built, so
    exploration noise is unchanged. The original behaviour-cloned zero actions instead; the
    resulting mean policy is the same.
    """
    import torch

    actor = model.policy.actor
    mu = getattr(actor, "mu", None)
    if not isinstance(mu, torch.nn.Linear):
        raise ValueError(
            f"init_hold_position needs a SAC actor whose mean head is an nn.Linear (no gSDE), "
            f"got {type(mu).__name__}"
        )
    low, high = model.action_space.low, model.action_space.high
    if not (low == -high).all():
        raise ValueError(
            f"init_hold_position needs a symmetric action box (low = -high), got {low} .. {high}"
        )
    with torch.no_grad():
        mu.weight.zero_()
        mu.bias.zero_()


def _sac_kwargs(cfg: dict[str, Any], n_envs: int) -> dict[str, Any]:
    import torch

    sac = cfg["sac"]
    activations = {
        "relu": torch.nn.ReLU,
        "tanh": torch.nn.Tanh,
        "elu": torch.nn.ELU,
        "leaky_relu": torch.nn.LeakyReLU,
    }
    # "auto": n_envs gradient steps per train_freq vec steps (train_freq * n_envs transitions),
    # i.e. one gradient step per 10 transitions with the default train_freq = 10.
    grad = n_envs if sac["gradient_steps"] == "auto" else sac["gradient_steps"]
    return {
        "learning_rate": sac["learning_rate"],
        "buffer_size": sac["buffer_size"],
        "batch_size": sac["batch_size"],
        "gamma": sac["gamma"],
        "tau": sac["tau"],
        "ent_coef": sac["ent_coef"],
        "learning_starts": sac["learning_starts"],
        "train_freq": (sac["train_freq"], "step"),
        "gradient_steps": grad,
        "policy_kwargs": {
            "net_arch": list(sac["net_arch"]),
            "activation_fn": activations[sac["activation"]],
        },
    }


def _write_json(path: Path, data: dict[str, Any]) -> None:
    atomic_write_text(path, json.dumps(data, indent=1) + "\n")


def train(
    env_id: str,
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
) -> Path:
    """Train SAC with a curriculum teacher; returns the run directory.

    Parameters
    ----------
    env_id:
        Training profile name (``"stump-tracks"``, ``"ball-catching"``) or its Gymnasium id.
    teacher_name:
        ``"random"``, ``"alp-gmm"`` or ``"spalp"`` (any registered teacher).
    steps:
        Total env steps (transitions over all workers) of the run, resumed part included.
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
        Show a tqdm progress bar.
    start_method:
        Multiprocessing start method for ``vec_env="subproc"``.
    """
    from spalp.rl.vec import VEC_ENV_KINDS
    from spalp.teachers import get_class

    steps = _positive_int("steps", steps)
    eval_every = _positive_int("eval_every", eval_every)
    n_envs = _positive_int("n_envs", n_envs)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if vec_env not in VEC_ENV_KINDS:
        raise ValueError(f"vec_env must be one of {VEC_ENV_KINDS}, got {vec_env!r}")
    profile = get_profile(env_id)
    teacher_key = get_class(teacher_name).name  # canonical name; ValueError if unknown
    run_dir = Path(out)
    hint = "wait for it to finish, or train into another --out directory"
    # Locked before anything is read or written: two trainings of one run directory would
    # interleave their checkpoints, and the fresh-run check below would race.
    if resume and not (run_dir / RUN_FILE).is_file():  # checked again under the lock
        raise ValueError(f"cannot resume: {run_dir} holds no run ({RUN_FILE} missing)")
    created = not run_dir.exists()
    lock_args = ("training run directory", hint, RunLockedError, "training")
    with directory_lock(run_dir, *lock_args) as lock:
        try:
            return _train_locked(
                profile, teacher_key, steps=steps, eval_every=eval_every, n_envs=n_envs,
                seed=seed, run_dir=run_dir, reward_bound=reward_bound, config=config,
                resume=resume, vec_env=vec_env, progress=progress, start_method=start_method,
            )  # fmt: skip
        except BaseException:
            if created:  # a run refused before it wrote anything leaves no directory behind
                _remove_if_only(run_dir, lock)
            raise


def _remove_if_only(directory: Path, lock: Path) -> None:
    """Remove ``directory`` if it holds nothing but its ``lock`` file (still held: no race)."""
    if [p.name for p in directory.iterdir()] == [lock.name]:
        lock.unlink()
        try:
            directory.rmdir()
        except OSError:  # another process put something there meanwhile: leave it
            pass


def _train_locked(
    profile: TrainingProfile,
    teacher_key: str,
    *,
    steps: int,
    eval_every: int,
    n_envs: int,
    seed: int,
    run_dir: Path,
    reward_bound: float | None,
    config: str | os.PathLike[str] | dict[str, Any] | None,
    resume: bool,
    vec_env: str,
    progress: bool,
    start_method: str | None,
) -> Path:
    """The body of :func:`train`, run while this process holds the run directory's lock."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.logger import configure

    from spalp.rl.callbacks import (
        CurriculumCheckpointCallback,
        MixtureSnapshotCallback,
        ProgressBarCallback,
        TeacherLoggerCallback,
        TestSetEvalCallback,
        latest_checkpoint,
    )
    from spalp.rl.vec import make_curriculum_vec_env
    from spalp.teachers import Teacher

    run_file = run_dir / RUN_FILE
    ckpt_dir = run_dir / CKPT_DIR

    user_cfg = load_config(config)
    settings = {
        "env": profile.name,
        "teacher": teacher_key,
        "n_envs": n_envs,
        "seed": seed,
        "reward_bound": reward_bound,
        "config": user_cfg,
    }
    state = None
    if resume:
        if not run_file.is_file():
            raise ValueError(f"cannot resume: {run_dir} holds no run ({RUN_FILE} missing)")
        stored = json.loads(run_file.read_text(encoding="utf-8"))
        if config is None:
            settings["config"] = user_cfg = stored["config"]
        for key in _FIXED_ON_RESUME:
            if stored.get(key) != settings[key]:
                raise ValueError(
                    f"cannot resume {run_dir} with {key} = {settings[key]!r}: the run was started "
                    f"with {stored.get(key)!r}"
                )
        state = latest_checkpoint(ckpt_dir)
        if state is not None and steps < int(state["step"]):
            raise ValueError(
                f"steps = {steps} (--steps) is below the newest checkpoint of {run_dir}, at step "
                f"{state['step']}: a run cannot be shortened; pass --steps {state['step']} or "
                "more"
            )
    elif run_file.exists():
        raise ValueError(
            f"{run_dir} already holds a run; pass resume=True (--resume) to continue it, or "
            "choose another output directory"
        )
    cfg = resolve_config(profile.sac, user_cfg)
    options = _teacher_options(profile, teacher_key, reward_bound, cfg)
    evaluate_fn, make_log = _evaluator(profile, cfg)

    # The profile's task space must be the env's (a mismatch would silently clip tasks).
    probe = _make_env(profile, _env_kwargs(cfg, profile, evaluation=False))
    env_space = getattr(probe.unwrapped, "task_space", None)
    probe.close()
    if env_space is not None and env_space != profile.task_space:
        raise ValueError(
            f"profile {profile.name!r} declares {profile.task_space!r}, the env has {env_space!r}"
        )

    # Build the teacher before writing anything, so that bad options leave no half-made run.
    if state is not None:
        teacher = Teacher.load(state["teacher"])
    else:
        teacher = _make_teacher(profile, teacher_key, options, seed)

    run_dir.mkdir(parents=True, exist_ok=True)
    _write_json(
        run_file,
        {
            **settings,
            "env_id": profile.env_id,
            "teacher_options": options,
            "steps": steps,
            "eval_every": eval_every,
            "vec_env": vec_env,
            "resolved_config": cfg,
            "profile_source": profile.source,
        },
    )
    log = make_log(run_dir / EVAL_FILE)

    venv = make_curriculum_vec_env(
        profile.env_id,
        teacher,
        n_envs,
        vec_env=vec_env,
        # A resumed run must not replay the env randomness of the run's beginning.
        seed=seed if state is None else seed + int(state["step"]),
        env_kwargs=_env_kwargs(cfg, profile, evaluation=False),
        start_method=start_method,
    )
    try:
        if state is not None:
            venv.load_state_dict(state["curriculum"])
            # _last_obs of the saved model belongs to the killed process's envs: drop it so that
            # learn() resets the envs (restarting the tasks in flight).
            model = SAC.load(
                state["model"], env=venv, device=cfg["sac"]["device"],
                custom_objects={"_last_obs": None},
            )
            if state.get("replay_buffer"):
                model.load_replay_buffer(state["replay_buffer"])
            start = int(model.num_timesteps)
            log.truncate_after(int(state["step"]))
        else:
            model = SAC(
                "MlpPolicy", venv, seed=seed, device=cfg["sac"]["device"], verbose=0,
                **_sac_kwargs(cfg, n_envs),
            )
            if profile.hold_position_init:
                init_hold_position(model)
            start = 0
            log.truncate_after(-1)  # a fresh run (or one killed before its first checkpoint)
        formats = ["tensorboard"] if cfg["logging"]["tensorboard"] else ["csv"]
        log_dir = run_dir / "tb" if cfg["logging"]["tensorboard"] else run_dir / f"logs_{start}"
        model.set_logger(configure(str(log_dir), formats))

        checkpoint = CurriculumCheckpointCallback(
            ckpt_dir,
            teacher,
            venv,
            keep_models=cfg["checkpoint"]["keep_models"],
            save_replay_buffer=cfg["checkpoint"]["save_replay_buffer"],
        )
        evaluation = TestSetEvalCallback(
            evaluate_fn, eval_every, log, callback_after_eval=checkpoint, last_step=start
        )
        callbacks = [TeacherLoggerCallback(teacher, venv), evaluation]
        # Every teacher fit's mixture and window, for `spalp plot` (no-op for the random teacher).
        callbacks.append(MixtureSnapshotCallback(run_dir / "mixtures.npz", teacher))
        if progress:
            callbacks.append(ProgressBarCallback(steps, start, evaluation, teacher))
        remaining = steps - start
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                callback=CallbackList(callbacks),
                reset_num_timesteps=state is None,
                progress_bar=False,
            )
    finally:
        venv.close()
    return run_dir


def evaluate(
    run_dir: str | os.PathLike[str], *, n_tasks: int | None = None, progress: bool = False
) -> Any:
    """Re-run the test set on the newest saved model of ``run_dir``.

    The row (step of the checkpoint) is appended to ``RUN_DIR/reevaluation.csv`` (same columns as
    ``evaluation.csv``); returns the :class:`~spalp.rl.evaluation.EvaluationResult` (mastery
    metric) or :class:`~spalp.rl.evaluation.SuccessEvaluation` (success metric, ball catching).
    ``n_tasks`` overrides the run's ``[evaluation] n_tasks`` (per test set).
    """
    from stable_baselines3 import SAC

    from spalp.rl.callbacks import latest_checkpoint

    run_dir = Path(run_dir)
    run_file = run_dir / RUN_FILE
    if not run_file.is_file():
        raise ValueError(f"{run_dir} is not a spalp run directory ({RUN_FILE} missing)")
    stored = json.loads(run_file.read_text(encoding="utf-8"))
    state = latest_checkpoint(run_dir / CKPT_DIR)
    if state is None:
        raise ValueError(f"{run_dir} has no checkpoint to evaluate yet")
    profile = get_profile(stored["env"])
    cfg = resolve_config(profile.sac, stored["config"])
    if n_tasks is not None:
        cfg["evaluation"]["n_tasks"] = _positive_int("n_tasks", n_tasks)
    evaluate_fn, make_log = _evaluator(profile, cfg)
    model = SAC.load(state["model"], device="cpu")
    result = evaluate_fn(model)
    make_log(run_dir / REEVAL_FILE).append(int(state["step"]), result)
    return result
