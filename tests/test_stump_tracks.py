"""Tests of the Stump Tracks walker (``spalp.envs.stump_tracks``)."""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest

pytestmark = pytest.mark.rl

pytest.importorskip("Box2D")
gymnasium = pytest.importorskip("gymnasium")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # headless pygame for rgb_array rendering

from gymnasium.utils.env_checker import check_env  # noqa: E402
from scipy.stats import norm  # noqa: E402

import spalp  # noqa: E402
import spalp.envs  # noqa: E402  (registers spalp/StumpTracks-v0)
from spalp.envs import stump_tracks as st  # noqa: E402
from spalp.envs.stump_tracks import StumpTracksEnv  # noqa: E402

SIGMA = st.STUMP_HEIGHT_STD
FLOOR = st.MIN_STUMP_HEIGHT


def censored_normal_moments(mu: float, sigma: float, floor: float) -> tuple[float, float]:
    """Mean and std of ``max(X, floor)`` for ``X ~ N(mu, sigma)``."""
    a = (floor - mu) / sigma
    p_low = norm.cdf(a)
    # E[X 1{X > floor}] and E[X^2 1{X > floor}] of the normal, in closed form.
    m1 = mu * (1 - p_low) + sigma * norm.pdf(a)
    m2 = (mu**2 + sigma**2) * (1 - p_low) + sigma * (mu + floor) * norm.pdf(a)
    mean = floor * p_low + m1
    second = floor**2 * p_low + m2
    return mean, float(np.sqrt(max(second - mean**2, 0.0)))


def stumps_for(task, seeds) -> np.ndarray:
    env = StumpTracksEnv()
    out = []
    for seed in seeds:
        env.reset(seed=seed, options={"task": task})
        out.append(env.stumps_)
    env.close()
    return np.concatenate(out)


@pytest.fixture
def env():
    e = StumpTracksEnv()
    yield e
    e.close()


# ---------------------------------------------------------------------- API conformance
@pytest.mark.filterwarnings("ignore:.*alternative render modes")
def test_check_env_direct():
    e = StumpTracksEnv()
    check_env(e)
    e.close()


def test_check_env_via_make():
    e = gymnasium.make("spalp/StumpTracks-v0")
    assert e.spec.max_episode_steps == 2000
    assert isinstance(e.unwrapped, StumpTracksEnv)
    check_env(e.unwrapped)
    e.close()


def test_spaces_match_classic_walker(env):
    assert env.observation_space.shape == (24,)
    assert env.action_space.shape == (4,)
    np.testing.assert_array_equal(env.action_space.low, -1)
    np.testing.assert_array_equal(env.action_space.high, 1)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (24,) and obs.dtype == np.float32


def test_task_space_attribute(env):
    expected = spalp.TaskSpace([0, 0], [3, 6], names=("stump_height", "obstacle_spacing"))
    assert StumpTracksEnv.TASK_SPACE == expected
    assert env.task_space == expected


# ---------------------------------------------------------------------- task handling
def test_default_task_and_info_echo(env):
    _, info = env.reset(seed=0)
    assert info["task"].dtype == np.float64
    np.testing.assert_array_equal(info["task"], st.DEFAULT_TASK)
    _, _, _, _, info = env.step(env.action_space.sample())
    np.testing.assert_array_equal(info["task"], st.DEFAULT_TASK)


def test_constructor_task():
    e = StumpTracksEnv(task=(1.5, 2.0))
    _, info = e.reset(seed=0)
    np.testing.assert_array_equal(info["task"], [1.5, 2.0])
    e.close()


def test_reset_option_task_echoed_and_persistent(env):
    _, info = env.reset(seed=0, options={"task": [2.0, 3.0]})
    np.testing.assert_array_equal(info["task"], [2.0, 3.0])
    for _ in range(3):
        info = env.step(np.zeros(4, dtype=np.float32))[4]
        np.testing.assert_array_equal(info["task"], [2.0, 3.0])
    _, info = env.reset(seed=1)  # no new task: the last one stays in force
    np.testing.assert_array_equal(info["task"], [2.0, 3.0])


def test_set_task_applies_at_next_reset(env):
    env.reset(seed=0, options={"task": [0.5, 5.0]})
    env.set_task([2.5, 1.0])
    info = env.step(np.zeros(4, dtype=np.float32))[4]
    np.testing.assert_array_equal(info["task"], [0.5, 5.0])  # not yet
    _, info = env.reset(seed=0)
    np.testing.assert_array_equal(info["task"], [2.5, 1.0])
    # A task given to reset overrides a pending set_task.
    env.set_task([1.0, 1.0])
    _, info = env.reset(seed=0, options={"task": [3.0, 6.0]})
    np.testing.assert_array_equal(info["task"], [3.0, 6.0])
    _, info = env.reset(seed=0)
    np.testing.assert_array_equal(info["task"], [3.0, 6.0])


@pytest.mark.parametrize(
    "task",
    [
        [3.5, 1.0],  # height above 3
        [-0.1, 1.0],
        [1.0, 6.5],  # spacing above 6
        [1.0, -1.0],
        [1.0],  # wrong shape
        [1.0, 2.0, 3.0],
        [[1.0, 2.0]],
        [np.nan, 1.0],
        [1.0, np.inf],
        "ab",
    ],
)
def test_bad_tasks_raise(env, task):
    with pytest.raises(ValueError, match="task"):
        env.set_task(task)
    with pytest.raises(ValueError, match="task"):
        env.reset(seed=0, options={"task": task})
    with pytest.raises(ValueError, match="task"):
        StumpTracksEnv(task=task)


def test_unknown_option_raises(env):
    with pytest.raises(ValueError, match="unknown options"):
        env.reset(seed=0, options={"tsk": [1.0, 1.0]})


