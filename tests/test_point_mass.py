"""Tests of ``spalp/PointMass-v0``: dynamics by hand, the gate and the wall, reward and episode
ends, context distributions, seeding, task validation and Gymnasium's env checker."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import spalp.envs
from spalp.envs import point_mass as pm
from spalp.envs.point_mass import PointMassEnv

DOWN = np.array([0.0, -2.0], dtype=np.float32)


def quiet(env: PointMassEnv) -> PointMassEnv:
    """Switch the dynamics noise off (the env's generator then draws zeros)."""

    class Zeros:
        def standard_normal(self, n: int) -> np.ndarray:
            return np.zeros(n)

    env._np_random = Zeros()  # type: ignore[assignment]
    return env


def run(env: PointMassEnv, action: np.ndarray, steps: int = 100) -> tuple[list, dict]:
    """Step with a fixed action until the episode ends; returns the transitions and last info."""
    out = []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(action)
        out.append((obs, reward, terminated, truncated))
        if terminated or truncated:
            break
    return out, info


def test_registered_with_its_time_limit() -> None:
    assert "spalp/PointMass-v0" in gym.registry and spalp.envs.PointMassEnv is PointMassEnv
    env = gym.make("spalp/PointMass-v0")
    assert env.spec.max_episode_steps == 100
    obs, info = env.reset(seed=0, options={"task": [0.0, 2.0, 1.0]})
    assert obs.shape == (7,) and obs.dtype == np.float32
    np.testing.assert_array_equal(obs, [0.0, 0.0, 3.0, 0.0, 0.0, 2.0, 1.0])
    np.testing.assert_array_equal(info["task"], [0.0, 2.0, 1.0])
    env.close()


@pytest.mark.parametrize(
    "kwargs", [{}, {"with_friction": False}, {"observe_task": False}, {"render_mode": "rgb_array"}]
)
def test_env_checker_passes(kwargs: dict) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # unbounded velocities, the [-10, 10] actions
        check_env(PointMassEnv(**kwargs), skip_render_check=False)
        check_env(gym.make("spalp/PointMass-v0", **kwargs).unwrapped)


def test_one_step_of_explicit_euler_by_hand() -> None:
    env = quiet(PointMassEnv(task=[0.0, 8.0, 0.5]))
    env.reset()
    obs, reward, terminated, truncated, info = env.step(np.array([4.0, -20.0]))  # ay clipped
    x, vx, y, vy = 0.0, 0.0, 3.0, 0.0
    for _ in range(10):
        ax, ay = 1.5 * 4.0 - 0.5 * vx, 1.5 * -10.0 - 0.5 * vy
        x, y, vx, vy = x + 0.01 * vx, y + 0.01 * vy, vx + 0.01 * ax, vy + 0.01 * ay
    np.testing.assert_allclose(obs[:4], [x, vx, y, vy], rtol=1e-6)
    distance = math.hypot(x, y + 3.0)
    assert info["distance"] == pytest.approx(distance)
    assert reward == pytest.approx(math.exp(-0.6 * distance))
    assert not terminated and not truncated and not info["is_success"] and not info["crashed"]


def test_through_the_gate_reaches_the_goal() -> None:
    env = quiet(PointMassEnv(task=[0.0, 1.0, 0.0]))
    env.reset()
    out, info = run(env, DOWN, steps=21)
    ys = [o[0][2] for o in out]
    assert min(ys) < 0.0 and not any(t for _, _, t, _ in out)  # crossed y = 0, no crash
    # Brake to stop near the goal, then hover: success is reported but does not end the episode.
    env2 = quiet(PointMassEnv(task=[0.0, 1.0, 4.0]))  # friction 4: terminal speed 1.5 a / 4
    env2.reset()
    out, info = run(env2, np.array([0.0, -4.0]), steps=100)
    assert len(out) == 100 and out[-1][3] and not out[-1][2]  # truncated after 100 steps
    successes = [o for o in out if math.hypot(o[0][0], o[0][2] + 3) < 0.25]
    assert successes and info["task"].tolist() == [0.0, 1.0, 4.0]


def test_hitting_the_wall_crashes_at_the_crossing() -> None:
    env = quiet(PointMassEnv(task=[2.5, 0.5, 0.0]))
    env.reset()
    out, info = run(env, DOWN)
    obs, reward, terminated, truncated = out[-1]
    assert terminated and not truncated and info["crashed"] and len(out) < 100
    np.testing.assert_array_equal(obs[1:4], [0.0, 0.0, 0.0])  # (x_cross, 0, 0, 0)
    assert obs[0] == pytest.approx(0.0, abs=1e-9)
    assert reward == pytest.approx(math.exp(-0.6 * math.hypot(obs[0], 3.0)))  # crash step paid
    with pytest.raises(RuntimeError, match="reset"):
        env.step(DOWN)


def test_crossing_x_is_interpolated_and_tested_against_the_gate_edges() -> None:
    env = quiet(PointMassEnv(task=[1.0, 1.0, 0.0]))
    env.reset()
    env._state = (0.45, 10.0, 0.05, -10.0)  # crosses y = 0 half-way: x_cross = 0.5, on the edge
    _, _, terminated, _, _ = env.step(np.zeros(2))
    assert not terminated  # |0.5 - 1.0| = 0.5 is not > 0.5
    env.reset()
    env._state = (0.40, 10.0, 0.05, -10.0)  # x_cross = 0.45: outside
    obs, _, terminated, _, _ = env.step(np.zeros(2))
    assert terminated and obs[0] == pytest.approx(0.45)
    env.reset()
    env._state = (0.45, 10.0, -0.05, 10.0)  # upward crossings count too
    _, _, terminated, _, _ = env.step(np.zeros(2))
    assert not terminated


def test_positions_are_clipped_not_velocities() -> None:
    env = quiet(PointMassEnv(task=[0.0, 8.0, 0.0]))
    env.reset()
    out, _ = run(env, np.array([10.0, 10.0]), steps=30)
    obs = out[-1][0]
    assert obs[0] == 4.0 and obs[2] == 4.0 and obs[1] > 10.0 and obs[3] > 10.0


def test_same_seed_and_task_same_episode() -> None:
    actions = np.random.default_rng(0).uniform(-10, 10, (100, 2))

    def episode(seed: int) -> np.ndarray:
        env = PointMassEnv()
        obs, _ = env.reset(seed=seed, options={"task": [0.5, 6.0, 1.0]})
        rows = [obs]
        for a in actions:
            obs, reward, terminated, truncated, _ = env.step(a)
            rows.append(np.append(obs, reward))
            if terminated or truncated:
                break
        return np.concatenate(rows)

    np.testing.assert_array_equal(episode(3), episode(3))
    assert not np.array_equal(episode(3), episode(4))


def test_without_a_task_each_reset_samples_the_target() -> None:
    env = PointMassEnv()
    tasks = np.array([env.reset(seed=s)[1]["task"] for s in range(300)])
    assert np.abs(tasks[:, 0] - 2.5).max() < 0.02
    assert (tasks[:, 1] >= 0.5).all() and 0.3 < (tasks[:, 1] == 0.5).mean() < 0.7
    assert 0.3 < (tasks[:, 2] == 0.0).mean() < 0.7


def test_context_distributions() -> None:
    rng = np.random.default_rng(0)
    target = pm.sample_target_context(rng, 4000)
    initial = pm.sample_initial_context(rng, 4000)
    assert target.shape == initial.shape == (4000, 3)
    for sample in (target, initial):
        assert ((sample >= pm.TASK_SPACE.low) & (sample <= pm.TASK_SPACE.high)).all()
    np.testing.assert_allclose(np.median(target, axis=0), pm.TARGET_MEAN, atol=1e-3)
    # Each initial Gaussian is clipped at 2 std: std 0.9594 of the unclipped one.
    np.testing.assert_allclose(initial.std(axis=0), 0.9594 * pm.INITIAL_STD, atol=0.06)
    mean, std = pm.target_distribution(2)
    np.testing.assert_array_equal(mean, [2.5, 0.5])
    np.testing.assert_array_equal(std, [4e-3, 3.75e-3])
    assert pm.sample_initial_context(rng, dim=2).shape == (2,)
    assert pm.initial_distribution()[0].tolist() == [0.0, 4.25, 2.0]
    assert pm.STD_LOWER_BOUND.tolist() == [0.2, 0.1875, 0.1]
    assert pm.task_space(2).names == ("gate_position", "gate_width")
    with pytest.raises(ValueError, match="dim"):
        pm.task_space(4)


def test_two_dimensional_contexts_have_no_friction() -> None:
    env = quiet(PointMassEnv(with_friction=False))
    assert env.task_space is pm.TASK_SPACE_2D and env.observation_space.shape == (6,)
    obs, info = env.reset(options={"task": [0.0, 2.0]})
    assert obs.shape == (6,) and info["task"].shape == (2,)
    with pytest.raises(ValueError, match="shape"):
        env.reset(options={"task": [0.0, 2.0, 1.0]})


@pytest.mark.parametrize(
    "task", [[0.0, 0.4, 1.0], [4.5, 1.0, 1.0], [0.0, 1.0, -0.1], [0.0, math.nan, 1.0], [0.0, 1.0],
             "abc"],
)  # fmt: skip
def test_bad_tasks_are_refused(task: object) -> None:
    env = PointMassEnv()
    with pytest.raises(ValueError):
        env.reset(options={"task": task})
    with pytest.raises(ValueError):
        env.set_task(task)
    with pytest.raises(ValueError):
        PointMassEnv(task=task)


def test_bad_arguments_actions_and_options_are_refused() -> None:
    with pytest.raises(ValueError, match="render_mode"):
        PointMassEnv(render_mode="human")
    with pytest.raises(ValueError, match="max_episode_steps"):
        PointMassEnv(max_episode_steps=0)
    with pytest.raises(ValueError, match="with_friction"):
        PointMassEnv(with_friction="yes")
    env = PointMassEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(DOWN)
    with pytest.raises(ValueError, match="unknown options"):
        env.reset(options={"gate": 1.0})
    env.reset(seed=0)
    for action in ([0.0], [0.0, math.nan], [[0.0, 1.0]]):
        with pytest.raises(ValueError, match="action"):
            env.step(action)


def test_render_shows_wall_goal_and_mass() -> None:
    env = PointMassEnv(render_mode="rgb_array", task=[0.0, 2.0, 0.0])
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (200, 200, 3) and frame.dtype == np.uint8
    assert (frame[100, :70] == 0).all() and (frame[100, 90:110] == 255).all()  # wall, opening
    assert (frame[175, 100] == [0, 160, 0]).all() and (frame[25, 100] == [220, 0, 0]).all()
    assert PointMassEnv().render() is None
