"""``spalp.integrations.syllabus``: spalp teachers as Syllabus curricula, sync wrappers included."""

from __future__ import annotations

import copy
import multiprocessing
import signal
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from spalp import TaskSpace
from spalp.teachers import make

pytestmark = pytest.mark.rl

pytest.importorskip("syllabus")
gym = pytest.importorskip("gymnasium")

from syllabus.core import (  # noqa: E402
    Curriculum,
    CurriculumSyncWrapper,
    GymnasiumSyncWrapper,
    make_multiprocessing_curriculum,
)
from syllabus.task_space import BoxTaskSpace  # noqa: E402

from spalp.envs import TaskParams  # noqa: E402
from spalp.integrations.syllabus import SpalpCurriculum, SpalpTaskWrapper  # noqa: E402

#: Pendulum's mass (kg) and length (m).
PENDULUM = TaskSpace([0.5, 0.5], [2.0, 2.0], names=("m", "l"))
EPISODE_STEPS = 20


class Recording:
    """A teacher proxy recording its samples and the updates it has passed on to the teacher."""

    def __init__(self, teacher: Any) -> None:
        self.teacher, self.task_space = teacher, teacher.task_space
        self.sampled: list[np.ndarray] = []
        self.updates: list[tuple[list[float], float]] = []

    def sample(self) -> np.ndarray:
        self.sampled.append(self.teacher.sample())
        return self.sampled[-1]

    def update(self, task: np.ndarray, reward: float, **info: Any) -> None:
        self.teacher.update(task, reward, **info)
        self.updates.append((np.asarray(task).tolist(), reward))

    def metrics(self) -> dict[str, float]:
        return self.teacher.metrics()


def pendulum() -> TaskParams:
    return TaskParams(gym.make("Pendulum-v1", max_episode_steps=EPISODE_STEPS), PENDULUM)


def run_episode(env: gym.Env, seed: int) -> tuple[list[float], float]:
    """One random-action episode; the (m, l) the env ran with and the return."""
    env.reset(seed=seed)
    physics = [env.unwrapped.m, env.unwrapped.l]
    ret, done = 0.0, False
    while not done:
        _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert [env.unwrapped.m, env.unwrapped.l] == physics
        ret += float(reward)
        done = terminated or truncated
    return physics, ret


def wait_for(condition: Any, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out waiting for the curriculum's thread"
        time.sleep(0.01)


@pytest.fixture
def sync() -> Iterator[Any]:
    """Builds a started ``CurriculumSyncWrapper``; stops it and restores SIGINT afterwards."""
    started: list[CurriculumSyncWrapper] = []
    handler = signal.getsignal(signal.SIGINT)  # CurriculumSyncWrapper.start() replaces it

    def build(curriculum: Curriculum, start: bool = True) -> CurriculumSyncWrapper:
        started.append(make_multiprocessing_curriculum(curriculum, start=start, timeout=20))
        return started[-1]

    yield build
    for wrapper in started:
        if wrapper.update_thread is not None:
            wrapper.stop()
    signal.signal(signal.SIGINT, handler)


# ---------------------------------------------------------------------- the curriculum
def test_curriculum_declares_the_teachers_box() -> None:
    curriculum = SpalpCurriculum(make("spalp", PENDULUM, reward_range=(-400, 0), seed=0))
    assert isinstance(curriculum, Curriculum)
    assert isinstance(curriculum.task_space, BoxTaskSpace)
    box = curriculum.task_space.gym_space
    assert box.dtype == np.float64 and TaskSpace.from_box(box, names=PENDULUM.names) == PENDULUM
    assert not curriculum.requires_step_updates


def test_sample_returns_a_list_of_teacher_tasks() -> None:
    teacher = Recording(make("random", PENDULUM, seed=0))
    curriculum = SpalpCurriculum(teacher)
    tasks = curriculum.sample(k=3)
    assert isinstance(tasks, list) and len(tasks) == 3
    assert [t.tolist() for t in tasks] == [t.tolist() for t in teacher.sampled]
    assert all(curriculum.task_space.contains(t) for t in tasks)
    assert all(curriculum.task_space.decode(t) is t for t in tasks)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="k must be a positive integer"):
            curriculum.sample(k=bad)


