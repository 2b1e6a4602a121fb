"""Tests of the MuJoCo ball-catching arm (``spalp.envs.ball_catching``)."""

from __future__ import annotations

import itertools
import os

import numpy as np
import pytest

pytestmark = pytest.mark.mujoco

# MuJoCo picks its OpenGL backend when it is first imported: ask for headless EGL before that.
os.environ.setdefault("MUJOCO_GL", "egl")
mujoco = pytest.importorskip("mujoco")
gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

# Importing spalp.envs registers spalp/BallCatching-v0.
from spalp.envs import ball_catching as bc  # noqa: E402
from spalp.envs.ball_catching import BallCatchingEnv  # noqa: E402


def run_episode(
    env: BallCatchingEnv, seed: int, task=None, actions=None
) -> tuple[float, dict, int]:
    """Play one episode (zero actions unless ``actions`` given); return (return, info, steps)."""
    options = None if task is None else {"task": task}
    env.reset(seed=seed, options=options)
    total, steps = 0.0, 0
    while True:
        a = np.zeros(5) if actions is None else actions[steps]
        _, reward, terminated, truncated, info = env.step(a)
        total += reward
        steps += 1
        if terminated or truncated:
            return total, info, steps


# ---------------------------------------------------------------------- context helpers
def test_task_space_and_samplers() -> None:
    space = bc.TASK_SPACE
    assert space.names == ("phi", "r", "d")
    np.testing.assert_allclose(space.low, [0.125 * np.pi, 0.6, 0.75])
    np.testing.assert_allclose(space.high, [0.5 * np.pi, 1.1, 4.0])
    rng = np.random.default_rng(0)
    assert bc.sample_target_context(rng).shape == (3,)
    target = bc.sample_target_context(rng, 20_000)
    easy = bc.sample_easy_context(rng, 20_000)
    for s in (target, easy):
        assert s.shape == (20_000, 3)
        assert np.all(s >= space.low) and np.all(s <= space.high)
    # Clipping piles mass on the bounds of the wide target distribution.
    assert np.mean(target[:, 0] == space.low[0]) > 0.1
    # The easy distribution is narrow in (phi, r): its moments survive clipping.
    np.testing.assert_allclose(easy[:, :2].mean(axis=0), [0.68, 0.9], atol=2e-3)
    np.testing.assert_allclose(easy[:, :2].var(axis=0), [1e-3, 1e-3], rtol=0.05)
    with pytest.raises(ValueError, match="n must be"):
        bc.sample_easy_context(rng, -1)


def test_target_point_and_throw_formula() -> None:
    task = np.array([0.25 * np.pi, 1.0, 2.0])
    p = bc.target_point(task)
    np.testing.assert_allclose(p, [0.0, -np.cos(0.25 * np.pi), 0.75 + np.sin(0.25 * np.pi)])
    assert bc.flight_time(2.0) == pytest.approx(0.6)
    p0 = np.array([2.0, -0.7, 1.0])
    v0 = bc.ball_initial_velocity(task, p0)
    np.testing.assert_allclose(v0, (p - p0) / 0.6 + np.array([0.0, 0.0, 9.81 * 0.6 / 2]))
    # The exact parabola passes through p* at T.
    np.testing.assert_allclose(p0 + v0 * 0.6 - np.array([0, 0, 9.81 * 0.36 / 2]), p, atol=1e-12)


# ---------------------------------------------------------------------- throws
def test_ball_only_throw_passes_target_at_flight_time() -> None:
    env = BallCatchingEnv(ball_only=True)
    lo, hi = bc.TASK_SPACE.low, bc.TASK_SPACE.high
    corners = [np.array(c) for c in itertools.product(*zip(lo, hi, strict=True))]
    rng = np.random.default_rng(5)
    tasks = [*corners, *bc.TASK_SPACE.sample_uniform(rng, 8)]
    for i, task in enumerate(tasks):
        env.reset(seed=i, options={"task": task})
        p_star, t_star = bc.target_point(task), bc.flight_time(task[2])
        times, positions = [env.sim_time], [env.ball_position()]
        while env.sim_time < t_star + 0.02:
            _, _, terminated, _, info = env.step(np.zeros(5))
            assert not terminated, f"ball hit {info['contact']} before T for task {task}"
            times.append(env.sim_time)
            positions.append(env.ball_position())
        pos = np.array(positions)
        at_t = np.array([np.interp(t_star, times, pos[:, k]) for k in range(3)])
        err = np.linalg.norm(at_t - p_star)
        assert err < 0.01, f"task {task}: ball {err * 100:.2f} cm from p* at T"


