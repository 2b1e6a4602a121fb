"""Curriculum glue for Gymnasium and Stable-Baselines3, and the SAC training command.

Needs the ``rl`` extra (gymnasium, stable-baselines3, torch). Nothing heavy is imported here: the
sub-modules import their dependencies themselves.

The glue:

- :mod:`spalp.rl.wrappers`: :class:`~spalp.rl.wrappers.CurriculumWrapper` (one env, one teacher)
  and :class:`~spalp.rl.wrappers.TaskQueueWrapper` (the worker side of the vectorised glue).
- :mod:`spalp.rl.vec`: :class:`~spalp.rl.vec.CurriculumVecEnv`, one central teacher for SB3's
  ``DummyVecEnv`` / ``SubprocVecEnv``, and :func:`~spalp.rl.vec.make_curriculum_vec_env`.
- :mod:`spalp.rl.gym_vector`: :class:`~spalp.rl.gym_vector.CurriculumVectorEnv`, one central
  teacher for Gymnasium's ``SyncVectorEnv`` / ``AsyncVectorEnv`` (CleanRL-style loops), and
  :func:`~spalp.rl.gym_vector.make_curriculum_vector_env`.
- :mod:`spalp.rl.callbacks`: teacher metrics to SB3's logger, checkpoints, test-set evaluation,
  the fit log, the progress bar.

Training (``spalp train`` / ``spalp evaluate``):

- :mod:`spalp.rl.train`: :func:`~spalp.rl.train.train`, a short composition of the steps below;
  :mod:`spalp.rl.reevaluate`: :func:`~spalp.rl.reevaluate.evaluate`.
- :mod:`spalp.rl.run_files` (names, ``run.json``, the run lock), :mod:`spalp.rl.run_plan`
  (settings and the resume check), :mod:`spalp.rl.teachers` (building or restoring the teacher),
  :mod:`spalp.rl.environment` (env options and checks), :mod:`spalp.rl.sac` (the SAC student,
  torch threads), :mod:`spalp.rl.preflight` (warnings for runs that cannot learn or fit).
- Evaluation: :mod:`spalp.rl.test_sets` (the fixed test sets), :mod:`spalp.rl.rollouts`
  (episodes of a policy), :mod:`spalp.rl.metrics` (% mastered, catch rates),
  :mod:`spalp.rl.eval_logs` (``evaluation.csv``), :mod:`spalp.rl.evaluator` (a profile's metric
  on its test sets), :mod:`spalp.rl.eval_progress`; :mod:`spalp.rl.evaluation` re-exports them.
- :mod:`spalp.rl.profiles`: per-environment training defaults (task space, return range, SAC);
  :mod:`spalp.rl.gym_profiles`: :func:`~spalp.rl.gym_profiles.gym_profile`, the profile of any
  registered Gymnasium env (``spalp train gym:<ID> --task NAME=LOW:HIGH``).
- :mod:`spalp.rl.config`: the config file schema (TOML / YAML / JSON).
- :mod:`spalp.rl.cli`: the ``spalp train`` and ``spalp evaluate`` sub-commands.
- :mod:`spalp.rl.probe`: :class:`~spalp.rl.probe.EchoTaskEnv`, a tiny task-echoing env for tests.
"""
