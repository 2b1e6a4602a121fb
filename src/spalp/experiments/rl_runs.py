"""RL run kinds for sweeps: ``"stump-tracks"``, ``"ball-catching"`` and ``"point-mass"`` call
``spalp.rl.train``.

A run of an RL kind is a :class:`~spalp.experiments.runs.RunSpec` whose

- ``kind`` is the training profile name (see :mod:`spalp.rl.profiles`),
- ``episodes`` is the run's length in **env steps** (the ``steps`` of ``train``),
- ``env`` is the training config's ``[env]`` section (``max_episode_steps``, ``kwargs``),
- ``teacher`` is ``{"name", "options"}``: ``reward_bound`` goes to ``train(reward_bound=...)``,
  the other options to the config's ``[teacher.<name>]`` section,
- ``options`` holds ``eval_every`` (env steps between test-set evaluations; default: a tenth of
  the run), ``algo`` (``"sac"`` or ``"ppo"``; default: the profile's), ``n_envs`` (default 1),
  ``vec_env`` (``"dummy"`` or ``"subproc"``) and ``config``
  (the other sections of the training config: ``sac``, ``evaluation``, ``checkpoint``,
  ``logging``, ``teacher``; see :mod:`spalp.rl.config`).

The training writes its own run directory into ``RUN_DIR/train`` (``run.json``,
``evaluation.csv``, checkpoints, TensorBoard logs). The kinds are *resumable*: a run interrupted
part-way (killed sweep) continues from its newest checkpoint with ``train(..., resume=True)``.
The summary holds the final and best % mastered of the test set and the final mean test return
(Stump Tracks), or the final and best catch rates and mean returns (ball catching), see
:func:`rl_summary`.
Nothing heavy is imported until a run starts.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import TYPE_CHECKING, Any

from spalp.experiments.runs import RunSpec, register_run_kind
from spalp.records import evaluation_metrics
from spalp.records.runs import TRAIN_SUBDIR

if TYPE_CHECKING:
    from spalp.rl.profiles import TrainingProfile

__all__ = ["RL_KINDS", "RL_OPTION_KEYS", "check_rl_spec", "rl_summary", "run_rl", "train_kwargs"]

#: The RL run kinds (training profile names).
RL_KINDS = ("stump-tracks", "ball-catching", "point-mass")
#: Allowed keys of ``RunSpec.options`` for RL kinds.
RL_OPTION_KEYS = ("eval_every", "algo", "n_envs", "vec_env", "config")
#: Allowed keys of ``RunSpec.env`` for RL kinds (the training config's ``[env]`` section).
RL_ENV_KEYS = ("max_episode_steps", "kwargs")
#: Sub-directory of the run directory that the training writes.
TRAIN_DIR = TRAIN_SUBDIR


def train_kwargs(spec: RunSpec, run_dir: str | Path, *, progress: bool = False) -> dict[str, Any]:
    """The keyword arguments of :func:`spalp.rl.train.train` for ``spec`` (``resume`` excluded)."""
    check_rl_spec(spec, validate_config=False)
    config: dict[str, Any] = copy.deepcopy(dict(spec.options.get("config", {})))
    if spec.env:
        config["env"] = {**config.get("env", {}), **copy.deepcopy(spec.env)}
    options = dict(spec.teacher.get("options", {}))
    reward_bound = options.pop("reward_bound", None)
    name = spec.teacher["name"]
    if options:
        teacher_cfg = dict(config.get("teacher", {}))
        teacher_cfg[name] = {**teacher_cfg.get(name, {}), **options}
        config["teacher"] = teacher_cfg
    steps = int(spec.episodes)
    return {
        "env_id": spec.kind,
        "teacher_name": name,
        "steps": steps,
        "eval_every": int(spec.options.get("eval_every", max(1, steps // 10))),
        "n_envs": int(spec.options.get("n_envs", 1)),
        "seed": int(spec.seed),
        "out": Path(run_dir) / TRAIN_DIR,
        "reward_bound": None if reward_bound is None else float(reward_bound),
        "config": config,
        "vec_env": str(spec.options.get("vec_env", "dummy")),
        "progress": progress,
        "algo": spec.options.get("algo"),
    }


def check_rl_spec(spec: RunSpec, *, validate_config: bool = True) -> None:
    """Raise ``ValueError`` on unknown option / env keys or a bad training config of ``spec``."""
    unknown = set(spec.options) - set(RL_OPTION_KEYS)
    if unknown:
        raise ValueError(
            f"unknown option(s) {', '.join(sorted(unknown))} for a {spec.kind} run; "
            f"allowed: {', '.join(RL_OPTION_KEYS)}"
        )
    unknown = set(spec.env) - set(RL_ENV_KEYS)
    if unknown:
        raise ValueError(
            f"unknown env option(s) {', '.join(sorted(unknown))} for a {spec.kind} run; "
            f"allowed: {', '.join(RL_ENV_KEYS)} (the training config's [env] section)"
        )
    from spalp.rl.config import TRAIN_ARGS
    from spalp.schema import check_value

    for key in ("eval_every", "n_envs"):
        check_value(spec.options.get(key, 1), TRAIN_ARGS[key], key)
    from spalp.rl.config import ALGOS

    if spec.options.get("algo", ALGOS[0]) not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}, got {spec.options['algo']!r}")
    if spec.options.get("vec_env", "dummy") not in ("dummy", "subproc"):
        raise ValueError(f"vec_env must be 'dummy' or 'subproc', got {spec.options['vec_env']!r}")
    config = spec.options.get("config", {})
    if not isinstance(config, dict):
        raise ValueError(f"config must be a table of training config sections, got {config!r}")
    for section in ("teacher", "env"):
        if section in config:
            where = "the teachers' entries" if section == "teacher" else "the sweep's [env] table"
            raise ValueError(
                f"the training config's [{section}] section is set by the sweep: put its options "
                f"in {where} instead"
            )
    if validate_config:
        from spalp.rl.config import load_config, resolve_config
        from spalp.rl.profiles import get_profile

        profile = get_profile(spec.kind)  # ValueError naming the known profiles
        kwargs = train_kwargs(spec, ".")
        user = load_config(kwargs["config"])  # ValueError on unknown sections / keys
        _check_teacher(profile, kwargs, resolve_config(profile.sac, user, profile.ppo))


def _check_teacher(
    profile: TrainingProfile, kwargs: dict[str, Any], cfg: dict[str, Any]
) -> None:
    """Build the run's teacher as the training will, so bad options fail before the sweep."""
    from spalp.rl.teachers import make_teacher, teacher_options

    options = teacher_options(profile, kwargs["teacher_name"], kwargs["reward_bound"], cfg)
    make_teacher(profile, kwargs["teacher_name"], options, kwargs["seed"])


