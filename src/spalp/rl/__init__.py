"""Curriculum glue for Gymnasium and Stable-Baselines3, and the SAC training command.

Needs the ``rl`` extra (gymnasium, stable-baselines3, torch). Nothing heavy is imported here: the
sub-modules import their dependencies themselves.

- :mod:`spalp.rl.wrappers`: :class:`~spalp.rl.wrappers.CurriculumWrapper` (one env, one teacher)
  and :class:`~spalp.rl.wrappers.TaskQueueWrapper` (the worker side of the vectorised glue).
- :mod:`spalp.rl.vec`: :class:`~spalp.rl.vec.CurriculumVecEnv`, one central teacher for SB3's
  ``DummyVecEnv`` / ``SubprocVecEnv``, and :func:`~spalp.rl.vec.make_curriculum_vec_env`.
- :mod:`spalp.rl.callbacks`: teacher metrics to SB3's logger, checkpoints, test-set evaluation.
- :mod:`spalp.rl.evaluation`: the fixed test sets and the "% mastered" metric.
- :mod:`spalp.rl.profiles`: per-environment training defaults (task space, return range, SAC).
- :mod:`spalp.rl.config`: the config file schema (TOML / YAML / JSON).
- :mod:`spalp.rl.train`: :func:`~spalp.rl.train.train` and :func:`~spalp.rl.train.evaluate`.
- :mod:`spalp.rl.cli`: the ``spalp train`` and ``spalp evaluate`` sub-commands.
- :mod:`spalp.rl.probe`: :class:`~spalp.rl.probe.EchoTaskEnv`, a tiny task-echoing env for tests.
"""
