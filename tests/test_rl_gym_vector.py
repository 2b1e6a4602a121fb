"""Tests of CurriculumVectorEnv: one teacher for Gymnasium's SyncVectorEnv / AsyncVectorEnv."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytestmark = pytest.mark.rl

gym = pytest.importorskip("gymnasium", minversion="1.1")

from gymnasium.vector import AutoresetMode, SyncVectorEnv  # noqa: E402

from spalp import TaskSpace  # noqa: E402
from spalp.rl.gym_vector import CurriculumVectorEnv, make_curriculum_vector_env  # noqa: E402
from spalp.rl.probe import EchoTaskEnv  # noqa: E402
from spalp.rl.wrappers import TaskQueueWrapper  # noqa: E402
from spalp.teachers import make  # noqa: E402

SPACE = TaskSpace([0.0, 0.0], [3.0, 6.0], names=("h", "s"))
NEXT, SAME, DISABLED = AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED


class Recorder:
    """A teacher proxy recording every sample and update."""

    def __init__(self, teacher):
        self.teacher = teacher
        self.task_space = teacher.task_space
        self.sampled: list[np.ndarray] = []
        self.updates: list[tuple[np.ndarray, float, dict]] = []
        self.events: list[str] = []  # "sample" / "update", in call order

    def sample(self) -> np.ndarray:
        task = self.teacher.sample()
        self.sampled.append(task.copy())
        self.events.append("sample")
        return task

    def update(self, task, reward, **info) -> None:
        self.updates.append((np.array(task), reward, info))
        self.events.append("update")
        self.teacher.update(task, reward, **info)


def probe(min_len: int = 1, max_len: int = 6, **kwargs):
    return lambda: EchoTaskEnv(SPACE, min_len=min_len, max_len=max_len, **kwargs)


def build(rec, n_envs, mode=NEXT, kind="sync", env=None, seed=3):
    return make_curriculum_vector_env(
        env or probe(), rec, n_envs, vectorization=kind, seed=seed, autoreset_mode=mode,
        start_method="fork",
    )  # fmt: skip


def zeros(n_envs: int) -> np.ndarray:
    return np.zeros((n_envs, 1), dtype=np.float32)


def terminal(infos, mode):
    return infos.get("final_info", {}) if mode == SAME else infos


def run(kind, n_envs, mode, n_steps=60, check_queues=False):
    """Run the probe; return the recorder, (step, worker, task, return, length) rows, state."""
    rec = Recorder(make("random", SPACE, seed=0))
    venv = build(rec, n_envs, mode, kind)
    rows, summed = [], np.zeros(n_envs)  # summed: each worker's rewards as this loop sees them
    try:
        venv.reset()
        for t in range(n_steps):
            _, rewards, term, trunc, infos = venv.step(zeros(n_envs))
            summed += rewards
            final = terminal(infos, mode)
            for i in np.flatnonzero(term | trunc):
                ret = final["episode_return"][i]
                assert ret == summed[i]  # the worker's float64 sum is the loop's
                rows.append((t, int(i), final["task"][i], ret, int(final["length"][i])))
                summed[i] = 0.0
            if check_queues:
                assert_queues_match(venv)
        state = venv.state_dict()
    finally:
        venv.close()
    return rec, rows, state


def assert_queues_match(venv):
    """Each worker holds exactly the tasks the wrapper's books say (nothing lost or replaced)."""
    for i, worker in enumerate(venv.unwrapped.call("queue_state")):
        assert worker["worker_index"] == i
        pending = venv._pending[i]
        assert worker["queued_task"] == (None if pending is None else pending.tolist())
        if not venv._finished[i]:
            assert worker["task"] == venv._current[i].tolist()