def test_episode_updates_reach_the_teacher() -> None:
    teacher = Recording(make("alp-gmm", PENDULUM, reward_range=(-400, 0), seed=0))
    curriculum = SpalpCurriculum(teacher)
    task = curriculum.sample()[0]
    curriculum.update_on_episode(-123.5, EPISODE_STEPS, task, 1.0, env_id=0)
    assert teacher.updates == [(task.tolist(), -123.5)]
    assert curriculum.n_updates_ == 1 and teacher.teacher.n_episodes_ == 1
    curriculum.update_task_progress(task, 1.0)  # no return: counted, not sent to the teacher
    assert curriculum.completed_tasks == 1 and len(teacher.updates) == 1
    with pytest.raises(ValueError, match="outside the task space"):
        curriculum.update_on_episode(-1.0, 1, np.array([5.0, 1.0]), 1.0)


def test_a_float32_box_task_space_built_with_from_box() -> None:
    box = gym.spaces.Box(0.1, 0.7, shape=(2,), dtype=np.float32)
    teacher = make("random", TaskSpace.from_box(box), seed=0)
    curriculum = SpalpCurriculum(teacher, task_space=BoxTaskSpace(box))
    tasks = curriculum.sample(k=50)
    assert all(t.dtype == np.float32 and curriculum.task_space.contains(t) for t in tasks)
    for task in tasks:
        curriculum.update_on_episode(1.0, 1, task, 1.0)
    assert teacher.n_episodes_ == 50


def test_mismatched_task_space_and_bad_teachers_are_refused() -> None:
    teacher = make("random", PENDULUM, seed=0)
    other = BoxTaskSpace(gym.spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float64))
    with pytest.raises(ValueError, match=r"differs from the teacher's task space"):
        SpalpCurriculum(teacher, task_space=other)
    narrow = TaskSpace([0.1], [0.3])
    with pytest.raises(ValueError, match=r"TaskSpace\.from_box"):  # float32 rounds 0.1 and 0.3
        SpalpCurriculum(make("random", narrow), BoxTaskSpace(narrow.to_box(np.float32)))
    with pytest.raises(TypeError, match="BoxTaskSpace"):
        SpalpCurriculum(teacher, task_space=PENDULUM)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="spalp teacher"):
        SpalpCurriculum(object())


def test_log_metrics_writes_the_teachers_metrics() -> None:
    class Writer:
        def __init__(self) -> None:
            self.scalars: list[tuple[str, float, int | None]] = []

        def add_scalar(self, name: str, value: float, step: int | None) -> None:
            self.scalars.append((name, value, step))

    curriculum = SpalpCurriculum(make("spalp", PENDULUM, reward_range=(-400, 0), seed=0))
    writer = Writer()
    logs = curriculum.log_metrics(writer, [("mine", 1.0)], step=7)
    assert ("curriculum/n_episodes", 0.0) in logs and ("mine", 1.0) in logs
    assert ("curriculum/n_episodes", 0.0, 7) in writer.scalars
    assert curriculum.log_metrics(None, None)[0][0].startswith("curriculum/")


def test_copies_get_their_own_lock() -> None:
    curriculum = SpalpCurriculum(make("random", PENDULUM, seed=0))
    twin = copy.deepcopy(curriculum)
    assert twin.lock is not curriculum.lock
    assert twin.sample()[0].tolist() == curriculum.sample()[0].tolist()


# ---------------------------------------------------------------------- the env side
def test_task_wrapper_passes_new_task_to_the_env() -> None:
    env = SpalpTaskWrapper(pendulum())
    assert isinstance(env.task_space, BoxTaskSpace) and env.spalp_task_space is PENDULUM
    _, info = env.reset(new_task=np.array([1.5, 0.75]), seed=0)
    assert (env.unwrapped.m, env.unwrapped.l) == (1.5, 0.75)
    np.testing.assert_array_equal(info["task"], [1.5, 0.75])
    np.testing.assert_array_equal(env.task, [1.5, 0.75])
    assert info["task_completion"] == 0.0
    _, info = env.reset(seed=3)  # no new task: the env keeps its task (the seed is no task)
    np.testing.assert_array_equal(info["task"], [1.5, 0.75])
    with pytest.raises(ValueError, match="not both"):
        env.reset(new_task=[1.0, 1.0], options={"task": [1.0, 1.0]})
    with pytest.raises(ValueError, match=r"new_task is outside the task space"):
        env.reset(new_task=[3.0, 1.0])
    with pytest.raises(NotImplementedError, match="change_task_on_completion=False"):
        env.change_task(np.array([1.0, 1.0]))