def test_ball_only_ends_on_the_ground() -> None:
    env = BallCatchingEnv(ball_only=True, task=[0.68, 0.9, 0.85])  # aimed right at the resting net
    _, info, steps = run_episode(env, seed=0)
    assert info["contact"] == "ground" and info["is_success"] is False
    assert steps < 200


def test_contacts_are_checked_after_every_substep() -> None:
    env = BallCatchingEnv(ball_only=True, task=[1.0, 0.9, 3.0])
    for seed in range(3):
        _, info, _ = run_episode(env, seed=seed)
        assert info["contact"] == "ground"
        # The episode stopped at the first substep in contact: the ball is at most one 2 ms
        # substep's travel into the ground.
        z, vz = env.ball_position()[2], env.ball_velocity()[2]
        assert 0.02 - abs(vz) * 0.002 - 1e-9 <= z <= 0.02


def test_hitting_the_arm_is_a_failure() -> None:
    env = BallCatchingEnv(task=[0.912, 0.673, 1.0])  # p* on the middle of the resting forearm
    for seed in range(3):
        total, info, steps = run_episode(env, seed=seed)
        assert info["contact"] == "forearm" and info["is_success"] is False
        assert total == pytest.approx(0.275 * steps)  # no catch bonus


def test_holding_still_catch_rates() -> None:
    env = BallCatchingEnv()
    rates = {}
    for name, sampler in (("easy", bc.sample_easy_context), ("target", bc.sample_target_context)):
        tasks = sampler(np.random.default_rng(123), 200)
        caught = [
            run_episode(env, seed=1000 + i, task=t)[1]["is_success"] for i, t in enumerate(tasks)
        ]
        rates[name] = float(np.mean(caught))
    assert rates["easy"] >= 0.70, rates
    assert rates["target"] <= 0.10, rates


def test_catch_reward_uses_true_net_normal() -> None:
    env = BallCatchingEnv(task=[0.68, 0.9, 0.85])
    for seed in range(20):
        env.reset(seed=seed)
        while True:
            _, reward, terminated, truncated, info = env.step(np.zeros(5))
            if terminated or truncated:
                break
        if info["is_success"]:
            break
    else:
        pytest.fail("no easy throw was caught in 20 tries")
    assert info["contact"] == "net" and terminated
    _, normal_out = env.net_pose()
    v = env.ball_velocity()
    expected = 0.275 + 50.0 + 25.0 * float(-normal_out @ v / np.linalg.norm(v)) ** 5
    assert reward == pytest.approx(expected)
    assert 25.0 < reward < 76.0


def test_holding_still_is_stable() -> None:
    env = BallCatchingEnv(ball_only=True, task=[0.5 * np.pi, 1.1, 4.0])  # the longest flight
    env.reset(seed=3)
    for _ in range(100):
        obs, *_ = env.step(np.zeros(5))
    q_des, q, qdot = obs[:5], obs[5:10], obs[13:18]
    np.testing.assert_allclose(q, q_des, atol=1e-3)
    assert np.abs(qdot).max() < 1e-3


# ---------------------------------------------------------------------- gymnasium API
def test_check_env_passes() -> None:
    check_env(BallCatchingEnv(), skip_render_check=True)
    check_env(BallCatchingEnv(observe_task=True), skip_render_check=True)


def test_registered_env_has_time_limit() -> None:
    env = gymnasium.make("spalp/BallCatching-v0")
    assert env.spec.max_episode_steps == 200
    assert isinstance(env.unwrapped, BallCatchingEnv)
    env.close()