def test_bad_render_mode_raises():
    with pytest.raises(ValueError, match="render_mode"):
        StumpTracksEnv(render_mode="rgb")


# ---------------------------------------------------------------------- determinism
def rollout(seed: int, task, n_steps: int = 100) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Observations, rewards and final stumps of ``n_steps`` fixed random actions."""
    e = StumpTracksEnv()
    obs, _ = e.reset(seed=seed, options={"task": task})
    actions = np.random.default_rng(123).uniform(-1, 1, size=(n_steps, 4)).astype(np.float32)
    observations, rewards = [obs], []
    for a in actions:
        obs, r, terminated, truncated, _ = e.step(a)
        observations.append(obs)
        rewards.append(r)
        if terminated or truncated:
            obs, _ = e.reset()
            observations.append(obs)
    stumps = e.stumps_.copy()
    e.close()
    return np.array(observations), np.array(rewards), stumps


def test_same_seed_and_task_same_episode():
    obs_a, rew_a, st_a = rollout(7, (1.2, 2.5))
    obs_b, rew_b, st_b = rollout(7, (1.2, 2.5))
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    np.testing.assert_array_equal(st_a, st_b)


def test_different_seed_different_terrain(env):
    env.reset(seed=1, options={"task": (1.0, 1.0)})
    a = env.stumps_.copy()
    env.reset(seed=2)
    b = env.stumps_.copy()
    np.testing.assert_array_equal(a[:, 0], b[:, 0])  # positions are set by the task alone
    assert not np.array_equal(a[:, 1], b[:, 1])


def test_new_terrain_each_unseeded_reset(env):
    env.reset(seed=3, options={"task": (1.0, 1.0)})
    a = env.stumps_.copy()
    env.reset()
    assert not np.array_equal(a[:, 1], env.stumps_[:, 1])


# ---------------------------------------------------------------------- task reaches the terrain
@pytest.mark.parametrize("height", [0.0, 0.5, 1.5, 3.0])
def test_stump_heights_follow_task(height):
    stumps = stumps_for((height, 1.0), seeds=range(5))
    mean, std = censored_normal_moments(height, SIGMA, FLOOR)
    n = len(stumps)
    assert n > 300
    assert stumps[:, 1].min() >= FLOOR
    assert abs(stumps[:, 1].mean() - mean) < 4 * std / np.sqrt(n)
    assert 0.7 * std < stumps[:, 1].std() < 1.3 * std


@pytest.mark.parametrize("spacing", [0.0, 0.005, 1.0, 2.7, 6.0])
def test_gaps_follow_task(spacing):
    stumps = stumps_for((1.0, spacing), seeds=[0])
    x = stumps[:, 0]
    gaps = np.diff(x) - st.STUMP_WIDTH
    np.testing.assert_allclose(gaps, max(spacing, st.MIN_SPACING), rtol=0, atol=1e-9)
    # Stumps start at the end of the start pad and fill the track up to the finish line.
    assert x[0] == st.TERRAIN_STARTPAD
    assert x[-1] + st.STUMP_WIDTH <= st.FINISH_LINE + 1e-9
    assert x[-1] + st.STUMP_WIDTH + max(spacing, st.MIN_SPACING) + st.STUMP_WIDTH > st.FINISH_LINE


def test_zero_height_is_flat_ish():
    stumps = stumps_for((0.0, 3.0), seeds=range(5))
    # Floored N(0, 0.1): a few centimetres at most (0.6 steps = 28 cm is > 5 sigma).
    assert stumps[:, 1].max() < 0.6
    assert stumps[:, 1].mean() < 0.1


def test_stumps_are_bodies_in_the_world(env):
    env.reset(seed=0, options={"task": (2.0, 2.0)})
    tops, lefts = [], []
    for body in env.terrain:
        for fixture in body.fixtures:
            verts = np.array(fixture.shape.vertices)
            if len(verts) == 4:  # polygons are stumps; the ground is made of 2-vertex edges
                tops.append(verts[:, 1].max() - st.TERRAIN_HEIGHT)
                lefts.append(verts[:, 0].min())
    order = np.argsort(lefts)
    # Box2D stores vertices in float32.
    np.testing.assert_allclose(
        np.array(lefts)[order], env.stumps_[:, 0] * st.TERRAIN_STEP, rtol=0, atol=1e-5
    )
    np.testing.assert_allclose(
        np.array(tops)[order], env.stumps_[:, 1] * st.TERRAIN_STEP, rtol=0, atol=1e-5
    )


def test_lidar_sees_tall_stumps(env):
    # The last (most forward-looking) lidar ray reaches the first stump only when it is tall.
    obs_flat, _ = env.reset(seed=0, options={"task": (0.0, 6.0)})
    obs_tall, _ = env.reset(seed=0, options={"task": (3.0, 0.0)})
    assert obs_flat[23] == 1.0
    assert obs_tall[23] < 1.0


# ---------------------------------------------------------------------- rendering, pickling
def test_rgb_array_render():
    e = StumpTracksEnv(render_mode="rgb_array", task=(2.5, 1.0))
    e.reset(seed=0)
    for _ in range(3):
        e.step(np.zeros(4, dtype=np.float32))
    frame = e.render()
    e.close()
    assert frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[:2] == (400, 600)
    assert frame.dtype == np.uint8
    assert (frame == 255).all(axis=2).any()  # the white stumps are visible


def test_pickle_keeps_task():
    e = StumpTracksEnv(task=(2.0, 4.0))
    e2 = pickle.loads(pickle.dumps(e))
    _, info = e2.reset(seed=0)
    np.testing.assert_array_equal(info["task"], [2.0, 4.0])
    e.close()
    e2.close()