@pytest.mark.parametrize("mode", [NEXT, SAME], ids=["next_step", "same_step"])
@pytest.mark.parametrize("n_envs", [1, 3])
def test_every_episode_reaches_the_teacher_once_with_its_task(n_envs, mode):
    rec, rows, state = run("sync", n_envs, mode, check_queues=True)
    n_done = len(rows)
    assert n_done > 10
    steps = [t for t, *_ in rows]
    if n_envs > 1:  # workers finish at different steps, and sometimes in the same one
        assert len(set(steps)) < len(steps) and len({i for _, i, *_ in rows}) == n_envs
    assert len(rec.updates) == n_done  # exactly once per finished episode
    ahead = n_envs if mode == SAME else 0  # SAME_STEP draws one episode ahead
    assert len(rec.sampled) == n_envs + ahead + n_done
    # Each finished episode reaches the teacher before the draw that replaces it.
    assert rec.events[n_envs + ahead :] == ["update", "sample"] * n_done
    reported = [tuple(t) for t, _, _ in rec.updates]
    assert len(set(reported)) == n_done  # no episode reported twice
    in_flight = {tuple(t) for t in state["current"] + state["queued"] if t is not None}
    assert in_flight == {tuple(t) for t in rec.sampled} - set(reported)
    # Replay the schedule: worker i starts on draw i (SAME_STEP: with draw n + i queued); each
    # finished episode, in worker order, is reported, then the next draw goes to its worker.
    current = list(rec.sampled[:n_envs])
    queued = list(rec.sampled[n_envs : n_envs + ahead]) or [None] * n_envs
    nxt = n_envs + ahead
    for (_, i, task, ret, length), (u_task, u_ret, u_info) in zip(rows, rec.updates, strict=True):
        np.testing.assert_array_equal(task, current[i])
        np.testing.assert_array_equal(u_task, current[i])
        assert type(u_ret) is float and u_ret == ret  # float64, summed in the worker
        assert u_ret == pytest.approx(length * (1.0 + current[i].sum()), rel=1e-12)
        assert u_info == {}
        if mode == SAME:
            current[i], queued[i] = queued[i], rec.sampled[nxt]
        else:
            current[i] = rec.sampled[nxt]
        nxt += 1
    np.testing.assert_array_equal(state["current"], current)
    if mode == SAME:
        np.testing.assert_array_equal(state["queued"], queued)
    else:
        assert state["queued"] == [None] * n_envs
    assert state["n_reported"] == n_done


@pytest.mark.parametrize("mode", [NEXT, SAME], ids=["next_step", "same_step"])
def test_async_agrees_with_sync(mode):
    a, rows_a, sa = run("sync", 3, mode)
    b, rows_b, sb = run("async", 3, mode)
    assert len(a.updates) == len(b.updates) > 10
    for (ta, ra, _), (tb, rb, _) in zip(a.updates, b.updates, strict=True):
        np.testing.assert_array_equal(ta, tb)
        assert ra == rb
    assert [r[:2] for r in rows_a] == [r[:2] for r in rows_b]
    assert sa == sb


def test_disabled_mode_resets_through_the_reset_mask():
    rec = Recorder(make("random", SPACE, seed=0))
    venv = build(rec, 3, DISABLED)
    venv.reset()
    done_total = 0
    for _ in range(40):
        _, _, term, trunc, _ = venv.step(zeros(3))
        done = term | trunc
        done_total += int(done.sum())
        if done.any():
            with pytest.raises(RuntimeError, match="reset them first"):
                venv.step(zeros(3))
            _, reset_infos = venv.reset(options={"reset_mask": done})
            assert reset_infos["_task"].tolist() == done.tolist()
            assert_queues_match(venv)
    assert len(rec.updates) == done_total > 5
    assert len(rec.sampled) == 3 + done_total
    venv.close()


def test_success_flag_is_passed():
    rec = Recorder(make("random", SPACE, seed=0))
    venv = build(rec, 2, SAME, env=probe(success=True))
    venv.reset()
    for _ in range(20):
        venv.step(zeros(2))
    venv.close()
    assert rec.updates
    for task, _, info in rec.updates:
        assert info == {"success": bool(task[0] > 0.5)}


