"""Speed and agreement of ``spalp.teachers._em.fit_gmm_candidates`` against scikit-learn.

Fits the 9 ALP-GMM candidates (k = 2..10, full covariance, max_iter 100, tol 1e-3, reg_covar
1e-6) to 250 synthetic ALP-like rows with D = 3 and D = 4 and prints:

* median wall-clock milliseconds per refit (all 9 candidates) for scikit-learn's
  ``GaussianMixture`` (BLAS limited to one thread) and for the batched EM;
* over ``--datasets`` random data sets: how often the lowest-AIC k agrees with scikit-learn's,
  the same rate between two scikit-learn runs with different seeds (the noise floor caused by
  the random k-means initialisation), and the median relative log-likelihood gap per candidate.

Run: ``OMP_NUM_THREADS=1 .venv/bin/python benchmarks/gmm_fit_speed.py [--reps 20 --datasets 50]``.
No assertions: it only prints figures.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits

from spalp.teachers._em import fit_gmm_candidates

KS = range(2, 11)
KINDS = ("uniform", "clustered", "zeros")


def alp_like_data(rng: np.random.Generator, n: int, d: int, kind: str) -> np.ndarray:
    """``(n, d + 1)`` rows of ``[task in [0, 1]^d, ALP in [0, 1]]`` resembling ALP-GMM windows.

    kind: "uniform" tasks uniform; "clustered" tasks around 2-4 centres; "zeros" uniform tasks
    with ~60 % of the ALPs exactly 0 (discrete rewards). In every kind most ALPs are near 0 and
    1-3 task regions ("blobs") carry high ALP.
    """
    if kind == "clustered":
        centres = rng.random((int(rng.integers(2, 5)), d))
        tasks = centres[rng.integers(len(centres), size=n)] + rng.normal(0.0, 0.07, (n, d))
        tasks = np.clip(tasks, 0.0, 1.0)
    elif kind in ("uniform", "zeros"):
        tasks = rng.random((n, d))
    else:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    alp = np.abs(rng.normal(0.0, 0.03, n))
    for centre in rng.random((int(rng.integers(1, 4)), d)):
        near = np.linalg.norm(tasks - centre, axis=1) < rng.uniform(0.15, 0.3)
        alp[near] = rng.uniform(0.3, 0.8) + rng.normal(0.0, 0.08, int(near.sum()))
    if kind == "zeros":
        alp[(rng.random(n) < 0.6) & (alp < 0.2)] = 0.0
    return np.column_stack([tasks, np.clip(alp, 0.0, 1.0)])


def n_parameters(k: int, dim: int) -> int:
    """Free parameters of a full-covariance mixture with k components in dim dimensions."""
    return k * dim + k * dim * (dim + 1) // 2 + k - 1


def sklearn_fits(X: np.ndarray, seed: int) -> list[float]:
    """Total log-likelihoods of scikit-learn's fits for k in KS (threads limited to 1)."""
    out = []
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        for k in KS:
            gm = GaussianMixture(
                n_components=k, covariance_type="full", n_init=1, max_iter=100, tol=1e-3,
                reg_covar=1e-6, init_params="kmeans", random_state=seed,
            ).fit(X)
            out.append(float(gm.score(X)) * len(X))
    return out


def ours(X: np.ndarray, seed: int) -> list[float]:
    """Total log-likelihoods of the batched fits for k in KS."""
    return [f.log_likelihood for f in fit_gmm_candidates(X, KS, seed=seed)]


def best_k(log_likelihoods: list[float], dim: int) -> int:
    """Lowest-AIC k."""
    aic = [-2 * ll + 2 * n_parameters(k, dim) for k, ll in zip(KS, log_likelihoods, strict=True)]
    return list(KS)[int(np.argmin(aic))]


def median_ms(fn, X: np.ndarray, reps: int) -> tuple[float, float]:
    """Median wall-clock and CPU milliseconds of ``fn(X, seed)`` over reps calls.

    One warm-up call first. CPU time is less disturbed by other processes on a busy machine.
    """
    fn(X, 0)
    wall, cpu = [], []
    for r in range(reps):
        t0, c0 = time.perf_counter(), time.process_time()
        fn(X, r)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return 1e3 * float(np.median(wall)), 1e3 * float(np.median(cpu))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=20, help="timing repetitions")
    parser.add_argument("--datasets", type=int, default=50, help="data sets for agreement")
    parser.add_argument("--n", type=int, default=250, help="rows per data set")
    args = parser.parse_args()

    print(f"n = {args.n}, k = 2..10, full covariance; median ms per refit of all 9 candidates "
          "(wall / CPU)")
    for d in (2, 3):
        X = alp_like_data(np.random.default_rng(1000 + d), args.n, d, "uniform")
        sk_wall, sk_cpu = median_ms(sklearn_fits, X, args.reps)
        our_wall, our_cpu = median_ms(ours, X, args.reps)
        print(f"D = {d + 1}: scikit-learn {sk_wall:6.1f} / {sk_cpu:6.1f} ms | batched EM "
              f"{our_wall:5.1f} / {our_cpu:5.1f} ms | speed-up x{sk_wall / our_wall:.1f}")
    if args.datasets < 1:
        return

    print(f"\nagreement of the lowest-AIC k over {args.datasets} data sets per D "
          f"(kinds cycle through {', '.join(KINDS)})")
    for d in (2, 3):
        agree = agree_sk = 0
        gaps, gaps_sk = [], []
        for i in range(args.datasets):
            rng = np.random.default_rng([d, i])
            X = alp_like_data(rng, args.n, d, KINDS[i % len(KINDS)])
            ll_sk = sklearn_fits(X, seed=i)
            ll_sk2 = sklearn_fits(X, seed=i + 10_000)
            ll_ours = ours(X, seed=i)
            agree += best_k(ll_ours, d + 1) == best_k(ll_sk, d + 1)
            agree_sk += best_k(ll_sk2, d + 1) == best_k(ll_sk, d + 1)
            gaps += [abs(a - b) / abs(b) for a, b in zip(ll_ours, ll_sk, strict=True)]
            gaps_sk += [abs(a - b) / abs(b) for a, b in zip(ll_sk2, ll_sk, strict=True)]
        g, g_sk = np.asarray(gaps), np.asarray(gaps_sk)
        print(f"D = {d + 1}: same lowest-AIC k: ours vs scikit-learn {agree}/{args.datasets}, "
              f"scikit-learn seed s vs s+10000 {agree_sk}/{args.datasets}")
        print(f"       candidate logL rel. gap to scikit-learn: ours median {np.median(g):.2%} "
              f"({np.mean(g <= 0.01):.0%} within 1 %), scikit-learn other seed median "
              f"{np.median(g_sk):.2%} ({np.mean(g_sk <= 0.01):.0%} within 1 %)")


if __name__ == "__main__":
    main()
