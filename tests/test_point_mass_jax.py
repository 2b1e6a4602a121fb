"""The JAX point mass (``spalp.envs.point_mass_jax``) against ``spalp/PointMass-v0``: step for
step with the same noise over random tasks and actions, jit and vmap, the noise of ``step``,
finished episodes and the task handling of the jitted path."""

from __future__ import annotations

import copy
import subprocess
import sys

import numpy as np
import pytest

jax = pytest.importorskip("jax")
import gymnasium as gym  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import spalp.envs  # noqa: E402, F401 (registers spalp/PointMass-v0)
from spalp.envs import point_mass as pm  # noqa: E402
from spalp.envs import point_mass_jax as pj  # noqa: E402

#: numpy integrates in float64, JAX in float32. float32 rounds a position of 3 m to 2.4e-7 m
#: and an episode has up to 1 000 substeps, whose rounding errors add up (with a bias where the
#: mass barely moves, ``x + dt * v`` rounding the same way each time): positions end up to
#: ~1e-5 m apart (relative ~1e-5 on velocities), far below any effect of the dynamics. The
#: positions' error is absolute (a mass back near x = 0 keeps the error it gathered at 3 m),
#: and so is the distance's to the goal (it cancels near the goal): both get the tolerance
#: of a position at the bound, ATOL + RTOL * 4 m.
RTOL, ATOL = 1e-5, 1e-5
POSITION_ATOL = ATOL + RTOL * pm.POSITION_LIMIT

_step = jax.jit(pj.step_with_noise)
_reset = jax.jit(pj.reset)


def _controller(obs: np.ndarray, task: np.ndarray) -> np.ndarray:
    """A PD controller through the gate's middle to the goal (makes successes happen)."""
    x, vx, y, vy = obs[:4]
    gate, half = task[0], task[1] / 2
    target = (gate, 1.0) if y > 0.2 and abs(x - gate) > half / 2 else pm.GOAL
    return np.array([4.0 * (target[0] - x) - 3.0 * vx, 4.0 * (target[1] - y) - 3.0 * vy])


def _numpy_episode(env, task, *, seed, mix):
    """One episode of the numpy env; returns its actions ``(n, 2)``, noises ``(n, 10, 2)`` and
    per-step outputs (obs, reward, terminated, truncated, is_success, crashed, distance)."""
    obs, _ = env.reset(seed=seed, options={"task": task})
    # The env draws its noise from np_random only in step(), 20 standard normals per step:
    # a copy of the generator after reset yields exactly the values the env will use.
    noise_rng = copy.deepcopy(env.unwrapped.np_random)
    action_rng = np.random.default_rng(seed + 1)
    actions, noises, rows = [], [], []
    for _ in range(pm.MAX_EPISODE_STEPS):
        action = (1 - mix) * _controller(obs, task) + mix * action_rng.uniform(-15, 15, size=2)
        actions.append(action.astype(np.float32))
        noises.append(pm.NOISE_STD * noise_rng.standard_normal(2 * pm.N_SUBSTEPS))
        obs, reward, terminated, truncated, info = env.step(actions[-1])
        rows.append((obs, reward, terminated, truncated, info["is_success"], info["crashed"],
                     info["distance"]))  # fmt: skip
        if terminated or truncated:
            break
    assert terminated or truncated
    # Both envs get the same noise: the copy is exactly where the env's generator is.
    assert noise_rng.bit_generator.state == env.unwrapped.np_random.bit_generator.state
    outputs = [np.array(column) for column in zip(*rows, strict=True)]
    return np.array(actions), np.array(noises).reshape(-1, pm.N_SUBSTEPS, 2), outputs


@jax.jit
def _rollout(state, actions, noises, params):
    """``step_with_noise`` over a padded episode (steps after the end are no-ops)."""

    def body(state, inputs):
        obs, state, reward, terminated, truncated, info = pj.step_with_noise(
            state, inputs[0], inputs[1], params
        )
        return state, (obs, reward, terminated, truncated, info["is_success"],
                       info["crashed"], info["distance"], state.done)  # fmt: skip

    return jax.lax.scan(body, state, (actions, noises))[1]