def test_env_truncates_itself() -> None:
    env = BallCatchingEnv(max_episode_steps=3, task=[1.0, 0.9, 4.0])
    env.reset(seed=0)
    flags = [env.step(np.zeros(5))[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(5))
    with pytest.raises(RuntimeError, match="reset"):
        BallCatchingEnv().step(np.zeros(5))


def test_same_seed_same_episode() -> None:
    actions = np.random.default_rng(9).uniform(-1.0, 1.0, size=(200, 5))
    runs = []
    for _ in range(2):
        env = BallCatchingEnv()
        obs0, info0 = env.reset(seed=42)
        trace = [obs0]
        for a in actions:
            obs, reward, terminated, truncated, _ = env.step(a)
            trace.append(np.append(obs, reward))
            if terminated or truncated:
                break
        runs.append((info0["task"], np.concatenate(trace)))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    # A different seed gives a different episode.
    other = BallCatchingEnv().reset(seed=43)[0]
    assert not np.array_equal(other, runs[0][1][:21])


def test_context_is_applied() -> None:
    env = BallCatchingEnv(observe_task=True)
    assert env.task_space == bc.TASK_SPACE and env.task is None
    task = np.array([0.3 * np.pi, 0.7, 3.1])
    obs, info = env.reset(seed=1, options={"task": task})
    np.testing.assert_array_equal(info["task"], task)
    np.testing.assert_allclose(obs[-3:], task, rtol=1e-6)
    p0 = env.ball_position()
    assert p0[0] == pytest.approx(3.1)
    assert -0.75 <= p0[1] <= -0.65 and 0.8 <= p0[2] <= 1.8
    np.testing.assert_allclose(obs[10:13], p0, rtol=1e-6)
    t = 0.5 + 0.05 * 3.1
    p_star = np.array([0.0, -0.7 * np.cos(0.3 * np.pi), 0.75 + 0.7 * np.sin(0.3 * np.pi)])
    expected_v0 = (p_star - p0) / t + np.array([0.0, 0.0, 9.81 * t / 2])
    np.testing.assert_allclose(env.ball_velocity(), expected_v0, rtol=1e-12)
    # The task persists across resets and is echoed in every step's info.
    _, info = env.reset(seed=2)
    np.testing.assert_array_equal(info["task"], task)
    np.testing.assert_array_equal(env.step(np.zeros(5))[4]["task"], task)
    # set_task(None) goes back to sampling mu(c).
    env.set_task(None)
    assert not np.array_equal(env.reset(seed=2)[1]["task"], task)


def test_reset_noise_and_observation_layout() -> None:
    env = BallCatchingEnv()
    obs, _ = env.reset(seed=0)
    assert obs.shape == (21,) and obs.dtype == np.float32
    q = obs[5:10]
    assert np.all(np.abs(q - bc.REST_QPOS) <= 0.05 + 1e-6)
    np.testing.assert_allclose(obs[:5], q)  # the set-point starts at the initial pose
    assert np.all(np.abs(obs) <= 10.0)
    # The rest pose puts the net where the reference puts it, facing +x.
    env.data.qpos[:5] = bc.REST_QPOS
    mujoco.mj_kinematics(env.model, env.data)
    centre, normal = env.net_pose()
    np.testing.assert_allclose(centre, [0.0, -0.70, 1.32], atol=1e-6)
    np.testing.assert_allclose(normal, [1.0, 0.0, 0.0], atol=1e-9)


def test_actions_are_clipped_and_validated() -> None:
    env = BallCatchingEnv(task=[1.0, 0.9, 4.0])
    env.reset(seed=0)
    high = env.action_space.high.astype(np.float64)
    _, reward, *_ = env.step(10 * high)
    assert reward == pytest.approx(0.275 - 0.005 * float(high @ high))
    assert float(high @ high) == pytest.approx(114.24)
    for bad in (np.zeros(4), np.array([np.nan, 0, 0, 0, 0])):
        with pytest.raises(ValueError, match="desired joint velocities"):
            env.step(bad)


@pytest.mark.parametrize(
    "task",
    [
        [0.1, 0.9, 2.0],  # phi below 0.125 pi
        [1.0, 1.2, 2.0],  # r above 1.1
        [1.0, 0.9, 0.5],  # d below 0.75
        [1.0, 0.9],  # wrong shape
        [1.0, np.nan, 2.0],  # not finite
        "far",
    ],
)
def test_bad_tasks_raise(task) -> None:
    env = BallCatchingEnv()
    with pytest.raises(ValueError):
        env.set_task(task)
    with pytest.raises(ValueError):
        env.reset(options={"task": task})
    with pytest.raises(ValueError):
        BallCatchingEnv(task=task)


def test_bad_constructor_arguments() -> None:
    with pytest.raises(ValueError, match="render_mode"):
        BallCatchingEnv(render_mode="human")
    with pytest.raises(ValueError, match="max_episode_steps"):
        BallCatchingEnv(max_episode_steps=0)


def test_return_range_is_documented() -> None:
    lo, hi = bc.RETURN_RANGE
    assert lo < 0 < hi
    # The worst case in the docs: the costliest action until the ball lands (<= 115 steps).
    assert lo <= (0.275 - 0.005 * 114.24) * 115


# ---------------------------------------------------------------------- rendering
def test_rgb_array_render() -> None:
    env = BallCatchingEnv(render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    try:
        frame = env.render()
    except Exception as exc:  # no usable OpenGL backend on this machine
        pytest.skip(f"MuJoCo offscreen rendering unavailable with MUJOCO_GL=egl: {exc!r}")
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 1.0  # not a blank image
    env.close()
    assert BallCatchingEnv().render() is None