def run_rl(spec: RunSpec, run_dir: Path, *, progress: bool = False) -> dict[str, Any]:
    """Train (or resume training) the run of ``spec`` in ``run_dir/train``; return its metrics."""
    try:
        from spalp.rl.run_files import RUN_FILE
        from spalp.rl.train import train
    except ImportError as exc:  # spalp.rl or its extra is missing
        raise RuntimeError(
            f"{spec.kind} runs need spalp.rl and the 'rl' extra (pip install 'spalp-rl[rl]'): {exc}"
        ) from exc
    kwargs = train_kwargs(spec, run_dir, progress=progress)
    # A run.json there means an earlier attempt started: continue from its newest checkpoint.
    resume = (kwargs["out"] / RUN_FILE).is_file()
    train(**kwargs, resume=resume)
    return rl_summary(kwargs["out"])


def rl_summary(train_dir: str | Path) -> dict[str, Any]:
    """Metrics of a training run directory (:func:`spalp.records.evaluation_metrics`)."""
    try:
        return dict(evaluation_metrics(train_dir))
    except ValueError as exc:
        raise RuntimeError(str(exc)) from None


@register_run_kind("stump-tracks", resumable=True)
def run_stump_tracks(spec: RunSpec, run_dir: Path, *, progress: bool = False) -> dict[str, Any]:
    """SAC with a teacher on Stump Tracks (profile ``stump-tracks``)."""
    return run_rl(spec, run_dir, progress=progress)


@register_run_kind("ball-catching", resumable=True)
def run_ball_catching(spec: RunSpec, run_dir: Path, *, progress: bool = False) -> dict[str, Any]:
    """SAC with a teacher on ball catching (profile ``ball-catching``, once registered)."""
    return run_rl(spec, run_dir, progress=progress)


@register_run_kind("point-mass", resumable=True)
def run_point_mass(spec: RunSpec, run_dir: Path, *, progress: bool = False) -> dict[str, Any]:
    """PPO (or SAC) with a teacher on the contextual point mass (profile ``point-mass``)."""
    return run_rl(spec, run_dir, progress=progress)
