"""``TaskParams``: any Gymnasium env made task-settable by mapping task dimensions to parameters."""

from __future__ import annotations

import warnings
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from spalp import TaskSpace
from spalp.teachers import make

pytestmark = pytest.mark.rl

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from spalp.envs import TaskParams  # noqa: E402

#: Pendulum's mass (kg) and length (m).
PENDULUM = TaskSpace([0.5, 0.5], [2.0, 2.0], names=("m", "l"))


def pendulum(**kwargs: Any) -> TaskParams:
    return TaskParams(gym.make("Pendulum-v1", **kwargs), PENDULUM)


class Toy(gym.Env):
    """A one-step env with a nested parameter, recording what its reset saw."""

    observation_space = gym.spaces.Box(-1.0, 1.0, shape=(1,))
    action_space = gym.spaces.Discrete(2)

    def __init__(self) -> None:
        self.world = SimpleNamespace(gravity=9.81)
        self.friction = 0.1
        self.seen_at_reset: list[tuple[float, float, Any]] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple:
        super().reset(seed=seed)
        self.seen_at_reset.append((self.world.gravity, self.friction, options))
        return np.zeros(1, dtype=np.float32), {"inner": True}

    def step(self, action: int) -> tuple:
        return np.zeros(1, dtype=np.float32), 1.0, True, False, {}


TOY = TaskSpace([1.0, 0.0], [20.0, 1.0], names=("gravity", "friction"))


def toy(**kwargs: Any) -> TaskParams:
    setters = {"gravity": "world.gravity", "friction": lambda env, v: setattr(env, "friction", v)}
    return TaskParams(Toy(), TOY, setters, **kwargs)


# ---------------------------------------------------------------------- the task contract
def test_one_line_pendulum_takes_its_task_at_reset() -> None:
    env = pendulum()
    assert env.task_space is PENDULUM
    _, info = env.reset(seed=0, options={"task": [1.5, 0.8]})
    assert (env.unwrapped.m, env.unwrapped.l) == (1.5, 0.8)
    assert info["task"].dtype == np.float64
    np.testing.assert_array_equal(info["task"], [1.5, 0.8])
    for _ in range(3):
        *_, info = env.step(env.action_space.sample())
        np.testing.assert_array_equal(info["task"], [1.5, 0.8])
    np.testing.assert_array_equal(env.task, [1.5, 0.8])


def test_a_reset_without_task_keeps_the_last_one_and_the_default_is_the_centre() -> None:
    env = pendulum()
    _, info = env.reset(seed=0)
    np.testing.assert_array_equal(info["task"], [1.25, 1.25])
    assert env.unwrapped.m == 1.25
    env.reset(options={"task": [0.5, 2.0]})
    env.unwrapped.m = 99.0  # something changed the parameter: the next reset restores the task
    _, info = env.reset(options={})
    np.testing.assert_array_equal(info["task"], [0.5, 2.0])
    assert (env.unwrapped.m, env.unwrapped.l) == (0.5, 2.0)


def test_explicit_default_task() -> None:
    env = TaskParams(gym.make("Pendulum-v1"), PENDULUM, default_task=(1.0, 1.0))
    _, info = env.reset(seed=0)
    np.testing.assert_array_equal(info["task"], [1.0, 1.0])
    np.testing.assert_array_equal(env.default_task, [1.0, 1.0])
    with pytest.raises(ValueError, match=r"default_task is outside the task space: dimension 0"):
        TaskParams(gym.make("Pendulum-v1"), PENDULUM, default_task=(0.1, 1.0))


def test_dotted_paths_and_setter_functions_apply_before_the_inner_reset() -> None:
    calls: list[tuple[Any, Any]] = []

    def set_friction(env: Any, value: float) -> None:
        calls.append((env, value))
        env.friction = value

    env = TaskParams(Toy(), TOY, {"gravity": "world.gravity", "friction": set_friction})
    _, info = env.reset(seed=1, options={"task": [3.7, 0.25], "other": 1})
    assert info["inner"] is True
    np.testing.assert_array_equal(info["task"], [3.7, 0.25])
    # The inner reset saw the new parameters, and got the other options without "task".
    assert env.unwrapped.seen_at_reset[-1] == (3.7, 0.25, {"other": 1})
    assert calls == [(env.unwrapped, 0.25)] and type(calls[0][1]) is float
    env.reset()
    assert env.unwrapped.seen_at_reset[-1] == (3.7, 0.25, None)


class Rebuilding(Toy):
    """Builds a new world at every reset (as Box2D envs do)."""

    def reset(self, **kwargs: Any) -> tuple:
        self.world = SimpleNamespace(gravity=9.81)
        return super().reset(**kwargs)


def test_apply_after_reset_for_envs_that_rebuild_their_parameters() -> None:
    setters = {"gravity": "world.gravity", "friction": "friction"}
    before = TaskParams(Rebuilding(), TOY, setters)
    before.reset(options={"task": [2.0, 0.5]})
    assert before.unwrapped.world.gravity == 9.81  # set, then rebuilt by the env's reset
    after = TaskParams(Rebuilding(), TOY, setters, apply_at="after_reset")
    after.reset(options={"task": [2.0, 0.5]})
    assert (after.unwrapped.world.gravity, after.unwrapped.friction) == (2.0, 0.5)
    after.step(0)
    assert after.unwrapped.world.gravity == 2.0
    with pytest.raises(ValueError, match=r"apply_at must be one of .*'during'"):
        TaskParams(Toy(), TOY, setters, apply_at="during")


def test_step_reports_the_task_of_the_episode() -> None:
    env = toy()
    env.reset(options={"task": [2.0, 0.5]})
    *_, terminated, _, info = env.step(0)
    assert terminated
    np.testing.assert_array_equal(info["task"], [2.0, 0.5])


