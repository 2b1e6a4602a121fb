"""PPO in JAX on the contextual point mass, with a spalp teacher choosing the gates.

``spalp.rl.jax_ppo.train`` is a CleanRL / PureJaxRL-style loop: a jitted ``lax.scan`` rollout
over vmapped functional envs (``spalp.envs.point_mass_jax``), a jitted minibatch update, and the
teacher on the host between rollouts (``sample_batch`` before, ``update_batch`` after). Here
ALP-GMM picks (gate position, gate width, friction) over the point mass's box; afterwards the
policy is evaluated on the 50 target contexts (a narrow gate at x = 2.5) and 50 uniform ones
with ``spalp.rl.jax_eval``. ``spalp train point-mass --algo jax-ppo`` runs the same core with
checkpoints, evaluations and a run directory.

    python examples/jax_point_mass.py            # 204 800 steps (100 PPO iterations)
    python examples/jax_point_mass.py --smoke    # 4 096 steps, seconds (needs the jax extra)
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from spalp.envs import point_mass_jax as pmj
from spalp.rl import jax_eval, jax_ppo
from spalp.rl.profiles import POINT_MASS_TASK_SPACE
from spalp.rl.test_sets import load_test_set
from spalp.teachers import make


def main(steps: int, seed: int) -> None:
    teacher = make(
        "alp-gmm",
        POINT_MASS_TASK_SPACE,
        reward_range=(0.0, 20.0),
        random_ratio=0.3,
        fit_rate=100,
        max_history=500,
        seed=seed,
    )  # the profile's ALP-GMM settings
    start = time.perf_counter()
    params, history = jax_ppo.train(teacher, total_steps=steps, seed=seed)  # PPOConfig defaults
    shown = sorted(set(range(0, len(history), max(1, len(history) // 5))) | {len(history) - 1})
    for record in (history[i] for i in shown):
        print(
            f"step {record['steps']:>7}: {record['n_episodes']:>3} episodes, mean discounted "
            f"return {record['mean_return']:.2f}, success {100 * record['success_rate']:.0f}%"
        )
    sets = {name: load_test_set(f"point_mass_{name}_test_set.json")[0]
            for name in ("target", "uniform")}  # fmt: skip
    batched = jax.tree_util.tree_map(lambda x: x[None], params)  # a batch of one run
    results = jax_eval.evaluate_batch(batched, sets, seed=0, env_params=pmj.EnvParams(),
                                      gamma=0.95)  # fmt: skip
    for name, (returns, successes) in results.items():
        print(
            f"{name} test set: success {100 * np.mean(successes[0]):.0f}%, mean discounted "
            f"return {np.mean(returns[0]):.2f}"
        )
    print(f"teacher: {teacher.n_episodes_} episodes; {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="4 096 steps: checks that it runs")
    parser.add_argument("--steps", type=int, default=204_800)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    main(4096 if args.smoke else args.steps, args.seed)
