"""ALP-GMM (Portelas et al., CoRL 2019): sample where absolute learning progress is high.

Every episode's absolute learning progress (ALP) is ``|r - r_nn|``, with ``r_nn`` the reward of the
nearest earlier task. Every ``fit_rate`` episodes Gaussian mixtures with ``k_range`` components are
fitted to the rows ``[task..., ALP]`` of the last ``fit_rate`` episodes and the one with the lowest
information criterion is kept. Tasks are then uniform with probability ``random_ratio``, otherwise
drawn from one Gaussian chosen in proportion to its mean ALP.

Read top to bottom: :meth:`ALPGMM._sample_unit`, :meth:`ALPGMM._update`, :meth:`ALPGMM._fit`.
The state hooks (what a state file holds, and its checks) are in :mod:`._alp_state`; the
per-region memory of ``memory="grid"`` in :mod:`._memory`.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any, ClassVar

import numpy as np

from spalp.schema import check_int
from spalp.tasks import TaskSpace
from spalp.teachers._alp_params import (
    ALP_SCALES,
    GRID_CELLS_DEFAULT,
    OUT_OF_RANGE,
    RAW_TASK_LIMIT,
    SmallFitWindowWarning,
    check_choices,
    check_em_tolerances,
    check_fraction,
    check_k_range,
    check_memory,
    check_numpy_backend,
    check_raw_task_bounds,
    check_reward_range,
    warn_small_window,
)
from spalp.teachers._alp_state import GMM_KEYS, ALPState
from spalp.teachers._baseline_params import check_flag
from spalp.teachers._gmm import BACKENDS, COVARIANCE_TYPES, CRITERIA, Mixture, fit_best_mixture
from spalp.teachers._history import TIE_RULES, EpisodeHistory
from spalp.teachers._memory import RegionHistory
from spalp.teachers.base import Teacher
from spalp.teachers.fits import FitRecord, TaskHistory
from spalp.teachers.registry import register

__all__ = ["ALPGMM", "RAW_TASK_LIMIT", "SmallFitWindowWarning", "scale_alps"]

#: The ALP column of a fit is scaled by a power of two when its largest value exceeds
#: ``2**ALP_FIT_EXPONENT`` (only ever without a ``reward_range``), so that the EM stays finite.
ALP_FIT_EXPONENT = 64
_GMM_KEYS = GMM_KEYS


@register("alp-gmm", "alpgmm", "alp_gmm")
class ALPGMM(ALPState, Teacher):
    """ALP-GMM teacher (defaults: the original implementation's; see ``docs/teachers.md``).

    Parameters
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
    alp_scale: the ALP column of each fit as computed (``"none"``, default), divided by its
        maximum (``"max"``) or by its standard deviation (``"std"``) before the EM, so that
        tiny ALPs (SPALP's squashed ones) are not lost below ``reg_covar``.
    memory: where an episode's nearest earlier neighbour is looked for: the whole history
        (``"global"``, default) or only the episodes of its own cell of a grid over the task
        space (``"grid"``, the paper's per-region buffers).
    grid_cells: cells per task dimension of ``memory="grid"`` (4; ``grid_cells ** d`` cells).
    region_history: with ``memory="grid"``, keep only the last ``region_history`` episodes of
        each cell for lookups (``None``: unbounded); ``max_history`` still caps the whole memory.
    seed: seed of every random draw.

    Notes
    -----
    Hostile inputs: any finite reward is accepted. ALPs too large for a float (rewards near
    +-1.8e308 without a ``reward_range``) are computed halved, and a fit window whose largest ALP
    exceeds ``2**64`` is fitted with its ALP column scaled by a power of two (the mixture's ALP
    column is then in those units; the choice of component only uses ratios). A fit that yields
    no usable mixture (no candidate with finite parameters and positive definite covariances)
    is recorded with ``k = 0`` and ``criterion = nan`` and the teacher keeps its previous mixture
    (uniform tasks before the first usable one), with a ``RuntimeWarning``. An ``update`` that
    raises leaves the teacher exactly as it was.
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
        "alp_scale",
        "memory",
        "grid_cells",
        "region_history",
    )
    publishes_fits: ClassVar[bool] = True
    _late_params: ClassVar[dict[str, Any]] = {
        "alp_scale": "none", "memory": "global", "grid_cells": GRID_CELLS_DEFAULT,
        "region_history": None,
    }  # fmt: skip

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
        alp_scale: str = "none",
        memory: str = "global",
        grid_cells: int = GRID_CELLS_DEFAULT,
        region_history: int | None = None,
        seed: int | None = None,
    ):
        super().__init__(task_space, seed=seed)
        self.fit_rate = check_int("fit_rate", fit_rate)
        self.bootstrap = None if bootstrap is None else check_int("bootstrap", bootstrap)
        self.random_ratio = check_fraction("random_ratio", random_ratio)
        self.k_range = check_k_range(k_range)
        warn_small_window(self.fit_rate, self.k_range[1], task_space.dim)
        check_choices(
            criterion=(criterion, CRITERIA), covariance_type=(covariance_type, COVARIANCE_TYPES),
            gmm_backend=(gmm_backend, BACKENDS), out_of_range=(out_of_range, OUT_OF_RANGE),
            nn_ties=(nn_ties, TIE_RULES), alp_scale=(alp_scale, ALP_SCALES),
        )  # fmt: skip
        self.n_init = check_int("n_init", n_init)
        check_numpy_backend(gmm_backend, covariance_type, self.n_init)
        self.criterion = criterion
        self.covariance_type = covariance_type
        self.gmm_backend = gmm_backend
        self.out_of_range = out_of_range
        self.nn_ties = nn_ties
        self.alp_scale = alp_scale
        self.memory = memory
        self.grid_cells, self.region_history = check_memory(memory, grid_cells, region_history)
        self.max_iter = check_int("max_iter", max_iter)
        self.tol, self.reg_covar = check_em_tolerances(tol, reg_covar)
        self.max_history = None if max_history is None else check_int("max_history", max_history)
        self.normalize_tasks = check_flag("normalize_tasks", normalize_tasks)
        if not self.normalize_tasks:
            check_raw_task_bounds(task_space)
        self.reward_range = check_reward_range(reward_range)
        self._warned_clip = False
        self._reset_state()

    # ------------------------------------------------------------------ state
    def _reset_state(self) -> None:
        d = self.task_space.dim
        self.gmm_: Mixture | None = None
        self.fits_: list[FitRecord] = []
        self.n_random_samples_ = 0
        self.n_gmm_samples_ = 0
        # Working coordinates: the unit cube, or raw task units (normalize_tasks=False).
        if self.normalize_tasks:
            self._work_low, self._work_high = np.zeros(d), np.ones(d)
        else:
            self._work_low, self._work_high = self.task_space.low, self.task_space.high
        self._sampler: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.history_ = self._new_history()

    def _new_history(self) -> EpisodeHistory:
        """An empty history: one memory, or one per grid cell (``memory="grid"``)."""
        d = self.task_space.dim
        if self.memory == "global":
            return EpisodeHistory(d, max_history=self.max_history, ties=self.nn_ties)
        return RegionHistory(
            d, low=self._work_low, high=self._work_high, cells=self.grid_cells,
            region_history=self.region_history, max_history=self.max_history, ties=self.nn_ties,
        )  # fmt: skip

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
        cum = np.cumsum(alp)
        if not np.isfinite(cum[-1]):  # mean ALPs near the float limit: only their ratios matter
            cum = np.cumsum(alp / alp.max())
        chols = np.stack([_safe_cholesky(c[:d, :d]) for c in self.gmm_.covariances])
        self._sampler = (cum, self.gmm_.means[:, :d].copy(), chols)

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
        warned = self._warned_clip
        r = self._normalize_reward(reward)
        work = unit_task if self.normalize_tasks else self.task_space.from_unit(unit_task)
        n = self.history_.n + 1
        if n < self.first_fit_at or (n - self.first_fit_at) % self.fit_rate != 0:
            try:
                self.history_.add(work, r)
            except BaseException:
                self._warned_clip = warned
                raise
            return
        # A fit episode: should anything raise, undo the whole episode.
        saved = dict(self.__dict__, _warned_clip=warned)
        rng_state, n_fits = self.rng_.bit_generator.state, len(self.fits_)
        try:
            self.history_.add(work, r)
            self._fit()
        except BaseException:
            self.history_.truncate(n - 1)
            del self.fits_[n_fits:]
            self.__dict__.clear()
            self.__dict__.update(saved)
            self.rng_.bit_generator.state = rng_state
            raise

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
        column = self._fit_column(alps, w)
        fit_seed = int(self.rng_.integers(2**31 - 1))
        mixture = None
        if column is not None:
            mixture = self._fit_mixture(np.column_stack([self.history_.tasks[w], column]), fit_seed)
        if mixture is not None:  # otherwise the previous mixture (if any) stays in force
            self.gmm_ = mixture
            self._build_sampler()
        fitted = alps if column is None else column
        self._new_fit = FitRecord.from_teacher(
            self._fit_record(alps, mixture), self._to_unit(self.history_.tasks[w]), fitted,
            self._unit_mixture(mixture), **self._record_extras(),
        )  # fmt: skip
        self.fits_.append(self._new_fit)

    def history(self) -> TaskHistory:
        """The episodes seen so far in task units (copies): see :class:`TaskHistory`.

        ``history_`` holds the same episodes in the teacher's working coordinates (the unit cube,
        or task units with ``normalize_tasks=False``) for its own use.
        """
        h = self.history_
        unit = self._to_unit(np.array(h.tasks))
        rewards, nn = np.array(h.rewards), np.array(h.nn_rewards)
        with np.errstate(over="ignore"):
            alps = np.abs(rewards - nn)
        tasks = self.task_space.low + unit * (self.task_space.high - self.task_space.low)
        return TaskHistory(tasks=tasks, unit_tasks=unit, rewards=rewards, nn_rewards=nn, alps=alps)

    def _finish_restore(self) -> None:
        """After a load: the fit records of ``fits_`` rebuilt from the fit log (restored, without
        windows), the last one with its window and mixture when that mixture is in force."""
        d, extras = self.task_space.dim, self._restored_extras()
        records = [
            FitRecord.from_log(f.log, d, **e) for f, e in zip(self.fits_, extras, strict=True)
        ]
        if records and records[-1].k > 0 and self.gmm_ is not None:
            n = records[-1].episode
            w = slice(max(0, n - self.fit_rate), n)
            with np.errstate(over="ignore", invalid="ignore"):  # as the fit saw them
                alps = self._alp(self.history_.rewards[w], self.history_.nn_rewards[w])
            column = self._fit_column(alps, w)
            records[-1] = FitRecord.from_teacher(
                records[-1].log, self._to_unit(self.history_.tasks[w]),
                alps if column is None else column, self._unit_mixture(self.gmm_), restored=True,
                **extras[-1],
            )  # fmt: skip
        self.fits_ = records

    def _restored_extras(self) -> list[dict[str, Any]]:
        """The :meth:`_record_extras` of each fit of the restored fit log."""
        return [{} for _ in self.fits_]

    def _to_unit(self, work: np.ndarray) -> np.ndarray:
        """Working coordinates ``(n, d)`` -> unit cube."""
        if self.normalize_tasks:
            return work
        low, high = self.task_space.low, self.task_space.high
        return (work - low) / (high - low)

    def _unit_mixture(self, mixture: Mixture | None) -> Mixture | None:
        """``mixture`` with its task coordinates in the unit cube (ALP column unchanged)."""
        if mixture is None or self.normalize_tasks:
            return mixture
        scale = np.append(1.0 / (self.task_space.high - self.task_space.low), 1.0)
        means = mixture.means.copy()
        means[:, :-1] = self._to_unit(means[:, :-1])
        covs = mixture.covariances * np.outer(scale, scale)
        return dataclasses.replace(mixture, means=means, covariances=covs)

    def _record_extras(self) -> dict[str, Any]:
        """Extra :class:`FitRecord` fields of this teacher (SPALP: alpha, regularized)."""
        return {}

    def _fit_column(self, alps: np.ndarray, w: slice) -> np.ndarray | None:
        """The ALP column of the fit rows (``None``: not finite): ``alps`` made finite and bounded
        (:meth:`_bounded_column`), then scaled as ``alp_scale`` says (:func:`scale_alps`)."""
        column = self._bounded_column(alps, w)
        if column is None or self.alp_scale == "none":
            return column
        return scale_alps(column, self.alp_scale)

    def _bounded_column(self, alps: np.ndarray, w: slice) -> np.ndarray | None:
        """``alps`` itself unless it overflowed or exceeds ``2**ALP_FIT_EXPONENT``; then the ALPs
        scaled by a power of two (``None``: not finite)."""
        with np.errstate(over="ignore", invalid="ignore"):
            if not np.isfinite(alps).all():
                # |r - r_nn| overflowed: |r/2 - r_nn/2| cannot (halving is exact but for
                # subnormals). SPALP's ALPs are at most 1 and never come here.
                alps = self._alp(self.history_.rewards[w] * 0.5, self.history_.nn_rewards[w] * 0.5)
                if not np.isfinite(alps).all():
                    return None
        top = float(alps.max()) if alps.size else 0.0
        if top <= 2.0**ALP_FIT_EXPONENT:
            return alps
        return np.ldexp(alps, ALP_FIT_EXPONENT - math.frexp(top)[1])

    def _fit_mixture(self, X: np.ndarray, seed: int) -> Mixture | None:
        """The best candidate mixture for the fit rows ``X``, or ``None`` (with a warning when the
        EM failed numerically) if no candidate is usable."""
        ks = range(self.k_range[0], min(self.k_range[1], len(X)) + 1)
        try:
            mixture = fit_best_mixture(
                X,
                ks,
                seed=seed,
                criterion=self.criterion,
                backend=self.gmm_backend,
                covariance_type=self.covariance_type,
                n_init=self.n_init,
                max_iter=self.max_iter,
                tol=self.tol,
                reg_covar=self.reg_covar,
            )
        except (ValueError, ArithmeticError) as exc:
            mixture, reason = None, f"{type(exc).__name__}: {exc}"
        else:
            reason = "no candidate has finite parameters and positive definite covariances"
        if mixture is None and len(ks):
            warnings.warn(
                f"a mixture fit failed ({reason}); the teacher keeps its previous mixture "
                "(uniform tasks before the first) and records the fit with k = 0",
                RuntimeWarning,
                stacklevel=2,
            )
        return mixture

    def _fit_record(self, alps: np.ndarray, mixture: Mixture | None) -> dict[str, float]:
        with np.errstate(over="ignore"):
            mean_alp = float(alps.mean()) if alps.size else 0.0
        return {
            "episode": float(self.history_.n),
            "k": float(mixture.k if mixture is not None else 0),
            "mean_alp": mean_alp,
            "criterion": float(mixture.scores[:, 1].min()) if mixture is not None else np.nan,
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
            mean_reward=self._mean_reward(),
        )
        return out

    def _mean_reward(self) -> float:
        if not self.history_.n:
            return 0.0
        with np.errstate(over="ignore"):  # rewards near the float limit: +-inf is the honest mean
            return float(self.window_rewards().mean())

    def window_rewards(self) -> np.ndarray:
        """Rewards (as the teacher sees them) of the last ``fit_rate`` episodes."""
        return self.history_.rewards[max(0, self.history_.n - self.fit_rate) :]


def scale_alps(column: np.ndarray, how: str) -> np.ndarray:
    """The finite, non-negative ALP column divided by its maximum (``how="max"``) or by its
    standard deviation (``"std"``); returned as it is for ``"none"``, when it is all 0, or (for
    ``"std"``) when it is constant.

    Positive factors only (no centring): the mixture's mean ALPs stay non-negative and their
    ratios, which choose the component to sample from, are those of the unscaled ALPs.
    """
    if how == "none":
        return column
    top = float(column.max()) if column.size else 0.0
    if not top > 0.0:
        return column
    unit = column / top  # in [0, 1]: the standard deviation below cannot overflow
    if how == "max":
        return unit
    spread = float(unit.std())
    return unit / spread if spread > 0.0 else column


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