@pytest.mark.parametrize("mode", [NEXT, SAME], ids=["next_step", "same_step"])
def test_state_dict_resume_continues_the_teachers_draws(mode):
    rec = Recorder(make("random", SPACE, seed=1))
    venv = build(rec, 2, mode, seed=0)
    venv.reset()
    for t in range(100):  # stop right after an episode ends (NEXT_STEP: before its worker resets)
        _, _, term, trunc, _ = venv.step(zeros(2))
        if t >= 5 and (term | trunc).any():
            break
    state = json.loads(json.dumps(venv.state_dict()))
    saved_teacher = rec.teacher.state_dict()
    reported = {tuple(t) for t, _, _ in rec.updates}
    in_flight = {tuple(t) for t in state["current"] + state["queued"] if t is not None}
    assert in_flight == {tuple(t) for t in rec.sampled} - reported
    n_before = len(rec.sampled)
    for _ in range(30):  # the uninterrupted run
        venv.step(zeros(2))
    venv.close()

    resumed_rec = Recorder(make("random", SPACE, seed=1))
    resumed_rec.teacher.load_state_dict(saved_teacher)
    resumed = build(resumed_rec, 2, mode, seed=5)
    resumed.load_state_dict(state)
    resumed.reset()
    assert resumed_rec.sampled == []  # the restart draws nothing
    workers = resumed.unwrapped.call("queue_state")
    assert [w["task"] for w in workers] == state["current"]
    assert [w["queued_task"] for w in workers] == state["queued"]
    for _ in range(30):
        resumed.step(zeros(2))
    resumed.close()
    # The random teacher's draws do not depend on updates: the resumed run continues its stream.
    later = rec.sampled[n_before:]
    k = min(len(later), len(resumed_rec.sampled))
    assert k > 3
    np.testing.assert_array_equal(later[:k], resumed_rec.sampled[:k])
    assert resumed.n_reported_ == state["n_reported"] + len(resumed_rec.updates)

    bad = build(resumed_rec, 3, mode)
    with pytest.raises(ValueError, match="same n_envs"):
        bad.load_state_dict(state)
    with pytest.raises(ValueError, match="not a CurriculumVectorEnv state"):
        bad.load_state_dict({"current": []})
    bad.close()


def fixed_length_env(rec, mode, n_envs=1, kind="sync"):
    venv = build(rec, n_envs, mode, kind, env=probe(2, 2))
    venv.reset()
    return venv


def test_task_queued_behind_the_curriculums_back_is_detected():
    teacher = make("random", SPACE, seed=0)
    venv = fixed_length_env(teacher, NEXT)  # episodes of 2 steps
    venv.step(zeros(1))
    venv.step(zeros(1))  # ends; the curriculum queues the next task
    venv.unwrapped.call("queue_task", [0.1, 0.2])  # replaces it behind the curriculum's back
    with pytest.raises(RuntimeError, match="curriculum sent"):
        venv.step(zeros(1))  # the worker resets on the wrong task
    venv.close()
    venv = fixed_length_env(teacher, SAME)
    venv.unwrapped.call("queue_task", [0.1, 0.2])
    venv.step(zeros(1))
    with pytest.raises(RuntimeError, match="curriculum sent"):
        venv.step(zeros(1))  # ends and resets on the wrong task in the same step
    venv.close()


def test_worker_running_another_task_is_detected_at_its_terminal_step():
    venv = fixed_length_env(make("random", SPACE, seed=0), NEXT, n_envs=2, kind="async")
    other = np.array([0.1, 0.2])
    tasks = [np.array(venv.state_dict()["current"][0]), other]  # worker 0 keeps its own task
    venv.unwrapped.set_attr("task_", tasks)  # TaskQueueWrapper's record of the running task
    venv.unwrapped.set_attr("_task", tasks)  # and the task EchoTaskEnv runs
    venv.step(zeros(2))
    with pytest.raises(RuntimeError, match="worker 1 finished an episode on task"):
        venv.step(zeros(2))
    venv.close()