def _episode(task, *, with_friction, observe_task, seed, mix, max_diff):
    """Run one episode in both envs with the same actions and noise, compare every step;
    returns the counts of ``(crash, success, truncation)`` steps and updates ``max_diff``."""
    env = gym.make("spalp/PointMass-v0", with_friction=with_friction, observe_task=observe_task)
    params = pj.EnvParams(with_friction=with_friction, observe_task=observe_task)
    first_obs, _ = env.reset(seed=seed, options={"task": task})
    actions, noises, (obs, reward, terminated, truncated, success, crashed, distance) = (
        _numpy_episode(env, task, seed=seed, mix=mix)
    )
    env.close()
    jobs, state = _reset(jax.random.key(seed), np.asarray(task), params)
    np.testing.assert_allclose(np.asarray(jobs), first_obs, rtol=RTOL, atol=ATOL)
    n, pad = len(actions), pm.MAX_EPISODE_STEPS - len(actions)
    padded = [np.pad(a, [(0, pad)] + [(0, 0)] * (a.ndim - 1)) for a in (actions, noises)]
    out = [np.asarray(column) for column in _rollout(state, *padded, params)]
    jobs, jreward, jterm, jtrunc, jsuccess, jcrashed, jdistance, jdone = out
    np.testing.assert_allclose(jobs[:n, [0, 2]], obs[:, [0, 2]], atol=POSITION_ATOL)
    np.testing.assert_allclose(jobs[:n, 1:2], obs[:, 1:2], rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(jobs[:n, 3:], obs[:, 3:], rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(jreward[:n], reward, rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(jdistance[:n], distance, atol=POSITION_ATOL)
    for got, want in ((jterm, terminated), (jtrunc, truncated), (jsuccess, success),
                      (jcrashed, crashed), (jdone, terminated | truncated)):  # fmt: skip
        np.testing.assert_array_equal(got[:n], want)
    assert jdone[n:].all() and not jreward[n:].any()  # after the end: no-ops
    velocity = np.abs(jobs[:n, [1, 3]] - obs[:, [1, 3]])
    diffs = {
        "position": np.abs(jobs[:n, [0, 2]] - obs[:, [0, 2]]).max(),
        "velocity": velocity.max(),
        "velocity_rel": (velocity / np.maximum(np.abs(obs[:, [1, 3]]), 1.0)).max(),
        "distance": np.abs(jdistance[:n] - distance).max(),
        "reward": np.abs(jreward[:n] - reward).max(),
    }
    for name, value in diffs.items():
        max_diff[name] = max(max_diff.get(name, 0.0), float(value))
    return np.array([terminated.sum(), success.sum(), truncated.sum()])


def test_equals_the_numpy_env_step_for_step() -> None:
    rng = np.random.default_rng(2024)
    counts, max_diff, n = np.zeros(3, dtype=int), {}, 0
    for with_friction in (True, False):
        space = pm.task_space(3 if with_friction else 2)
        narrow = np.array([3.0, 0.5, 1.0][: space.dim])  # far right and narrow: crashes
        wide = np.array([0.0, 8.0, 0.5][: space.dim])  # open: the controller succeeds
        left = np.array([-3.0, 0.5, 0.0][: space.dim])
        cases = [(narrow, 1.0), (narrow, 0.5), (left, 1.0), (wide, 0.0), (wide, 0.3)]
        cases += [(space.sample_uniform(rng), mix) for mix in (0.0, 0.1, 0.5, 1.0) * 2]
        for i, (task, mix) in enumerate(cases):
            counts += _episode(
                task, with_friction=with_friction, observe_task=i % 4 != 3, seed=100 + n,
                mix=mix, max_diff=max_diff,
            )  # fmt: skip
            n += 1
    crashes, successes, truncations = counts
    assert n == 26 and crashes > 0 and successes > 0 and truncations > 0
    print(f"max differences over {n} episodes, {counts} (crash, success, truncation) steps: "
          f"{max_diff}", file=sys.stderr)  # fmt: skip


def test_truncates_itself_at_max_episode_steps_as_the_numpy_env() -> None:
    env = pm.PointMassEnv(max_episode_steps=7)
    params = pj.EnvParams(max_episode_steps=7)
    env.reset(seed=5, options={"task": [0.0, 8.0, 0.0]})
    _, state = pj.reset(None, jnp.array([0.0, 8.0, 0.0]), params)
    zeros = np.zeros((pm.N_SUBSTEPS, 2))
    for t in range(7):
        _, _, _, truncated, _ = env.step(np.zeros(2, dtype=np.float32))
        _, state, _, _, jtrunc, _ = _step(state, np.zeros(2), zeros, params)
        assert bool(jtrunc) == truncated == (t == 6)
    assert bool(state.done) and int(state.time) == 7


def _assert_same_trees(got, want, index=None, **tolerance) -> None:
    """Leaf by leaf: equal (or close, with ``rtol``/``atol``), ``got`` taken at ``index``."""
    for a, b in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(want), strict=True):
        a = np.asarray(a) if index is None else np.asarray(a)[index]
        np.testing.assert_allclose(a, np.asarray(b), **({"rtol": 0} | tolerance))


def _batch_of_states(params: pj.EnvParams, n: int = 8):
    rng = np.random.default_rng(3)
    space = pm.task_space(params.task_dim)
    states = []
    for _ in range(n):
        _, state = pj.reset(None, space.sample_uniform(rng), params)
        for _ in range(int(rng.integers(0, 30))):
            noise = pm.NOISE_STD * rng.standard_normal((pm.N_SUBSTEPS, 2))
            _, state, *_ = _step(state, rng.uniform(-10, 10, 2), noise, params)
        states.append(state)
    return states, rng


def test_jit_and_vmap_equal_single_calls() -> None:
    params = pj.EnvParams()
    states, rng = _batch_of_states(params)
    actions = rng.uniform(-12, 12, (8, 2)).astype(np.float32)
    noises = (pm.NOISE_STD * rng.standard_normal((8, pm.N_SUBSTEPS, 2))).astype(np.float32)
    batch = jax.tree_util.tree_map(lambda *leaves: jnp.stack(leaves), *states)
    batched = jax.jit(jax.vmap(pj.step_with_noise, in_axes=(0, 0, 0, None)))
    out = batched(batch, actions, noises, params)
    for i, state in enumerate(states):
        call = pj.step_with_noise if i == 0 else _step  # eagerly once, then jitted
        single = call(state, actions[i], noises[i], params)
        _assert_same_trees(out, single, i, rtol=1e-6, atol=1e-7)
    assert out[0].shape == (8, pj.observation_size(params)) and out[0].dtype == jnp.float32


def test_step_draws_the_noise_from_its_key() -> None:
    params = pj.EnvParams()
    _, state = pj.reset(None, jnp.array([0.0, 2.0, 1.0]), params)
    key = jax.random.key(7)
    a = jax.jit(pj.step)(key, state, jnp.array([1.0, -3.0]), params)
    b = _step(state, jnp.array([1.0, -3.0]), pj.sample_noise(key), params)
    _assert_same_trees(a, b)
    noise = np.asarray(jax.vmap(pj.sample_noise)(jax.random.split(jax.random.key(0), 4000)))
    assert noise.shape == (4000, pm.N_SUBSTEPS, 2) and noise.dtype == np.float32
    # 80 000 draws: the mean's standard error is 1.8e-4, the std's 1.3e-4.
    assert abs(noise.mean()) < 1e-3 and abs(noise.std() - pm.NOISE_STD) < 1e-3
    assert abs(np.corrcoef(noise[:, :, 0].ravel(), noise[:, :, 1].ravel())[0, 1]) < 0.02


def test_a_finished_episode_is_left_alone() -> None:
    params = pj.EnvParams()
    _, state = pj.reset(None, jnp.array([3.0, 0.5, 0.0]), params)
    zeros = jnp.zeros((pm.N_SUBSTEPS, 2))
    for _ in range(100):
        _, state, _, terminated, _, _ = _step(state, jnp.array([0.0, -10.0]), zeros, params)
        if bool(terminated):
            break
    assert bool(terminated) and bool(state.done)
    np.testing.assert_array_equal(np.asarray(state.velocity), [0.0, 0.0])
    assert float(state.position[1]) == 0.0  # on the wall's line, left of the gate
    _, after, reward, terminated, truncated, info = _step(state, jnp.ones(2), zeros, params)
    _assert_same_trees(after, state)
    assert float(reward) == 0.0 and not bool(terminated | truncated | info["is_success"])


def test_tasks_are_clipped_in_the_jitted_path_and_checked_on_the_host() -> None:
    params = pj.EnvParams()
    obs, state = _reset(None, jnp.array([5.0, 0.1, -1.0]), params)
    np.testing.assert_array_equal(np.asarray(state.task), [4.0, 0.5, 0.0])
    np.testing.assert_array_equal(np.asarray(obs)[4:], [4.0, 0.5, 0.0])
    with pytest.raises(ValueError, match="task"):
        pj.check_task([5.0, 0.1, -1.0], params)
    with pytest.raises(ValueError):
        pj.check_task([0.0, 2.0], params)  # 2-D task for the 3-D env
    np.testing.assert_array_equal(pj.check_task([0.0, 2.0], pj.EnvParams(with_friction=False)),
                                  [0.0, 2.0])  # fmt: skip
    with pytest.raises(ValueError, match="shape"):
        pj.reset(None, jnp.zeros(2), params)
    _, state = pj.reset(None, jnp.array([1.0, 2.0]), pj.EnvParams(with_friction=False))
    assert state.task.shape == (2,)


@pytest.mark.parametrize(
    "kwargs", [{"with_friction": 1}, {"observe_task": "yes"}, {"max_episode_steps": 0},
               {"max_episode_steps": 2.5}, {"max_episode_steps": True}],
)  # fmt: skip
def test_params_refuse_bad_settings(kwargs: dict) -> None:
    with pytest.raises((ValueError, TypeError), match=next(iter(kwargs))):
        pj.EnvParams(**kwargs)


def test_import_spalp_envs_does_not_import_jax_module() -> None:
    code = (
        "import spalp.envs, sys; "
        "print('spalp.envs.point_mass_jax' in sys.modules, 'jax' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
