"""The JAX PPO core (``spalp.rl.jax_ppo``): GAE against a numpy reference, the loss against a
hand-computed case, a random-teacher run on the JAX point mass (the teacher gets exactly the
finished episodes, on the tasks the envs ran; same seed, same parameters) and one iteration at
the reference settings."""

from __future__ import annotations

import math

import numpy as np
import pytest

jax = pytest.importorskip("jax")
pytest.importorskip("optax")
import jax.numpy as jnp  # noqa: E402

import spalp.teachers  # noqa: E402
from spalp.envs import point_mass as pm  # noqa: E402
from spalp.rl import jax_ppo as jp  # noqa: E402

SMALL = jp.PPOConfig(n_steps=256, n_envs=2, n_epochs=2, n_minibatches=4)


def _gae_numpy(rewards, values, dones, last_value, gamma, lam):
    """SB3's loop, written out: dones[t] ends the episode of transition t."""
    adv = np.zeros_like(values)
    running = np.zeros_like(last_value)
    for t in reversed(range(len(rewards))):
        next_value = last_value if t == len(rewards) - 1 else values[t + 1]
        alive = 1.0 - dones[t]
        delta = rewards[t] + gamma * next_value * alive - values[t]
        running = delta + gamma * lam * alive * running
        adv[t] = running
    return adv, adv + values


def test_gae_equals_numpy_reference():
    rng = np.random.default_rng(1)
    rewards = rng.normal(size=(50, 3)).astype(np.float32)
    values = rng.normal(size=(50, 3)).astype(np.float32)
    dones = rng.random((50, 3)) < 0.15
    last = rng.normal(size=3).astype(np.float32)
    adv, ret = jp.gae(jnp.asarray(rewards), jnp.asarray(values), jnp.asarray(dones),
                      jnp.asarray(last), 0.95, 0.99)  # fmt: skip
    as64 = lambda x: x.astype(np.float64)  # noqa: E731
    ref_adv, ref_ret = _gae_numpy(as64(rewards), as64(values), as64(dones), as64(last), 0.95, 0.99)
    np.testing.assert_allclose(np.asarray(adv), ref_adv, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(ret), ref_ret, rtol=1e-5, atol=1e-5)


def _zero_params(obs_size: int, log_std: float) -> dict:
    """Parameters whose mean action and value are 0 everywhere."""
    params = jp.init_params(jax.random.PRNGKey(0), obs_size, jp.PPOConfig())
    params = jax.tree_util.tree_map(jnp.zeros_like, params)
    params["log_std"] = jnp.full((2,), log_std, jnp.float32)
    return params


def test_ppo_loss_hand_computed():
    # Mean 0, std e^0 = 1, value 0: log pi(a) = -|a|^2 / 2 - log(2 pi).
    params = _zero_params(3, 0.0)
    actions = np.array([[1.0, 0.0], [0.0, 0.0]], np.float32)
    new_logp = np.array([-0.5 - math.log(2 * math.pi), -math.log(2 * math.pi)])
    ratios = np.array([1.5, 0.5])  # outside the clip range [0.8, 1.2] on both sides
    minibatch = {
        "obs": jnp.zeros((2, 3)),
        "action": jnp.asarray(actions),
        "log_prob": jnp.asarray(new_logp - np.log(ratios), jnp.float32),
        "advantage": jnp.asarray([3.0, 1.0]),  # normalised: (1, -1) / sqrt(2)
        "return": jnp.asarray([2.0, -1.0]),
    }
    loss, aux = jp.ppo_loss(params, minibatch, jp.PPOConfig(ent_coef=0.5))
    a = np.array([1.0, -1.0]) / (math.sqrt(2.0) + 1e-8)
    # sample 0: A > 0, min(1.5 A, 1.2 A) = 1.2 A; sample 1: A < 0, min(0.5 A, 0.8 A) = 0.8 A
    policy_loss = -np.mean([1.2 * a[0], 0.8 * a[1]])  # = -0.2 / sqrt(2)
    assert policy_loss == pytest.approx(-0.2 / math.sqrt(2))
    value_loss = np.mean([4.0, 1.0])  # SB3's mse, no 0.5
    entropy = 2 * (0.5 + 0.5 * math.log(2 * math.pi))
    expected = policy_loss + 0.5 * (-entropy) + 1.0 * value_loss
    assert float(aux["policy_loss"]) == pytest.approx(policy_loss, rel=1e-5)
    assert float(aux["value_loss"]) == pytest.approx(value_loss, rel=1e-6)
    assert float(aux["entropy"]) == pytest.approx(entropy, rel=1e-6)
    assert float(loss) == pytest.approx(expected, rel=1e-5)


class _Spy:
    """Records what a teacher drew and what it was fed."""

    def __init__(self, teacher):
        self.teacher, self.drawn, self.fed = teacher, [], []
        self.task_space = teacher.task_space

    def sample_batch(self, n):
        tasks = self.teacher.sample_batch(n)
        self.drawn.append(tasks.copy())
        return tasks

    def update_batch(self, tasks, rewards, infos):
        self.fed.append((np.array(tasks), np.array(rewards), list(infos)))
        self.teacher.update_batch(tasks, rewards, infos)


