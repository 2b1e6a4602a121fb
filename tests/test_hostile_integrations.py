"""Hostile input for the integration glue (issue #19): the Gymnasium vector-env curriculum, the
env wrappers, ``TaskParams`` and the Syllabus adapter.

Each case was silently accepted, a raw exception or a vague error; each is now a ``ValueError`` /
``TypeError`` naming the value, the argument (or state field) it came from and what is allowed.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

import numpy as np
import pytest

from spalp import TaskSpace
from spalp.teachers import make

pytestmark = pytest.mark.rl

gym = pytest.importorskip("gymnasium", minversion="1.1")

from gymnasium.vector import SyncVectorEnv  # noqa: E402

from spalp.envs import TaskParams  # noqa: E402
from spalp.rl.gym_vector import CurriculumVectorEnv, make_curriculum_vector_env  # noqa: E402
from spalp.rl.probe import EchoTaskEnv  # noqa: E402
from spalp.rl.wrappers import CurriculumWrapper, TaskQueueWrapper  # noqa: E402

SPACE = TaskSpace([0.0, 0.0], [3.0, 6.0], names=("h", "s"))
#: Pendulum's mass (kg) and length (m).
PENDULUM = TaskSpace([0.5, 0.5], [2.0, 2.0], names=("m", "l"))


def probe(space: TaskSpace = SPACE):
    return lambda: EchoTaskEnv(space, min_len=1, max_len=3)


def teacher(space: TaskSpace = SPACE, seed: int = 0):
    return make("random", space, seed=seed)


# ---------------------------------------------------------------------- gymnasium.vector glue
@pytest.mark.parametrize("n_envs", [2.0, 1.0, True, None, math.nan, "2", 0, -1, 1.5])
def test_n_envs_is_a_positive_int_only(n_envs):
    says = f"make_curriculum_vector_env n_envs must be a positive integer, got {n_envs!r}"
    with pytest.raises(ValueError, match=re.escape(says)):
        make_curriculum_vector_env(probe(), teacher(), n_envs)


@pytest.mark.parametrize("bad", [object(), None, SPACE, "random"])
def test_a_non_teacher_is_refused_naming_what_a_teacher_is(bad):
    says = "make_curriculum_vector_env: teacher must be a spalp teacher (a spalp.teachers.Teacher"
    with pytest.raises(TypeError, match=re.escape(says)):
        make_curriculum_vector_env(probe(), bad)
    fns = [lambda: TaskQueueWrapper(EchoTaskEnv(SPACE), task_space=SPACE)]
    venv = SyncVectorEnv(fns)
    with pytest.raises(TypeError, match="CurriculumVectorEnv: teacher must be a spalp teacher"):
        CurriculumVectorEnv(venv, bad)
    venv.close()
    with pytest.raises(TypeError, match="CurriculumWrapper: teacher must be a spalp teacher"):
        CurriculumWrapper(EchoTaskEnv(SPACE), bad)


@pytest.mark.parametrize(
    ("teacher_space", "says"),
    [
        (TaskSpace([0.0, 0.0], [3.0, 7.0], names=("h", "s")),  # wider
         r"dimension 1 \(s\): teacher \[0\.0, 7\.0\], env \[0\.0, 6\.0\]"),
        (TaskSpace([0.5, 0.0], [3.0, 6.0], names=("h", "s")),  # narrower
         r"dimension 0 \(h\): teacher \[0\.5, 3\.0\], env \[0\.0, 3\.0\]"),
        (TaskSpace([0.0, 0.0, 0.0], [3.0, 6.0, 1.0]), r"has 3 dimensions .* the env's 2"),
    ],
)  # fmt: skip
def test_teacher_and_env_task_spaces_must_agree_at_construction(teacher_space, says):
    with pytest.raises(ValueError, match="differs from the task space sub-env 0 declares") as err:
        make_curriculum_vector_env(probe(), teacher(teacher_space), 2)
    assert err.match(says)
    assert err.match("build the teacher on the env's task space")


def test_task_space_mismatch_with_async_workers_and_hand_built_queues():
    wide = teacher(TaskSpace([0.0, 0.0], [4.0, 6.0]))
    with pytest.raises(ValueError, match=r"dimension 0 \(x0\): teacher \[0\.0, 4\.0\]"):
        make_curriculum_vector_env(probe(), wide, 2, vectorization="async", start_method="fork")
    # A TaskQueueWrapper whose own task_space differs from the teacher's (the env's agrees).
    queue_space = TaskSpace([0.0, 0.0], [3.0, 5.0], names=("h", "s"))
    fns = [lambda: TaskQueueWrapper(EchoTaskEnv(SPACE), task_space=queue_space, worker_index=0)]
    venv = SyncVectorEnv(fns)
    with pytest.raises(ValueError, match="sub-env 0's TaskQueueWrapper checks"):
        CurriculumVectorEnv(venv, teacher())
    venv.close()
    # Equal bounds under other names are the same space for the glue: accepted.
    renamed = teacher(TaskSpace([0.0, 0.0], [3.0, 6.0]))
    make_curriculum_vector_env(probe(), renamed, 1).close()


def test_vector_env_seed_options_and_env_kwargs_are_checked():
    for seed in (1.5, True, "3", -1):
        with pytest.raises(ValueError, match=rf"seed must be a non-negative integer, got {seed!r}"):
            make_curriculum_vector_env(probe(), teacher(), 1, seed=seed)
    with pytest.raises(TypeError, match=r"env_kwargs must be a dict .* got list: \[1\]"):
        make_curriculum_vector_env("Pendulum-v1", teacher(PENDULUM), 1, env_kwargs=[1])
    for method in (3, "thread"):
        with pytest.raises(ValueError, match=rf"start_method must be None or one of .*{method!r}"):
            make_curriculum_vector_env(probe(), teacher(), 1, start_method=method)
    venv = make_curriculum_vector_env(probe(), teacher(), 1, seed=0)
    with pytest.raises(TypeError, match=r"CurriculumVectorEnv\.reset: options must be a dict"):
        venv.reset(options=[1, 2])
    venv.close()


def running_state() -> tuple[dict[str, Any], CurriculumVectorEnv]:
    venv = make_curriculum_vector_env(probe(), teacher(), 2, seed=0)
    venv.reset()
    for _ in range(5):
        venv.step(np.zeros((2, 1), dtype=np.float32))
    state = json.loads(json.dumps(venv.state_dict()))
    venv.close()
    return state, make_curriculum_vector_env(probe(), teacher(), 2, seed=0)


@pytest.mark.parametrize(
    ("edit", "says"),
    [
        ({"n_reported": -1}, r"CurriculumVectorEnv state 'n_reported' must be >= 0, got -1"),
        ({"n_reported": 2.0}, r"'n_reported' must be an integer, got 2\.0"),
        ({"n_reported": True}, r"'n_reported' must be an integer, got True"),
        ({"n_reported": "3"}, r"'n_reported' must be an integer, got '3'"),
        ({"extra": 1}, r"unknown \['extra'\]"),
        ({"current": "ab"}, r"'current' must be a list of tasks"),
        ({"queued": {"0": [1, 1]}}, r"'queued' must be a list of tasks"),
        ({"current": [[1.0, 1.0], [True, False]]}, r"'current' task of worker 1 must be numeric"),
        ({"queued": [[1.0, 1.0], [9.0, 1.0]]}, r"'queued' task of worker 1 is outside"),
    ],
)
def test_vector_env_state_fields_are_checked(edit, says):
    state, venv = running_state()
    before = venv.n_reported_
    with pytest.raises(ValueError, match=says):
        venv.load_state_dict({**state, **edit})
    assert venv.n_reported_ == before and venv._restore is None  # nothing taken
    venv.load_state_dict(state)  # the valid state loads
    assert venv.n_reported_ == state["n_reported"]
    venv.close()


@pytest.mark.parametrize("state", [None, [1, 2], "state"])
def test_a_vector_env_state_that_is_not_a_dict_says_so(state):
    venv = make_curriculum_vector_env(probe(), teacher(), 1)
    says = "CurriculumVectorEnv state must be a dict with keys ['current', 'queued', 'n_reported']"
    with pytest.raises(ValueError, match=re.escape(says)):
        venv.load_state_dict(state)
    venv.close()


def test_task_queue_wrapper_arguments():
    env = EchoTaskEnv(SPACE)
    for index in (2.0, True, math.nan, "1", -1):
        says = f"TaskQueueWrapper worker_index must be a non-negative integer, got {index!r}"
        with pytest.raises(ValueError, match=re.escape(says)):
            TaskQueueWrapper(env, worker_index=index)
    for discount in ("0.5", None, True, math.nan, 0, 1.5):
        says = f"TaskQueueWrapper discount must be a number in (0, 1], got {discount!r}"
        with pytest.raises(ValueError, match=re.escape(says)):
            TaskQueueWrapper(env, discount=discount)
    with pytest.raises(TypeError, match=r"TaskQueueWrapper task_space must be a spalp\.TaskSpace"):
        TaskQueueWrapper(env, task_space=gym.spaces.Box(0.0, 1.0, shape=(2,)))
    queue = TaskQueueWrapper(env, worker_index=1, discount=1)
    assert (queue.worker_index, queue.discount) == (1, 1.0)
    with pytest.raises(TypeError, match=r"TaskQueueWrapper\.reset: options must be a dict"):
        queue.reset(options=[1, 2])
    checked = TaskQueueWrapper(env, task_space=SPACE)
    for task in (["1", "1"], [True, False], [9.0, 1.0]):
        with pytest.raises(ValueError, match=r"TaskQueueWrapper options\['task'\] (must|is)"):
            checked.reset(options={"task": task})
    _, info = checked.reset(options={"task": [1.0, 2.0]})
    np.testing.assert_array_equal(info["task"], [1.0, 2.0])
    wrapper = CurriculumWrapper(EchoTaskEnv(SPACE), teacher())
    with pytest.raises(TypeError, match=r"CurriculumWrapper\.reset: options must be a dict"):
        wrapper.reset(options=("task",))


# ---------------------------------------------------------------------- TaskParams
def pendulum(space: TaskSpace = PENDULUM, **kwargs: Any) -> TaskParams:
    return TaskParams(gym.make("Pendulum-v1"), space, **kwargs)


@pytest.mark.parametrize("options", [[1, 2], "task", 3, ([1.0, 1.0],)])
def test_task_params_reset_options_must_be_a_dict(options):
    env = pendulum()
    says = "TaskParams.reset: options must be a dict (for example {'task': [...]}) or None, got "
    with pytest.raises(TypeError, match=re.escape(says + type(options).__name__)):
        env.reset(options=options)


def test_task_params_refuses_duplicate_names():
    # Whether TaskSpace itself or TaskParams refuses it, the pair never reaches an env.
    with pytest.raises(ValueError, match=r"distinct|duplicate|repeated"):
        pendulum(TaskSpace([0.5, 0.5], [2.0, 2.0], names=("m", "m")))


def set_m(env: Any, value: float) -> None:
    env.m = value


@pytest.mark.parametrize(
    ("setters", "says"),
    [
        ({"m": "m", "l": "m"}, r"dimensions 0 \('m': env\.unwrapped\.m\) and 1 \('l': "
                               r"env\.unwrapped\.m\) set the same parameter"),
        ({"m": "m", "l": "unwrapped.m"}, r"and 1 \('l': env\.unwrapped\.unwrapped\.m\) set the "
                                         "same parameter"),
        ({"m": set_m, "l": set_m}, r"\('l': function <function set_m .*\) set the same"),
    ],
)  # fmt: skip
def test_task_params_refuses_two_dimensions_on_one_parameter(setters, says):
    with pytest.raises(ValueError, match=says):
        pendulum(setters=setters)


def test_task_params_needs_an_env():
    with pytest.raises(TypeError, match=r"TaskParams needs a gymnasium\.Env to wrap, got object"):
        TaskParams(object(), PENDULUM)


def test_task_params_distinct_setters_still_apply_every_dimension():
    env = pendulum(setters={"m": set_m, "l": "l"})
    _, info = env.reset(seed=0, options={"task": [1.9, 0.6]})
    assert (env.unwrapped.m, env.unwrapped.l) == (1.9, 0.6)
    np.testing.assert_array_equal(info["task"], [1.9, 0.6])


# ---------------------------------------------------------------------- Syllabus
@pytest.fixture
def curriculum():
    pytest.importorskip("syllabus")
    from spalp.integrations.syllabus import SpalpCurriculum

    return SpalpCurriculum(teacher(PENDULUM))


@pytest.mark.parametrize("ret", ["-5", True, np.bool_(False), None, math.nan, [1.0], b"1"])
def test_syllabus_update_refuses_a_return_that_is_not_a_number(curriculum, ret):
    says = r"SpalpCurriculum\.update_on_episode: episode_return must be a finite real number"
    with pytest.raises(ValueError, match=rf"{says} .*got {re.escape(repr(ret))}"):
        curriculum.update_on_episode(ret, 10, [1.0, 1.0], 0.0)
    assert curriculum.n_updates_ == 0 and curriculum.teacher.n_episodes_ == 0


@pytest.mark.parametrize(
    "task", [["1", "1"], [True, False], None, "11", [1.0], [1.0, math.nan], [9.0, 1.0]]
)
def test_syllabus_update_refuses_a_task_that_is_not_in_the_space(curriculum, task):
    with pytest.raises(ValueError, match=r"SpalpCurriculum\.update_on_episode: task "):
        curriculum.update_on_episode(-5.0, 10, task, 0.0)
    assert curriculum.n_updates_ == 0 and curriculum.teacher.n_episodes_ == 0


def test_syllabus_update_still_passes_valid_episodes_on(curriculum):
    curriculum.update_on_episode(np.float32(-5.5), 10, np.array([1.0, 1.5], np.float32), 0.0)
    curriculum.update_on_episode(-3, 10, [1.0, 1.5], True)
    assert curriculum.n_updates_ == 2 and curriculum.teacher.n_episodes_ == 2


def test_syllabus_arguments(curriculum):
    from spalp.integrations.syllabus import SpalpCurriculum, SpalpTaskWrapper

    with pytest.raises(TypeError, match="SpalpCurriculum: teacher must be a spalp teacher"):
        SpalpCurriculum(object())
    for k in (2.0, True, None, 0):
        with pytest.raises(ValueError, match=rf"k must be a positive integer, got {k!r}"):
            curriculum.sample(k)
    assert len(curriculum.sample(np.int64(2))) == 2
    env = SpalpTaskWrapper(pendulum())
    with pytest.raises(TypeError, match=r"SpalpTaskWrapper\.reset: options must be a dict"):
        env.reset(options=[1, 2])
