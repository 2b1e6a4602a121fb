"""Tests of the curriculum glue: CurriculumWrapper, TaskQueueWrapper and CurriculumVecEnv."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.rl

pytest.importorskip("stable_baselines3")
gym = pytest.importorskip("gymnasium")

from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from spalp import TaskSpace  # noqa: E402
from spalp.rl.probe import EchoTaskEnv  # noqa: E402
from spalp.rl.vec import CurriculumVecEnv, make_curriculum_vec_env  # noqa: E402
from spalp.rl.wrappers import CurriculumWrapper, TaskQueueWrapper  # noqa: E402
from spalp.teachers import make  # noqa: E402

SPACE = TaskSpace([0.0, 0.0], [3.0, 6.0], names=("h", "s"))


class Recorder:
    """A teacher proxy recording every sample and update."""

    def __init__(self, teacher):
        self.teacher = teacher
        self.task_space = teacher.task_space
        self.sampled: list[np.ndarray] = []
        self.updates: list[tuple[np.ndarray, float, dict]] = []

    def sample(self) -> np.ndarray:
        task = self.teacher.sample()
        self.sampled.append(task.copy())
        return task

    def update(self, task, reward, **info) -> None:
        self.updates.append((np.array(task), float(reward), info))
        self.teacher.update(task, reward, **info)


def probe(**kwargs):
    return lambda: EchoTaskEnv(SPACE, min_len=1, max_len=6, **kwargs)


def run_vec(kind: str, n_envs: int, n_steps: int = 60, seed: int = 3, **env_kwargs):
    rec = Recorder(make("random", SPACE, seed=0))
    venv = make_curriculum_vec_env(
        probe(**env_kwargs), rec, n_envs, vec_env=kind, seed=seed, start_method="fork"
    )
    finished: list[tuple[int, np.ndarray]] = []  # (worker, task from the terminal info)
    try:
        venv.reset()
        for _ in range(n_steps):
            _, _, dones, infos = venv.step(np.zeros((n_envs, 1), dtype=np.float32))
            finished += [(int(i), infos[i]["task"]) for i in np.flatnonzero(dones)]
        state = venv.state_dict()
    finally:
        venv.close()
    return rec, finished, state


@pytest.mark.parametrize("kind", ["dummy", "subproc"])
@pytest.mark.parametrize("n_envs", [1, 3])
def test_every_episode_reaches_the_teacher_once_with_its_task(kind, n_envs):
    rec, finished, state = run_vec(kind, n_envs)
    n_done = len(finished)
    assert n_done > 10
    assert len(rec.updates) == n_done  # exactly once per finished episode
    # Two tasks are drawn per worker at reset, then one per finished episode.
    assert len(rec.sampled) == 2 * n_envs + n_done
    sampled = [tuple(t) for t in rec.sampled]
    reported = [tuple(t) for t, _, _ in rec.updates]
    assert len(set(reported)) == len(reported)  # no episode reported twice
    assert set(reported) <= set(sampled)
    # The tasks still in flight are exactly the sampled ones never reported.
    in_flight = {tuple(t) for t in state["current"] + state["queued"]}
    assert in_flight == set(sampled) - set(reported)
    # Each return is length * (1 + sum(task)) for an integer length in [1, 6]: the return was
    # earned on the reported task, not on a neighbour's.
    for task, ret, info in rec.updates:
        length = ret / (1.0 + task.sum())
        assert abs(length - round(length)) < 1e-9 and 1 <= round(length) <= 6
        assert info == {}
    # Replay the documented schedule: worker i starts on draw i with draw n + i queued; each
    # finished episode (in worker order) hands the worker its queued task and queues the next draw.
    current, queued = list(rec.sampled[:n_envs]), list(rec.sampled[n_envs : 2 * n_envs])
    nxt = 2 * n_envs
    for k, (i, task) in enumerate(finished):
        np.testing.assert_array_equal(task, current[i])
        np.testing.assert_array_equal(rec.updates[k][0], current[i])
        current[i], queued[i] = queued[i], rec.sampled[nxt]
        nxt += 1
    np.testing.assert_array_equal(state["current"], current)
    np.testing.assert_array_equal(state["queued"], queued)


@pytest.mark.parametrize("n_envs", [1, 3])
def test_dummy_and_subproc_agree(n_envs):
    a, _, sa = run_vec("dummy", n_envs)
    b, _, sb = run_vec("subproc", n_envs)
    assert len(a.updates) == len(b.updates)
    for (ta, ra, _), (tb, rb, _) in zip(a.updates, b.updates, strict=True):
        np.testing.assert_array_equal(ta, tb)
        assert ra == rb
    assert sa == sb


def test_success_flag_is_passed():
    rec, finished, _ = run_vec("dummy", 2, success=True)
    assert finished and all(set(info) == {"success"} for _, _, info in rec.updates)
    for task, _, info in rec.updates:
        assert info["success"] == bool(task[0] > 0.5)


def test_state_dict_resume_draws_nothing_from_the_teacher():
    teacher = make("random", SPACE, seed=1)
    venv = make_curriculum_vec_env(probe(), teacher, 2, seed=0)
    venv.reset()
    for _ in range(7):
        venv.step(np.zeros((2, 1), dtype=np.float32))
    state = venv.state_dict()
    saved_teacher = teacher.state_dict()
    venv.close()

    rec = Recorder(make("random", SPACE, seed=1))
    rec.teacher.load_state_dict(saved_teacher)
    resumed = make_curriculum_vec_env(probe(), rec, 2, seed=5)
    resumed.load_state_dict(state)
    resumed.reset()
    assert rec.sampled == []
    assert resumed.get_attr("task_") is not None
    np.testing.assert_array_equal(np.array(resumed.get_attr("task_")), np.array(state["current"]))
    np.testing.assert_array_equal(
        np.array(resumed.get_attr("queued_task_")), np.array(state["queued"])
    )
    resumed.close()
    bad = make_curriculum_vec_env(probe(), rec, 3)
    with pytest.raises(ValueError, match="same n_envs"):
        bad.load_state_dict(state)
    bad.close()


def test_out_of_step_worker_is_detected():
    teacher = make("random", SPACE, seed=0)
    venv = make_curriculum_vec_env(lambda: EchoTaskEnv(SPACE, 2, 2), teacher, 1)
    venv.reset()
    # Queue a task behind the curriculum's back: the worker will run it, the books say otherwise.
    venv.env_method("queue_task", [0.1, 0.2], indices=[0])
    venv.step(np.zeros((1, 1), dtype=np.float32))
    with pytest.raises(RuntimeError, match="curriculum sent"):
        venv.step(np.zeros((1, 1), dtype=np.float32))
    venv.close()


def test_unwrapped_workers_and_silent_envs_are_errors():
    teacher = make("random", SPACE, seed=0)
    with pytest.raises(ValueError, match="TaskQueueWrapper"):
        CurriculumVecEnv(DummyVecEnv([probe()]), teacher)
    venv = make_curriculum_vec_env(probe(report_task=False), teacher, 1)
    with pytest.raises(ValueError, match=r"info\['task'\]"):
        venv.reset()
    venv.close()


def test_bad_tasks_and_arguments():
    queue = TaskQueueWrapper(EchoTaskEnv(SPACE), task_space=SPACE)
    with pytest.raises(ValueError, match="outside the task space"):
        queue.queue_task([4.0, 1.0])
    with pytest.raises(ValueError, match="shape"):
        queue.queue_task([1.0, 1.0, 1.0])
    with pytest.raises(RuntimeError, match="none queued"):
        queue.reset()
    teacher = make("random", SPACE, seed=0)
    with pytest.raises(ValueError, match="n_envs"):
        make_curriculum_vec_env(probe(), teacher, 0)
    with pytest.raises(ValueError, match="vec_env"):
        make_curriculum_vec_env(probe(), teacher, 1, vec_env="ray")


def test_curriculum_wrapper_reports_each_episode_once():
    rec = Recorder(make("random", SPACE, seed=0))
    env = CurriculumWrapper(EchoTaskEnv(SPACE, 1, 4, success=True), rec)
    episodes = 0
    for _ in range(5):
        _, info = env.reset(seed=episodes)
        np.testing.assert_array_equal(info["task"], rec.sampled[-1])
        done = False
        while not done:
            _, _, term, trunc, _ = env.step(np.zeros(1, dtype=np.float32))
            done = term or trunc
        episodes += 1
        env.step(np.zeros(1, dtype=np.float32))  # stepping past the end reports nothing more
    assert len(rec.updates) == episodes == len(rec.sampled)
    for (task, ret, info), sampled in zip(rec.updates, rec.sampled, strict=True):
        np.testing.assert_array_equal(task, sampled)
        assert abs(ret / (1 + task.sum()) - round(ret / (1 + task.sum()))) < 1e-9
        assert info == {"success": bool(task[0] > 0.5)}


def test_curriculum_wrapper_errors():
    teacher = make("random", SPACE, seed=0)
    env = CurriculumWrapper(EchoTaskEnv(SPACE), teacher)
    with pytest.raises(ValueError, match="chooses the tasks"):
        env.reset(options={"task": [1.0, 1.0]})
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros(1, dtype=np.float32))
    silent = CurriculumWrapper(EchoTaskEnv(SPACE, report_task=False), teacher)
    with pytest.raises(ValueError, match="does not report its task"):
        silent.reset()


def test_stump_tracks_through_the_vec_glue():
    pytest.importorskip("Box2D")
    teacher = make("random", SPACE, seed=0)
    rec = Recorder(teacher)
    venv = make_curriculum_vec_env(
        "spalp/StumpTracks-v0", rec, 2, seed=0, env_kwargs={"max_episode_steps": 30}
    )
    venv.reset()
    for _ in range(65):
        venv.step(np.zeros((2, 4), dtype=np.float32))
    venv.close()
    assert len(rec.updates) >= 4
    assert all(set(info) == set() for _, _, info in rec.updates)
