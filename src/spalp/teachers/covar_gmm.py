"""Covar-GMM (Moulin-Frier et al., 2014), as the ALP-GMM paper's baseline code runs it.

Every episode gives a row ``[task..., time, reward]`` where ``time = (k mod F) / F`` is the
episode's position in its block of ``F = fit_rate`` episodes. After each block (once
``bootstrap`` episodes are done) full-covariance Gaussian mixtures with ``k_range`` components are
fitted to the block's ``F`` rows and the one with the lowest AIC is kept. A component's learning
progress is its covariance between time and reward: positive where rewards rose during the block.
Tasks are then uniform with probability ``random_task_ratio``, otherwise drawn from the task
marginal of one component chosen in proportion to its progress (``max(0, LP)``, or ``|LP|``
with ``absolute_lp``), clipped to the bounds. Deviations from the original are listed in
``docs/baselines.md``.

Read top to bottom: :meth:`CovarGMM._sample_unit`, :meth:`CovarGMM._update`,
:meth:`CovarGMM._fit`.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from spalp.schema import check_int
from spalp.tasks import TaskSpace
from spalp.teachers._alp_params import (
    check_choices,
    check_k_range,
    check_numpy_backend,
    check_raw_task_bounds,
    check_reward_range,
)
from spalp.teachers._baseline_params import check_flag, check_real, scale_reward
from spalp.teachers._checks import (
    check_selected_score,
    get_bool,
    get_float_array,
    get_int,
    get_real,
    mixture_problem,
)
from spalp.teachers._gmm import BACKENDS, Mixture, criterion_value, fit_best_mixture
from spalp.teachers.base import Teacher
from spalp.teachers.fits import FitLogRow
from spalp.teachers.registry import register

__all__ = ["REWARD_FIT_EXPONENT", "CovarGMM"]

#: The reward column of a fit is scaled by a power of two when its largest magnitude exceeds
#: ``2**REWARD_FIT_EXPONENT`` (only ever without a ``reward_range``), so that the EM stays finite.
REWARD_FIT_EXPONENT = 64
_GMM_KEYS = ("gmm_weights", "gmm_means", "gmm_covariances", "gmm_scores")
_FIT_KEYS = ("episode", "k", "criterion", "max_lp")


@register("covar-gmm", "covargmm", "covar_gmm")
class CovarGMM(Teacher):
    """Covar-GMM teacher (defaults: the original teachDeepRL implementation's).

    Parameters
    ----------
    task_space: the task space.
    fit_rate: ``F``, episodes per block: the mixtures are fitted to each block's rows (250).
    bootstrap: uniform episodes before the first fit (``None``: ``F``); fits happen after the
        episodes ``n`` that are multiples of ``F`` with ``n >= bootstrap``.
    random_task_ratio: probability of a uniform task once a mixture exists (0.2).
    k_range: inclusive ``(min, max)`` numbers of components of the candidates ((2, 10)).
    absolute_lp: rank components by ``|LP|`` instead of ``max(0, LP)`` (False).
    n_init, max_iter, tol, reg_covar: EM settings (1, 100, 1e-3, 1e-6: scikit-learn's defaults,
        which the original used).
    gmm_backend: ``"numpy"`` (batched EM, default) or ``"sklearn"`` (the original's library).
    normalize_tasks: fit in the unit cube (default) rather than in raw task units (the original).
    reward_range: ``(low, high)`` mapped linearly onto [0, 1] and clipped before use (the
        original controller mapped returns from [-150, 350]); ``None``: rewards as given.
    seed: seed of every random draw (uniform tasks, components, Gaussian draws, EM inits).

    Notes
    -----
    Any finite reward is accepted: a block whose rewards exceed ``2**64`` in magnitude is fitted
    with its reward column scaled by a power of two (only ratios of progress are used). A fit
    with no usable candidate keeps the previous mixture (uniform tasks before the first), with a
    ``RuntimeWarning``, and is logged with ``k = 0``. An ``update`` that raises leaves the teacher
    exactly as it was.
    """

    _param_names = (
        "fit_rate",
        "bootstrap",
        "random_task_ratio",
        "k_range",
        "absolute_lp",
        "n_init",
        "max_iter",
        "tol",
        "reg_covar",
        "gmm_backend",
        "normalize_tasks",
        "reward_range",
    )

    def __init__(
        self,
        task_space: TaskSpace,
        *,
        fit_rate: int = 250,
        bootstrap: int | None = None,
        random_task_ratio: float = 0.2,
        k_range: tuple[int, int] = (2, 10),
        absolute_lp: bool = False,
        n_init: int = 1,
        max_iter: int = 100,
        tol: float = 1e-3,
        reg_covar: float = 1e-6,
        gmm_backend: str = "numpy",
        normalize_tasks: bool = True,
        reward_range: tuple[float, float] | None = None,
        seed: int | None = None,
    ):
        super().__init__(task_space, seed=seed)
        self.fit_rate = check_int("fit_rate", fit_rate)
        self.bootstrap = None if bootstrap is None else check_int("bootstrap", bootstrap, ge=0)
        self.random_task_ratio = check_real(
            "random_task_ratio", random_task_ratio, low=0.0, high=1.0
        )
        self.k_range = check_k_range(k_range)
        if self.k_range[0] > self.fit_rate:
            raise ValueError(
                f"k_range {k_range!r} starts above fit_rate = {self.fit_rate}: a fit sees "
                f"fit_rate rows, so no candidate could ever be fitted; allowed: "
                f"k_range[0] <= fit_rate"
            )
        self.absolute_lp = check_flag("absolute_lp", absolute_lp)
        check_choices(gmm_backend=(gmm_backend, BACKENDS))
        self.n_init = check_int("n_init", n_init)
        check_numpy_backend(gmm_backend, "full", self.n_init)
        self.gmm_backend = gmm_backend
        self.max_iter = check_int("max_iter", max_iter)
        self.tol = check_real("tol", tol, low=0.0, open_low=True)
        self.reg_covar = check_real("reg_covar", reg_covar, low=0.0)
        self.normalize_tasks = check_flag("normalize_tasks", normalize_tasks)
        if not self.normalize_tasks:
            check_raw_task_bounds(task_space)
        self.reward_range = check_reward_range(reward_range)
        self._reset_state()

    def _reset_state(self) -> None:
        d = self.task_space.dim
        self.block_tasks_ = np.empty((self.fit_rate, d))
        self.block_rewards_ = np.empty(self.fit_rate)
        self.block_n_ = 0
        self.gmm_: Mixture | None = None
        self.fits_: list[FitLogRow] = []
        self.n_random_samples_ = 0
        self.n_gmm_samples_ = 0
        if self.normalize_tasks:
            self._work_low, self._work_high = np.zeros(d), np.ones(d)
        else:
            self._work_low, self._work_high = self.task_space.low, self.task_space.high
        self._sampler: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def first_fit_at(self) -> int:
        """The episode after which the first mixture is fitted."""
        boot = self.fit_rate if self.bootstrap is None else self.bootstrap
        return self.fit_rate * max(1, math.ceil(boot / self.fit_rate))

    @property
    def ks(self) -> range:
        """Candidate numbers of components (inclusive range)."""
        return range(self.k_range[0], self.k_range[1] + 1)

    # ------------------------------------------------------------------ sampling
    def _sample_unit(self) -> np.ndarray:
        d = self.task_space.dim
        if self._sampler is None or self.rng_.random() < self.random_task_ratio:
            self.n_random_samples_ += 1
            return self.rng_.random(d)
        self.n_gmm_samples_ += 1
        cum, means, chols = self._sampler
        j = int(np.searchsorted(cum, self.rng_.random() * cum[-1], side="right"))
        j = min(j, len(cum) - 1)
        while j > 0 and cum[j] == cum[j - 1]:  # rounded onto a component of no progress
            j -= 1
        x = means[j] + chols[j] @ self.rng_.standard_normal(d)
        np.maximum(x, self._work_low, out=x)
        np.minimum(x, self._work_high, out=x)
        return x if self.normalize_tasks else self.task_space.to_unit(x)

    def progress(self) -> np.ndarray:
        """float64 ``(k,)``: each component's learning progress, the (time, reward) entry of its
        covariance (empty before the first mixture)."""
        if self.gmm_ is None:
            return np.zeros(0)
        d = self.task_space.dim
        return self.gmm_.covariances[:, d, d + 1].copy()

    def _build_sampler(self) -> None:
        """Cache the cumulative component weights (progress) and the task marginals."""
        if self.gmm_ is None:
            self._sampler = None
            return
        d = self.task_space.dim
        lp = self.progress()
        lp = np.abs(lp) if self.absolute_lp else np.maximum(lp, 0.0)
        if not lp.sum() > 0:  # no progress anywhere: components uniformly
            lp = np.ones_like(lp)
        cum = np.cumsum(lp / lp.max())
        chols = np.stack([_cholesky(c[:d, :d]) for c in self.gmm_.covariances])
        self._sampler = (cum, self.gmm_.means[:, :d].copy(), chols)

    # ------------------------------------------------------------------ learning
    def _update(self, unit_task: np.ndarray, reward: float, info: dict[str, Any]) -> None:
        work = unit_task if self.normalize_tasks else self.task_space.from_unit(unit_task)
        self.block_tasks_[self.block_n_] = work
        self.block_rewards_[self.block_n_] = scale_reward(reward, self.reward_range)
        if self.block_n_ + 1 < self.fit_rate:
            self.block_n_ += 1
            return
        n = self.n_episodes_ + 1
        if n < self.first_fit_at:  # a block of the bootstrap: no fit
            self.block_n_ = 0
            return
        saved, fits = dict(self.__dict__), list(self.fits_)
        rng_state = self.rng_.bit_generator.state
        try:
            self._fit(n)
            self.block_n_ = 0
        except BaseException:
            self.__dict__.clear()
            self.__dict__.update(saved, fits_=fits)
            self.rng_.bit_generator.state = rng_state
            raise

    def _fit(self, episode: int) -> None:
        """Fit the candidates to the block's rows ``[task, time, reward]``; keep the best."""
        times = np.arange(self.fit_rate) / self.fit_rate
        X = np.column_stack([self.block_tasks_, times, _fit_column(self.block_rewards_)])
        seed = int(self.rng_.integers(2**31 - 1))
        try:
            mixture = fit_best_mixture(
                X, self.ks, seed=seed, criterion="aic", backend=self.gmm_backend,
                covariance_type="full", n_init=self.n_init, max_iter=self.max_iter, tol=self.tol,
                reg_covar=self.reg_covar,
            )  # fmt: skip
            reason = "no candidate has finite parameters and positive definite covariances"
        except (ValueError, ArithmeticError) as exc:
            mixture, reason = None, f"{type(exc).__name__}: {exc}"
        if mixture is None:
            warnings.warn(
                f"a mixture fit failed ({reason}); the teacher keeps its previous mixture "
                "(uniform tasks before the first) and logs the fit with k = 0",
                RuntimeWarning,
                stacklevel=4,
            )
        else:
            self.gmm_ = mixture
            self._build_sampler()
        self.fits_.append(
            FitLogRow(
                episode=float(episode),
                k=float(0 if mixture is None else mixture.k),
                criterion=math.nan if mixture is None else float(mixture.scores[:, 1].min()),
                max_lp=0.0 if mixture is None else float(max(self.progress().max(), 0.0)),
            )
        )

    def metrics(self) -> dict[str, float]:
        out = super().metrics()
        n_samples = self.n_random_samples_ + self.n_gmm_samples_
        last = self.fits_[-1] if self.fits_ else {}
        out.update(
            n_fits=float(len(self.fits_)),
            k=float(last.get("k", 0.0)),
            max_lp=float(last.get("max_lp", 0.0)),
            random_share=self.n_random_samples_ / n_samples if n_samples else 1.0,
        )
        return out

    # ------------------------------------------------------------------ state
    def _get_scalars(self) -> dict[str, Any]:
        return {
            "n_random_samples": self.n_random_samples_,
            "n_gmm_samples": self.n_gmm_samples_,
            "has_gmm": self.gmm_ is not None,
            "gmm_log_likelihood": None if self.gmm_ is None else self.gmm_.log_likelihood,
        }

    def _set_scalars(self, s: dict[str, Any]) -> None:
        self.n_random_samples_ = get_int(s, "n_random_samples", where="scalar")
        self.n_gmm_samples_ = get_int(s, "n_gmm_samples", where="scalar")
        has_gmm = get_bool(s, "has_gmm", where="scalar")
        pending = self._pending_gmm_arrays
        del self._pending_gmm_arrays
        if has_gmm != bool(pending) or (pending and len(pending) != len(_GMM_KEYS)):
            raise ValueError(
                f"scalar 'has_gmm' is {has_gmm} but the state holds the mixture arrays "
                f"{sorted(pending)} (expected {'all' if has_gmm else 'none'} of {list(_GMM_KEYS)})"
            )
        if has_gmm:
            self.gmm_ = self._restore_mixture(get_real(s, "gmm_log_likelihood", where="scalar"),
                                              pending)  # fmt: skip
        self._build_sampler()

    def _restore_mixture(self, log_likelihood: float, arrays: dict[str, np.ndarray]) -> Mixture:
        """The saved mixture, checked to be one this teacher could have fitted."""
        d = self.task_space.dim
        weights = get_float_array(arrays, "gmm_weights", (None,))
        k = len(weights)
        means = get_float_array(arrays, "gmm_means", (k, d + 2))
        covariances = get_float_array(arrays, "gmm_covariances", (k, d + 2, d + 2))
        scores = get_float_array(arrays, "gmm_scores", (None, 2), finite=False)
        problem = mixture_problem(weights, means, covariances, log_likelihood, d + 2)
        if problem is not None:
            raise ValueError(f"the saved mixture (arrays 'gmm_*') is unusable: {problem}")
        if k not in self.ks or k > self.fit_rate:
            raise ValueError(f"array 'gmm_weights' has k = {k} components, outside k_range")
        reach = float(max(np.abs(self._work_low).max(), np.abs(self._work_high).max()))
        variances = np.diagonal(covariances, axis1=1, axis2=2)[:, :d]
        if np.abs(means[:, :d]).max() > 2.0 * reach or variances.max() > 16.0 * reach**2 + 1.0:
            raise ValueError(
                "arrays 'gmm_means' / 'gmm_covariances' have task means or variances beyond "
                "what the task box allows"
            )
        ks, values = scores[:, 0], scores[:, 1]
        if not len(scores) or not all(float(c).is_integer() and int(c) in self.ks for c in ks):
            raise ValueError(f"array 'gmm_scores' names candidates {ks.tolist()} outside k_range")
        if len(set(ks.tolist())) != len(ks) or np.isnan(values).any():
            raise ValueError("array 'gmm_scores' repeats a candidate or has a NaN criterion")
        if ks[int(np.argmin(values))] != k:
            raise ValueError(f"array 'gmm_scores' does not select the saved mixture's k = {k}")
        return Mixture(weights, means, covariances, "aic", scores, log_likelihood)

    def _get_arrays(self) -> dict[str, np.ndarray]:
        arrays = {
            "block_tasks": self.block_tasks_[: self.block_n_].copy(),
            "block_rewards": self.block_rewards_[: self.block_n_].copy(),
            "fits": np.array(
                [[f[key] for key in _FIT_KEYS] for f in self.fits_], dtype=np.float64
            ).reshape(len(self.fits_), len(_FIT_KEYS)),
        }
        if self.gmm_ is not None:
            arrays.update(
                gmm_weights=self.gmm_.weights, gmm_means=self.gmm_.means,
                gmm_covariances=self.gmm_.covariances, gmm_scores=self.gmm_.scores,
            )  # fmt: skip
        return arrays

    def _set_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        self._reset_state()
        extra = sorted(set(arrays) - {"block_tasks", "block_rewards", "fits", *_GMM_KEYS})
        if extra:
            raise ValueError(f"unexpected arrays {extra} for a {type(self).__name__}")
        tasks = get_float_array(arrays, "block_tasks", (None, self.task_space.dim))
        rewards = get_float_array(arrays, "block_rewards", (len(tasks),))
        if len(tasks) >= self.fit_rate:
            raise ValueError(
                f"array 'block_tasks' holds {len(tasks)} episodes, a block has fewer than "
                f"fit_rate = {self.fit_rate}"
            )
        if ((tasks < self._work_low) | (tasks > self._work_high)).any():
            box = "unit cube" if self.normalize_tasks else "task bounds"
            raise ValueError(f"array 'block_tasks' has tasks outside the {box}")
        if self.reward_range is not None and ((rewards < 0.0) | (rewards > 1.0)).any():
            raise ValueError(
                "array 'block_rewards' must hold rewards in [0, 1] (the teacher has a reward_range)"
            )
        self.block_tasks_[: len(tasks)] = tasks
        self.block_rewards_[: len(tasks)] = rewards
        self.block_n_ = len(tasks)
        fits = get_float_array(arrays, "fits", (None, len(_FIT_KEYS)), finite=False)
        self.fits_ = [FitLogRow(zip(_FIT_KEYS, map(float, row), strict=True)) for row in fits]
        self._pending_gmm_arrays = {k: arrays[k] for k in _GMM_KEYS if k in arrays}

    def _check_state(self) -> None:
        n, rate = self.n_episodes_, self.fit_rate
        if self.block_n_ != n % rate:
            raise ValueError(
                f"array 'block_tasks' holds {self.block_n_} episodes, after {n} episodes the "
                f"block holds n_episodes mod fit_rate = {n % rate}"
            )
        if self.n_gmm_samples_ and self.gmm_ is None:
            raise ValueError(f"scalar 'n_gmm_samples' is {self.n_gmm_samples_}, no mixture")
        first = self.first_fit_at
        expected = list(range(first, n + 1, rate))
        fits = np.array([[f[key] for key in _FIT_KEYS] for f in self.fits_]).reshape(-1, 4)
        if fits[:, 0].tolist() != expected:
            raise ValueError(
                f"array 'fits' has {len(fits)} records, {n} episodes make {len(expected)} fits "
                f"at episodes {expected[:5]}..."
            )
        ks, criterion, max_lp = fits[:, 1], fits[:, 2], fits[:, 3]
        in_range = (ks >= self.k_range[0]) & (ks <= min(self.k_range[1], rate))
        if not (((ks == 0) | in_range) & (np.isnan(criterion) == (ks == 0))).all():
            raise ValueError("array 'fits' has numbers of components out of range or a NaN "
                             "criterion where k > 0")  # fmt: skip
        if not (max_lp >= 0).all():
            raise ValueError("array 'fits' has a negative or NaN max_lp")
        made = np.flatnonzero(ks > 0)
        if (self.gmm_ is None) != (made.size == 0) or (
            self.gmm_ is not None
            and (fits[made[-1], 1] != self.gmm_.k
                 or fits[made[-1], 2] != float(self.gmm_.scores[:, 1].min()))
        ):  # fmt: skip
            raise ValueError("array 'fits': the last fit with a mixture is not the saved mixture")
        if self.gmm_ is not None:
            gmm, d = self.gmm_, self.task_space.dim
            expected = criterion_value("aic", gmm.log_likelihood, rate, gmm.k, d + 2)
            check_selected_score(gmm.scores, gmm.k, expected, rate)


def _fit_column(rewards: np.ndarray) -> np.ndarray:
    """The reward column of a fit: ``rewards``, scaled by a power of two if their magnitude
    exceeds ``2**REWARD_FIT_EXPONENT``."""
    top = float(np.abs(rewards).max())
    if top <= 2.0**REWARD_FIT_EXPONENT:
        return rewards
    return np.ldexp(rewards, REWARD_FIT_EXPONENT - math.frexp(top)[1])


def _cholesky(cov: np.ndarray) -> np.ndarray:
    """A factor ``L`` with ``L L^T = cov`` (Cholesky; from the eigendecomposition where round-off
    made the task marginal of a positive definite covariance fail it)."""
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        values, vectors = np.linalg.eigh(cov)
        return vectors * np.sqrt(np.maximum(values, 0.0))