def test_task_wrapper_checks_the_echo_and_the_declared_space() -> None:
    class Deaf(gym.Wrapper):
        def reset(self, **kwargs: Any) -> tuple:
            obs, info = self.env.reset(**kwargs)
            return obs, {**info, "task": np.array([1.0, 1.0])}

    with pytest.raises(ValueError, match="did not reach the simulator"):
        SpalpTaskWrapper(Deaf(pendulum())).reset(new_task=[1.5, 1.5])
    with pytest.raises(TypeError, match="declares no task_space"):
        SpalpTaskWrapper(gym.make("Pendulum-v1"))
    with pytest.raises(RuntimeError, match="before reset"):
        SpalpTaskWrapper(pendulum()).step(np.zeros(1, dtype=np.float32))


# ---------------------------------------------------------------------- Syllabus's sync wrappers
def test_sync_wrappers_in_one_process_pair_tasks_and_returns(sync: Any) -> None:
    teacher = Recording(
        make("alp-gmm", PENDULUM, reward_range=(-400, 0), fit_rate=8, k_range=(2, 2), seed=0)
    )
    curriculum = sync(SpalpCurriculum(teacher))
    env = GymnasiumSyncWrapper(
        SpalpTaskWrapper(pendulum()), curriculum.task_space, curriculum.components
    )
    ran = [run_episode(env, seed) for seed in range(16)]
    wait_for(lambda: len(teacher.updates) == 16)
    assert teacher.updates == ran  # each episode reported once, in order, with its own task
    assert teacher.teacher.n_episodes_ == 16 and teacher.metrics()["n_fits"] == 2.0
    # A worker's next task is drawn before the outcome of its episode is learnt (one ahead).
    assert [t.tolist() for t in teacher.sampled[:16]] == [task for task, _ in ran]


def _worker(components: Any, space: Any, seed: int, episodes: int, results: Any) -> None:
    env = GymnasiumSyncWrapper(SpalpTaskWrapper(pendulum()), space, components)
    results.put([run_episode(env, seed + i) for i in range(episodes)])


def test_sync_wrappers_with_worker_processes(sync: Any) -> None:
    teacher = Recording(make("random", PENDULUM, seed=0))
    curriculum = sync(SpalpCurriculum(teacher), start=False)
    ctx = multiprocessing.get_context("fork")  # forked before the update thread starts
    results = ctx.Queue()
    workers = [
        ctx.Process(
            target=_worker,
            args=(curriculum.components, curriculum.task_space, 100 * i, 4, results),
        )
        for i in range(2)
    ]
    for worker in workers:
        worker.start()
    curriculum.start()
    ran = [episode for _ in workers for episode in results.get(timeout=30)]
    for worker in workers:
        worker.join(timeout=30)
        assert worker.exitcode == 0
    wait_for(lambda: len(teacher.updates) == 8)
    key = lambda pair: pair[0]  # noqa: E731
    assert sorted(teacher.updates, key=key) == sorted(ran, key=key)
    sampled = [t.tolist() for t in teacher.sampled]
    assert all(task in sampled for task, _ in ran)


def test_sync_wrappers_under_gymnasiums_async_vector_env(sync: Any) -> None:
    teacher = Recording(make("random", PENDULUM, seed=1))
    curriculum = sync(SpalpCurriculum(teacher))

    def make_env() -> gym.Env:
        env = SpalpTaskWrapper(pendulum())
        return GymnasiumSyncWrapper(env, curriculum.task_space, curriculum.components)

    envs = gym.vector.AsyncVectorEnv([make_env] * 2, context="fork")
    try:
        envs.reset(seed=0)
        returns, ran = np.zeros(2), []
        resetting = np.zeros(2, dtype=bool)  # next-step autoreset: a reset step, no reward
        for _ in range(3 * (EPISODE_STEPS + 1)):
            _, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
            returns += np.where(resetting, 0.0, rewards)
            resetting = terminated | truncated
            for i in np.flatnonzero(resetting):
                ran.append((infos["task"][i].tolist(), float(returns[i])))
                returns[i] = 0.0
    finally:
        envs.close()
    assert len(ran) == 6
    wait_for(lambda: len(teacher.updates) == 6)
    key = lambda pair: pair[0]  # noqa: E731
    for (task, ret), (got_task, got_ret) in zip(
        sorted(ran, key=key), sorted(teacher.updates, key=key), strict=True
    ):
        assert task == got_task and ret == pytest.approx(got_ret, rel=1e-6)  # float32 rewards