def test_passes_gymnasiums_env_checker() -> None:
    for env in (pendulum(), TaskParams(gym.make("Pendulum-v1").unwrapped, PENDULUM)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env)
        expected = ("different from the unwrapped version", "symmetric and normalized space")
        unexpected = [
            str(w.message) for w in caught if not any(e in str(w.message) for e in expected)
        ]
        assert unexpected == []


def test_spec_rebuilds_the_wrapper() -> None:
    env = pendulum()
    again = env.spec.make()
    assert isinstance(again, TaskParams) and again.task_space == PENDULUM


# ---------------------------------------------------------------------- errors
def test_a_task_outside_the_space_is_refused_naming_the_value() -> None:
    env = pendulum()
    with pytest.raises(ValueError, match=r"dimension 1 \(l\) is 3\.0, allowed \[0\.5, 2\.0\]"):
        env.reset(options={"task": [1.0, 3.0]})
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.reset(options={"task": [1.0]})


def test_setters_must_map_exactly_the_task_dimensions() -> None:
    with pytest.raises(ValueError, match=r"missing \['l'\], unknown \['mass'\]"):
        TaskParams(gym.make("Pendulum-v1"), PENDULUM, {"m": "m", "mass": "m"})


def test_unknown_attribute_path_names_dimension_and_path() -> None:
    with pytest.raises(ValueError, match=r"task dimension 'l'.*no attribute 'length'"):
        TaskParams(gym.make("Pendulum-v1"), PENDULUM, {"m": "m", "l": "length"})
    with pytest.raises(ValueError, match=r"env\.unwrapped\.world \(SimpleNamespace\).*'g'"):
        TaskParams(Toy(), TOY, {"gravity": "world.g", "friction": "friction"})
    unnamed = TaskSpace([0.0], [1.0])
    with pytest.raises(ValueError, match="'x0'"):
        TaskParams(gym.make("Pendulum-v1"), unnamed)


def test_bad_setters_and_spaces_are_type_errors() -> None:
    with pytest.raises(TypeError, match="attribute path"):
        TaskParams(Toy(), TOY, {"gravity": 3, "friction": "friction"})
    with pytest.raises(TypeError, match="setters must be a mapping"):
        TaskParams(Toy(), TOY, ["world.gravity", "friction"])  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"spalp\.TaskSpace"):
        TaskParams(Toy(), PENDULUM.to_box())  # type: ignore[arg-type]


# ---------------------------------------------------------------------- with the curriculum glue
class _ReadBack(gym.Wrapper):
    """Reads Pendulum's m and l at every step; reports the rows seen at the episode's end."""

    def reset(self, **kwargs: Any) -> tuple:
        self._seen: list[tuple[float, float]] = []
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._seen.append((self.env.unwrapped.m, self.env.unwrapped.l))
        if terminated or truncated:
            info["params_seen"] = np.unique(np.array(self._seen), axis=0)
        return obs, reward, terminated, truncated, info


class _Recording:
    """A teacher proxy recording what it samples and the updates it gets."""

    def __init__(self, teacher: Any) -> None:
        self.teacher, self.task_space = teacher, teacher.task_space
        self.sampled: list[np.ndarray] = []
        self.updates: list[tuple[np.ndarray, float]] = []

    def sample(self) -> np.ndarray:
        self.sampled.append(self.teacher.sample())
        return self.sampled[-1]

    def update(self, task: np.ndarray, reward: float, **info: Any) -> None:
        self.teacher.update(task, reward, **info)
        self.updates.append((np.asarray(task), reward))


def test_pendulum_under_curriculum_vec_env_runs_each_episode_on_the_teachers_task() -> None:
    pytest.importorskip("stable_baselines3")
    from spalp.rl.vec import make_curriculum_vec_env

    teacher = _Recording(make("random", PENDULUM, seed=0))
    venv = make_curriculum_vec_env(
        lambda: TaskParams(_ReadBack(gym.make("Pendulum-v1")), PENDULUM), teacher, 2, seed=0
    )
    venv.reset()
    finished = []
    for _ in range(450):  # 200-step episodes: 2 per worker
        actions = np.stack([venv.action_space.sample() for _ in range(venv.num_envs)])
        _, _, dones, infos = venv.step(actions)
        finished += [infos[i] for i in np.flatnonzero(dones)]
    venv.close()
    assert len(finished) == len(teacher.updates) == 4
    sampled = [t.tolist() for t in teacher.sampled]
    for info, (task, ret) in zip(finished, teacher.updates, strict=True):
        np.testing.assert_array_equal(info["params_seen"], [task])  # one (m, l) all episode long
        np.testing.assert_array_equal(info["task"], task)
        assert task.tolist() in sampled and ret == info["episode_return"]
    assert len({tuple(t) for t, _ in teacher.updates}) == 4  # four episodes, four tasks


def test_pendulum_under_curriculum_wrapper() -> None:
    from spalp.rl.wrappers import CurriculumWrapper

    teacher = _Recording(make("random", PENDULUM, seed=1))
    env = CurriculumWrapper(
        TaskParams(gym.make("Pendulum-v1", max_episode_steps=10), PENDULUM), teacher
    )
    for episode in range(3):
        env.reset(seed=episode)
        assert [env.unwrapped.m, env.unwrapped.l] == teacher.sampled[-1].tolist()
        done = False
        while not done:
            *_, terminated, truncated, _ = env.step(env.action_space.sample())
            done = terminated or truncated
    assert [t.tolist() for t, _ in teacher.updates] == [t.tolist() for t in teacher.sampled]
