"""ALP-GMM (Portelas et al., CoRL 2019): sample where absolute learning progress is high.

Every episode's absolute learning progress (ALP) is ``|r - r_nn|``, with ``r_nn`` the reward of the
nearest earlier task. Every ``fit_rate`` episodes Gaussian mixtures with ``k_range`` components are
fitted to the rows ``[task..., ALP]`` of the last ``fit_rate`` episodes and the one with the lowest
information criterion is kept. Tasks are then uniform with probability ``random_ratio``, otherwise
drawn from one Gaussian chosen in proportion to its mean ALP.

Read top to bottom: :meth:`ALPGMM._sample_unit`, :meth:`ALPGMM._update`, :meth:`ALPGMM._fit`.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from spalp.tasks import TaskSpace
from spalp.teachers._gmm import BACKENDS, COVARIANCE_TYPES, CRITERIA, Mixture, fit_best_mixture
from spalp.teachers._history import TIE_RULES, EpisodeHistory
from spalp.teachers.base import Teacher
from spalp.teachers.registry import register

__all__ = ["ALPGMM"]

_OUT_OF_RANGE = ("clip", "error")


def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


@register("alp-gmm", "alpgmm", "alp_gmm")
class ALPGMM(Teacher):
    """ALP-GMM teacher.

    Parameters (defaults are the original implementation's; see ``docs/teachers.md``)
    ----------
    task_space: the task space.
    fit_rate: episodes between two mixture fits, and length of the fit window (250).
    bootstrap: uniform episodes before the first fit (``None``: ``fit_rate``). Fits then happen
        after episodes ``bootstrap``, ``bootstrap + fit_rate``, ...
    random_ratio: probability of a uniform task after the bootstrap (0.2).
    k_range: inclusive ``(min, max)`` numbers of Gaussians of the candidates ((2, 10): 9 models).
    criterion: ``"aic"`` (default), ``"bic"`` or ``"aicc"`` (AICc counts the ALP column).
    covariance_type: ``"full"`` (default); others need ``gmm_backend="sklearn"``.
    n_init, max_iter, tol, reg_covar: EM settings (1, 100, 1e-3, 1e-6: scikit-learn's defaults).
    gmm_backend: ``"numpy"`` (batched EM, default) or ``"sklearn"``.
    max_history: keep only the last ``max_history`` episodes for nearest-neighbour lookups
        (``None``: unbounded, as the original).
    nn_ties: which of several equidistant earlier episodes is the neighbour: ``"latest"``
        (default: the freshest comparison) or ``"earliest"``; the original left it to its k-d tree.
    normalize_tasks: work in the unit cube (default) rather than in raw task units; raw units weight
        dimensions by their ranges, as the original code did.
    reward_range: ``(low, high)`` mapped linearly onto [0, 1] with clipping before computing ALP;
        ``None`` uses rewards as given (the toy env already returns [0, 1]).
    out_of_range: with a ``reward_range``, ``"clip"`` (one warning) or ``"error"`` for rewards
        outside it.
    seed: seed of every random draw.
    """

    _param_names = (
        "fit_rate",
        "bootstrap",
        "random_ratio",
        "k_range",
        "criterion",
        "covariance_type",
        "n_init",
        "max_iter",
        "tol",
        "reg_covar",
        "gmm_backend",
        "max_history",
        "nn_ties",
        "normalize_tasks",
        "reward_range",
        "out_of_range",
    )

    def __init__(
        self,
        task_space: TaskSpace,
        *,
        fit_rate: int = 250,
        bootstrap: int | None = None,
        random_ratio: float = 0.2,
        k_range: tuple[int, int] = (2, 10),
        criterion: str = "aic",
        covariance_type: str = "full",
        n_init: int = 1,
        max_iter: int = 100,
        tol: float = 1e-3,
        reg_covar: float = 1e-6,
        gmm_backend: str = "numpy",
        max_history: int | None = None,
        nn_ties: str = "latest",
        normalize_tasks: bool = True,
        reward_range: tuple[float, float] | None = None,
        out_of_range: str = "clip",
        seed: int | None = None,
    ):
        super().__init__(task_space, seed=seed)
        self.fit_rate = _positive_int("fit_rate", fit_rate)
        self.bootstrap = None if bootstrap is None else _positive_int("bootstrap", bootstrap)
        if not 0.0 <= float(random_ratio) <= 1.0:
            raise ValueError(f"random_ratio must be in [0, 1], got {random_ratio!r}")
        self.random_ratio = float(random_ratio)
        try:
            k_lo, k_hi = (int(k) for k in k_range)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"k_range must be a pair (min, max) of integers, got {k_range!r}"
            ) from exc
        if not 1 <= k_lo <= k_hi:
            raise ValueError(f"k_range must satisfy 1 <= min <= max, got {k_range!r}")
        self.k_range = (k_lo, k_hi)
        for name, value, allowed in (
            ("criterion", criterion, CRITERIA),
            ("covariance_type", covariance_type, COVARIANCE_TYPES),
            ("gmm_backend", gmm_backend, BACKENDS),
            ("out_of_range", out_of_range, _OUT_OF_RANGE),
            ("nn_ties", nn_ties, TIE_RULES),
        ):
            if value not in allowed:
                raise ValueError(f"unknown {name} {value!r}; allowed: {', '.join(allowed)}")
        if gmm_backend == "numpy" and (covariance_type != "full" or n_init != 1):
            raise ValueError(
                "gmm_backend='numpy' fits full covariances with one EM init; use "
                "gmm_backend='sklearn' for other covariance types or n_init > 1"
            )
        self.criterion = criterion
        self.covariance_type = covariance_type
        self.gmm_backend = gmm_backend
        self.out_of_range = out_of_range
        self.nn_ties = nn_ties
        self.n_init = _positive_int("n_init", n_init)
        self.max_iter = _positive_int("max_iter", max_iter)
        if not float(tol) > 0 or not float(reg_covar) >= 0:
            raise ValueError(
                f"need tol > 0 and reg_covar >= 0, got tol={tol!r}, reg_covar={reg_covar!r}"
            )
        self.tol = float(tol)
        self.reg_covar = float(reg_covar)
        self.max_history = (
            None if max_history is None else _positive_int("max_history", max_history)
        )
        self.normalize_tasks = bool(normalize_tasks)
        if reward_range is not None:
            try:
                lo, hi = (float(v) for v in reward_range)
            except (TypeError, ValueError) as exc:
                raise ValueError(
                    f"reward_range must be a pair (low, high), got {reward_range!r}"
                ) from exc
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise ValueError(f"reward_range needs finite low < high, got {reward_range!r}")
            reward_range = (lo, hi)
        self.reward_range = reward_range
        self._warned_clip = False
        self._reset_state()

    # ------------------------------------------------------------------ state
    def _reset_state(self) -> None:
        d = self.task_space.dim
        self.history_ = EpisodeHistory(d, max_history=self.max_history, ties=self.nn_ties)
        self.gmm_: Mixture | None = None
        self.fits_: list[dict[str, float]] = []
        self.n_random_samples_ = 0
        self.n_gmm_samples_ = 0
        # Working coordinates: the unit cube, or raw task units (normalize_tasks=False).
        if self.normalize_tasks:
            self._work_low, self._work_high = np.zeros(d), np.ones(d)
        else:
            self._work_low, self._work_high = self.task_space.low, self.task_space.high
        self._sampler: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def first_fit_at(self) -> int:
        return self.fit_rate if self.bootstrap is None else self.bootstrap

    @property
    def ks(self) -> range:
        """Candidate numbers of Gaussians (inclusive range)."""
        return range(self.k_range[0], self.k_range[1] + 1)

    # ------------------------------------------------------------------ sampling
    def _sample_unit(self) -> np.ndarray:
        d = self.task_space.dim
        if self._sampler is None or self.rng_.random() < self.random_ratio:
            self.n_random_samples_ += 1
            return self.rng_.random(d)
        self.n_gmm_samples_ += 1
        cum, means, chols = self._sampler
        # Component in proportion to its mean ALP (mixture weights are not used).
        j = int(np.searchsorted(cum, self.rng_.random() * cum[-1], side="right"))
        j = min(j, len(cum) - 1)
        x = means[j] + chols[j] @ self.rng_.standard_normal(d)
        np.maximum(x, self._work_low, out=x)
        np.minimum(x, self._work_high, out=x)
        return self._work_to_unit(x)

    def _work_to_unit(self, x: np.ndarray) -> np.ndarray:
        if self.normalize_tasks:
            return x
        return self.task_space.to_unit(x)

    def _build_sampler(self) -> None:
        """Cache cumulative ALP weights and Cholesky factors of the task marginals of ``gmm_``."""
        if self.gmm_ is None:
            self._sampler = None
            return
        d = self.task_space.dim
        alp = np.maximum(self.gmm_.means[:, -1], 0.0)
        if not alp.sum() > 0:  # no progress anywhere: choose components uniformly
            alp = np.ones_like(alp)
        chols = np.stack([_safe_cholesky(c[:d, :d]) for c in self.gmm_.covariances])
        self._sampler = (np.cumsum(alp), self.gmm_.means[:, :d].copy(), chols)

    # ------------------------------------------------------------------ learning
    def _normalize_reward(self, reward: float) -> float:
        if self.reward_range is None:
            return reward
        lo, hi = self.reward_range
        if not lo <= reward <= hi:
            if self.out_of_range == "error":
                raise ValueError(f"reward {reward!r} is outside reward_range [{lo!r}, {hi!r}]")
            if not self._warned_clip:
                warnings.warn(
                    f"reward {reward!r} outside reward_range [{lo!r}, {hi!r}] was clipped "
                    "(warned once per teacher)",
                    RuntimeWarning,
                    stacklevel=4,
                )
                self._warned_clip = True
        return min(max((reward - lo) / (hi - lo), 0.0), 1.0)

    def _update(self, unit_task: np.ndarray, reward: float, info: dict[str, Any]) -> None:
        r = self._normalize_reward(reward)
        work = unit_task if self.normalize_tasks else self.task_space.from_unit(unit_task)
        self.history_.add(work, r)
        n = self.history_.n
        if n >= self.first_fit_at and (n - self.first_fit_at) % self.fit_rate == 0:
            self._fit()

    def window_alps(self) -> np.ndarray:
        """ALPs of the last ``fit_rate`` episodes, shape ``(min(n, fit_rate),)``."""
        w = slice(max(0, self.history_.n - self.fit_rate), self.history_.n)
        return self._alp(self.history_.rewards[w], self.history_.nn_rewards[w])

    def _alp(self, rewards: np.ndarray, nn_rewards: np.ndarray) -> np.ndarray:
        """Absolute learning progress of episodes from their and their neighbours' rewards."""
        return np.abs(rewards - nn_rewards)

    def _before_fit(self) -> None:
        """Hook run at each fit before the ALPs are computed (SPALP updates alpha here)."""

    def _fit(self) -> None:
        self._before_fit()
        n = self.history_.n
        w = slice(max(0, n - self.fit_rate), n)
        alps = self.window_alps()
        X = np.column_stack([self.history_.tasks[w], alps])
        fit_seed = int(self.rng_.integers(2**31 - 1))
        self.gmm_ = fit_best_mixture(
            X,
            self.ks,
            seed=fit_seed,
            criterion=self.criterion,
            backend=self.gmm_backend,
            covariance_type=self.covariance_type,
            n_init=self.n_init,
            max_iter=self.max_iter,
            tol=self.tol,
            reg_covar=self.reg_covar,
        )
        self._build_sampler()
        self.fits_.append(self._fit_record(alps))

    def _fit_record(self, alps: np.ndarray) -> dict[str, float]:
        return {
            "episode": float(self.history_.n),
            "k": float(self.gmm_.k if self.gmm_ is not None else 0),
            "mean_alp": float(alps.mean()) if alps.size else 0.0,
            "criterion": float(self.gmm_.scores[:, 1].min()) if self.gmm_ is not None else np.nan,
        }

    def metrics(self) -> dict[str, float]:
        out = super().metrics()
        n_samples = self.n_random_samples_ + self.n_gmm_samples_
        last = self.fits_[-1] if self.fits_ else {}
        out.update(
            n_fits=float(len(self.fits_)),
            k=float(last.get("k", 0.0)),
            mean_alp=float(last.get("mean_alp", 0.0)),
            random_share=self.n_random_samples_ / n_samples if n_samples else 1.0,
            mean_reward=float(self.window_rewards().mean()) if self.history_.n else 0.0,
        )
        return out

    def window_rewards(self) -> np.ndarray:
        """Rewards (as the teacher sees them) of the last ``fit_rate`` episodes."""
        return self.history_.rewards[max(0, self.history_.n - self.fit_rate) :]

    # ------------------------------------------------------------------ state
    def _get_scalars(self) -> dict[str, Any]:
        return {
            "n_random_samples": self.n_random_samples_,
            "n_gmm_samples": self.n_gmm_samples_,
            "has_gmm": self.gmm_ is not None,
            "gmm_criterion": None if self.gmm_ is None else self.gmm_.criterion,
            "gmm_log_likelihood": None if self.gmm_ is None else self.gmm_.log_likelihood,
            "warned_clip": self._warned_clip,
        }

    def _set_scalars(self, s: dict[str, Any]) -> None:
        self.n_random_samples_ = int(s["n_random_samples"])
        self.n_gmm_samples_ = int(s["n_gmm_samples"])
        self._warned_clip = bool(s.get("warned_clip", False))
        if s["has_gmm"]:
            a = self._pending_gmm_arrays
            self.gmm_ = Mixture(
                weights=a["gmm_weights"],
                means=a["gmm_means"],
                covariances=a["gmm_covariances"],
                criterion=str(s["gmm_criterion"]),
                scores=a["gmm_scores"],
                log_likelihood=float(s["gmm_log_likelihood"]),
            )
        else:
            self.gmm_ = None
        self._build_sampler()
        del self._pending_gmm_arrays

    _FIT_KEYS = ("episode", "k", "mean_alp", "criterion")

    def _get_arrays(self) -> dict[str, np.ndarray]:
        arrays = self.history_.arrays()
        keys = self._FIT_KEYS
        arrays["fits"] = np.array(
            [[f[key] for key in keys] for f in self.fits_], dtype=np.float64
        ).reshape(len(self.fits_), len(keys))
        if self.gmm_ is not None:
            arrays["gmm_weights"] = self.gmm_.weights
            arrays["gmm_means"] = self.gmm_.means
            arrays["gmm_covariances"] = self.gmm_.covariances
            arrays["gmm_scores"] = self.gmm_.scores
        return arrays

    def _set_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        self._reset_state()
        self.history_.set_arrays(arrays["tasks"], arrays["rewards"], arrays["nn_rewards"])
        keys = self._FIT_KEYS
        fits = np.asarray(arrays["fits"], dtype=np.float64)
        if fits.ndim != 2 or fits.shape[1] != len(keys):
            raise ValueError(f"fit record has shape {fits.shape}, expected (n, {len(keys)})")
        self.fits_ = [dict(zip(keys, map(float, row), strict=True)) for row in fits]
        self._pending_gmm_arrays = {
            k: np.asarray(arrays[k], dtype=np.float64)
            for k in ("gmm_weights", "gmm_means", "gmm_covariances", "gmm_scores")
            if k in arrays
        }


def _safe_cholesky(cov: np.ndarray) -> np.ndarray:
    """Cholesky factor of a covariance, with a tiny jitter if round-off made it indefinite."""
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        jitter = 1e-10 * max(float(np.trace(cov)) / len(cov), 1e-12)
        for _ in range(10):
            try:
                return np.linalg.cholesky(cov + jitter * np.eye(len(cov)))
            except np.linalg.LinAlgError:
                jitter *= 10
        vals, vecs = np.linalg.eigh(cov)
        return vecs * np.sqrt(np.maximum(vals, 0.0))