def _run(seed: int, config: jp.PPOConfig = SMALL, steps: int = 1024):
    spy = _Spy(spalp.teachers.make("random", pm.TASK_SPACE, seed=0))
    params, history = jp.train(spy, total_steps=steps, seed=seed, n_envs=config.n_envs,
                               config=config)  # fmt: skip
    return spy, params, history


def test_a_short_queue_doubles_and_equals_a_long_one():
    """A rollout that needs more tasks than ``task_queue`` reruns with the queue doubled: the
    first iteration (same key, same stream prefix) equals one drawn with a long queue."""
    import dataclasses

    short = dataclasses.replace(SMALL, task_queue=1)
    long = dataclasses.replace(SMALL, task_queue=SMALL.batch_size)
    spy_s, params_s, history_s = _run(3, short, steps=SMALL.batch_size)
    spy_l, params_l, history_l = _run(3, long, steps=SMALL.batch_size)
    assert history_s == history_l and history_s[0]["n_episodes"] > 1
    for a, b in zip(jax.tree_util.tree_leaves(params_s), jax.tree_util.tree_leaves(params_l),
                    strict=True):  # fmt: skip
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    (tasks_s, returns_s, _), (tasks_l, returns_l, _) = spy_s.fed[0], spy_l.fed[0]
    np.testing.assert_array_equal(tasks_s, tasks_l)
    np.testing.assert_array_equal(returns_s, returns_l)
    sizes = [len(d) for d in spy_s.drawn[1:]]  # 1, then as many again each time: 1, 1, 2, 4...
    assert sizes[0] == 1 and all(b == sum(sizes[: i + 1]) for i, b in enumerate(sizes[1:]))
    assert sum(sizes) >= len(tasks_s) - SMALL.n_envs and len(sizes) > 1


def test_random_teacher_run_feeds_exactly_the_finished_episodes():
    spy, params, history = _run(0, steps=3 * SMALL.batch_size)
    assert len(history) == 3
    assert [d.shape for d in spy.drawn] == [(2, 3)] + [(SMALL.task_queue, 3)] * 3
    fed = np.concatenate([tasks for tasks, _, _ in spy.fed])
    n_fed = len(fed)
    assert spy.teacher.n_episodes_ == n_fed == sum(h["n_episodes"] for h in history)
    # Tasks started: the first ones, then a prefix of each queue; all but the n_envs in
    # flight have finished. Each fed task is one of them (exact float64), each at most once.
    assert n_fed > 0
    # Each finished episode starts the next queued task: rollout r starts the first
    # len(fed[r]) tasks of its queue.
    started = {tuple(t) for t in spy.drawn[0]}
    for queue, (tasks, _, _) in zip(spy.drawn[1:], spy.fed, strict=True):
        started |= {tuple(t) for t in queue[: len(tasks)]}
    fed_set = {tuple(t) for t in fed}
    assert len(fed_set) == n_fed and fed_set <= started
    assert len(started - fed_set) == SMALL.n_envs  # the episodes still running
    assert set(map(tuple, spy.drawn[0])) <= fed_set  # the first episodes ended (100 steps)
    # Without crashes before 100 steps, 3 * 256 steps on 2 envs end >= 2 * 7 episodes.
    assert n_fed >= 2 * 7
    for _, rewards, infos in spy.fed:
        assert np.all(np.isfinite(rewards)) and np.all(rewards > 0)
        assert np.all(rewards <= 1 / (1 - 0.95))
        assert all(set(info) == {"success"} for info in infos)
    leaves = jax.tree_util.tree_leaves(params)
    assert all(np.all(np.isfinite(np.asarray(x))) for x in leaves)
    assert params["actor"][0]["w"].shape == (7, 64) and params["critic"][-1]["w"].shape == (64, 1)
    assert all(math.isfinite(h["value_loss"]) for h in history)


def test_same_seed_same_params():
    _, first, h1 = _run(3)
    _, second, h2 = _run(3)
    _, other, _ = _run(4)
    same = jax.tree_util.tree_map(lambda a, b: bool(np.array_equal(a, b)), first, second)
    assert all(jax.tree_util.tree_leaves(same)) and h1 == h2
    assert not np.array_equal(np.asarray(first["log_std"]), np.asarray(other["log_std"]))


def test_bootstrap_truncation_option_runs():
    config = jp.PPOConfig(n_steps=256, n_envs=2, n_epochs=2, n_minibatches=4,
                          bootstrap_truncation=True)  # fmt: skip
    _, params, history = _run(0, config, steps=512)
    assert len(history) == 1 and np.all(np.isfinite(np.asarray(params["log_std"])))


def test_reference_settings_one_iteration():
    spy, _, history = _run(0, jp.PPOConfig(), steps=2048)
    assert len(history) == 1 and history[0]["steps"] == 2048
    assert spy.teacher.n_episodes_ == history[0]["n_episodes"] >= 20


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"n_steps": 0}, "n_steps"), ({"n_minibatches": 3}, "divisible"),
     ({"gamma": "0.9"}, "gamma"), ({"bootstrap_truncation": 1}, "bootstrap_truncation"),
     ({"max_grad_norm": 0.0}, "max_grad_norm")],
)
def test_config_refuses_bad_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jp.PPOConfig(**kwargs)