def test_task_queue_delivery_by_worker_index():
    queue = TaskQueueWrapper(EchoTaskEnv(SPACE), task_space=SPACE, worker_index=2)
    assert queue.queue_tasks({0: [1.0, 1.0], 1: [2.0, 2.0]}) is False
    assert queue.queued_task_ is None
    assert queue.queue_tasks({2: [1.0, 2.0]}) is True
    with pytest.raises(RuntimeError, match="not yet started"):
        queue.queue_tasks({2: [2.0, 3.0]})  # a queued task is never silently replaced
    assert queue.queue_tasks({2: [2.0, 3.0]}, replace=True)
    _, info = queue.reset()
    np.testing.assert_array_equal(info["task"], [2.0, 3.0])
    assert queue.queue_state() == {"worker_index": 2, "task": [2.0, 3.0], "queued_task": None}
    with pytest.raises(ValueError, match="outside the task space"):
        queue.queue_tasks({2: [4.0, 1.0]})
    with pytest.raises(RuntimeError, match="worker_index"):
        TaskQueueWrapper(EchoTaskEnv(SPACE)).queue_tasks({0: [1.0, 1.0]})
    with pytest.raises(ValueError, match="worker_index"):
        TaskQueueWrapper(EchoTaskEnv(SPACE), worker_index=-1)


def test_hand_built_vector_envs_and_bad_arguments():
    teacher = make("random", SPACE, seed=0)
    # Indices left unset are assigned in worker order; the glue then runs as usual.
    fns = [lambda: TaskQueueWrapper(EchoTaskEnv(SPACE), task_space=SPACE) for _ in range(2)]
    venv = CurriculumVectorEnv(SyncVectorEnv(fns), teacher)
    assert [w["worker_index"] for w in venv.unwrapped.call("queue_state")] == [0, 1]
    venv.reset(seed=0)
    venv.step(zeros(2))
    with pytest.raises(ValueError, match="chooses the tasks"):
        venv.reset(options={"task": [1.0, 1.0]})
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": [True, False]})
    venv.close()
    with pytest.raises(ValueError, match="TaskQueueWrapper"):
        CurriculumVectorEnv(SyncVectorEnv([probe()]), teacher)
    swapped = [
        lambda: TaskQueueWrapper(EchoTaskEnv(SPACE), worker_index=1),
        lambda: TaskQueueWrapper(EchoTaskEnv(SPACE), worker_index=0),
    ]
    with pytest.raises(ValueError, match=r"worker indices are \[1, 0\]"):
        CurriculumVectorEnv(SyncVectorEnv(swapped), teacher)
    silent = build(teacher, 1, env=probe(report_task=False))
    with pytest.raises(ValueError, match=r"info\['task'\]"):
        silent.reset()
    silent.close()
    with pytest.raises(RuntimeError, match="before reset"):
        build(teacher, 1).step(zeros(1))
    with pytest.raises(ValueError, match="n_envs"):
        make_curriculum_vector_env(probe(), teacher, 0)
    with pytest.raises(ValueError, match="vectorization"):
        make_curriculum_vector_env(probe(), teacher, 1, vectorization="ray")
    with pytest.raises(ValueError, match="autoreset_mode"):
        make_curriculum_vector_env(probe(), teacher, 1, autoreset_mode="sometimes")


def test_cleanrl_style_loop_with_alp_gmm():
    teacher = Recorder(make("alp-gmm", SPACE, seed=0, fit_rate=10))
    envs = make_curriculum_vector_env(probe(1, 8), teacher, 4, seed=0)
    envs = gym.wrappers.vector.RecordEpisodeStatistics(envs)
    envs.action_space.seed(0)
    next_obs, _ = envs.reset()
    episodic_returns = []
    for _ in range(300):
        actions = envs.action_space.sample()
        next_obs, _, _, _, infos = envs.step(actions)
        assert next_obs.shape == (4, 3)
        if "episode" in infos:
            episodic_returns += infos["episode"]["r"][infos["_episode"]].tolist()
    envs.close()
    assert len(teacher.updates) == len(episodic_returns) > 100
    np.testing.assert_allclose([r for _, r, _ in teacher.updates], episodic_returns)
    assert teacher.teacher.n_gmm_samples_ > 0  # ALP-GMM fitted and samples from its mixture
