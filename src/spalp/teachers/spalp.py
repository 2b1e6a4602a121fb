"""SPALP (Scheler, Niehues & Klink): ALP-GMM with self-paced squashing of the rewards.

Rewards are normalised to [0, 1] from ``reward_range`` and shifted to [-1, 0]. At every fit, if the
mean of the fit window's shifted rewards is below the bound ``r_b``, the squashing function

    f_a(x) = -a (1 - exp(x / a))       (maps [-1, 0] into [-a, 0])

is switched on with ``a`` (alpha) solving ``mean_i f_a(r_i) = r_b``, and the window's ALPs become
``|f_a(r) - f_a(r_nn)|``; otherwise the squashing is off and SPALP is exactly ALP-GMM.

Options from the paper's discussion: a ladder bound (``ladder_step`` or ``ladder_factor``, down to
``ladder_floor``) lowers r_b one rung each time the squashing switches off; the first alpha is
solved on the whole bootstrap (the initial exploration), however long it is.
"""

from __future__ import annotations

import math
from itertools import pairwise
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import brentq

from spalp.tasks import TaskSpace
from spalp.teachers._alp_params import LADDER_FLOOR_DEFAULT, check_ladder, check_reward_bound
from spalp.teachers._checks import get_bool, get_real
from spalp.teachers._gmm import Mixture
from spalp.teachers.alp_gmm import ALPGMM
from spalp.teachers.registry import register

__all__ = ["SPALP", "solve_alpha", "squash"]

#: Relative tolerance on alpha of the root finder.
ALPHA_RTOL = 1e-10


def squash(x: ArrayLike, alpha: float) -> np.ndarray:
    """The SPALP squashing function ``f_a(x) = -a (1 - exp(x / a)) = a * expm1(x / a)``.

    ``expm1`` keeps it accurate for tiny ``x / a``; ``alpha = inf`` is the identity (the limit).
    """
    x = np.asarray(x, dtype=np.float64)
    if not alpha > 0:
        raise ValueError(f"alpha must be > 0, got {alpha!r}")
    if math.isinf(alpha):
        return x.copy()
    with np.errstate(over="ignore"):  # x / alpha = -inf for a subnormal alpha: expm1 gives -1
        return alpha * np.expm1(x / alpha)


def solve_alpha(
    rewards: ArrayLike, reward_bound: float, *, rtol: float = ALPHA_RTOL
) -> float | None:
    """The alpha with ``mean(squash(rewards, alpha)) == reward_bound``; ``None`` if there is none.

    ``rewards`` are shifted rewards in [-1, 0]. The mean squashed reward decreases monotonically in
    alpha from 0 (alpha -> 0) to ``mean(rewards)`` (alpha -> inf), so a root exists exactly when
    ``mean(rewards) < reward_bound < 0``; otherwise ``None`` is returned (regularisation off).
    The root is bracketed analytically and found by Brent's method on ``log(alpha)``.
    """
    x = np.asarray(rewards, dtype=np.float64)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"rewards must be a non-empty 1-D array, got shape {x.shape}")
    if not -1.0 < reward_bound < 0.0:
        raise ValueError(f"reward_bound must be in (-1, 0), got {reward_bound!r}")
    mean = float(x.mean())
    if mean >= reward_bound:
        return None
    # f_a >= -a, so the mean squashed reward is above r_b for a < -r_b: a lower bracket.
    lo = -reward_bound / 2.0
    # exp(y) <= 1 + y + y^2/2 for y <= 0 gives mean f_a <= mean + mean(x^2) / (2a) < r_b for
    # a > mean(x^2) / (2 (r_b - mean)): twice that is an upper bracket (widened if round-off bites).
    hi = max(float(np.mean(x * x)) / (reward_bound - mean), 2.0 * lo)
    log_lo, log_hi = _log_bracket(lo, hi, reward_bound)

    def g(log_a: float) -> float:
        return float(np.mean(squash(x, _alpha_at(log_a)))) - reward_bound

    while g(log_hi) >= 0.0:
        if log_hi > 690.0:  # mean is within round-off of r_b: the weakest squashing we can express
            return math.exp(log_hi)
        log_hi += 2.0
    if g(log_lo) <= 0.0:  # cannot happen mathematically; guards round-off for r_b near 0
        return lo if lo > 0.0 else _alpha_at(log_lo)
    root = brentq(g, log_lo, log_hi, xtol=rtol, rtol=4 * np.finfo(float).eps, maxiter=500)
    return _alpha_at(root)


def _log_bracket(lo: float, hi: float, reward_bound: float) -> tuple[float, float]:
    """``(log lo, log hi)``; for bounds so close to 0 that ``-r_b / 2`` is subnormal or 0 the
    logarithms are taken of ``-r_b`` first (the ordinary path is left bit for bit as it was)."""
    if lo >= np.finfo(float).tiny:
        return math.log(lo), math.log(hi)
    log_lo = math.log(-reward_bound) - math.log(2.0)
    return log_lo, max(math.log(hi) if hi > 0.0 else -math.inf, log_lo + math.log(2.0))


def _alpha_at(log_a: float) -> float:
    """``exp(log_a)``, at least the smallest positive float (alpha must stay > 0)."""
    return max(math.exp(log_a), 5e-324)


@register("spalp", "self-paced-alp")
class SPALP(ALPGMM):
    """Self-Paced ALP teacher: ALP-GMM on squashed, normalised rewards.

    Parameters
    ----------
    task_space: the task space.
    reward_range: required ``(low, high)`` of the rewards; they are clipped (one warning, or an
        error with ``out_of_range="error"``) and mapped to [0, 1], then shifted to [-1, 0].
    reward_bound: the bound ``r_b`` in (-1, 0) (the paper used -0.1 to -0.9; default -0.4, its toy
        value); with a ladder, its first rung.
    ladder_step: the paper's ladder bound: each time the squashing switches off (a fit whose
        window mean reaches the bound in force after a fit that squashed), the bound is lowered
        by this much (in (0, 1); ``None``, default: no ladder) ...
    ladder_factor: ... or its distance to -1 is multiplied by this (in (0, 1)); one of the two.
    ladder_floor: the lowest rung, in (-1, ``reward_bound``) (-0.9, the paper's lowest r_b).
    **kwargs: every :class:`~spalp.teachers.ALPGMM` option (fit rate, bootstrap, ...). The first
        fit's alpha is solved on the rewards of the whole bootstrap, the later ones on the fit
        window's.

    Attributes
    ----------
    reward_bound_: the bound in force, which the next fit compares the mean reward with.
    alpha_: the alpha in force (``inf`` while the squashing is off).
    regularized_: whether the squashing is on.
    last_alpha_: the last alpha solved (kept while the squashing is off; ``nan`` before any).
    fits_: one :class:`~spalp.teachers.FitRecord` per fit (its log: episode, k, mean ALP,
        criterion, alpha, regularised, mean reward).
    """

    _param_names = (
        *ALPGMM._param_names, "reward_bound", "ladder_step", "ladder_factor", "ladder_floor",
    )  # fmt: skip
    _late_params: ClassVar[dict[str, Any]] = {
        **ALPGMM._late_params, "ladder_step": None, "ladder_factor": None,
        "ladder_floor": LADDER_FLOOR_DEFAULT,
    }  # fmt: skip
    _FIT_KEYS = (*ALPGMM._FIT_KEYS, "alpha", "regularized", "mean_reward")

    def __init__(
        self,
        task_space: TaskSpace,
        *,
        reward_range: tuple[float, float],
        reward_bound: float = -0.4,
        ladder_step: float | None = None,
        ladder_factor: float | None = None,
        ladder_floor: float = LADDER_FLOOR_DEFAULT,
        **kwargs: Any,
    ):
        if reward_range is None:
            raise ValueError("SPALP needs reward_range=(low, high) to normalise rewards")
        rb = check_reward_bound(reward_bound)
        self.reward_bound = rb
        self.ladder_step, self.ladder_factor, self.ladder_floor = check_ladder(
            rb, ladder_step, ladder_factor, ladder_floor
        )
        super().__init__(task_space, reward_range=reward_range, **kwargs)

    def _reset_state(self) -> None:
        super()._reset_state()
        self.alpha_ = math.inf
        self.last_alpha_ = math.nan
        self.regularized_ = False
        self._window_mean = math.nan
        self._rungs = 0  # steps down the ladder so far
        self._fit_bound = self.reward_bound  # the bound of the fit being made

    @property
    def has_ladder(self) -> bool:
        """Whether the bound is a ladder (``ladder_step`` or ``ladder_factor``)."""
        return self.ladder_step is not None or self.ladder_factor is not None

    @property
    def reward_bound_(self) -> float:
        """The bound in force: the rung the ladder has come down to (``reward_bound`` without
        a ladder), which the next fit compares the window's mean shifted reward with."""
        return self.rung(self._rungs)

    def rung(self, steps: int) -> float:
        """The bound after ``steps`` steps down the ladder, never below ``ladder_floor``:
        ``r_b - steps * ladder_step`` or ``-1 + (r_b + 1) * ladder_factor ** steps``."""
        if steps == 0 or not self.has_ladder:
            return self.reward_bound
        if self.ladder_step is not None:
            value = self.reward_bound - steps * self.ladder_step
        else:
            value = -1.0 + (self.reward_bound + 1.0) * float(self.ladder_factor) ** steps
        return max(self.ladder_floor, value)

    def _before_fit(self) -> None:
        shifted = self._alpha_rewards() - 1.0
        self._window_mean = float(shifted.mean())
        self._fit_bound = self.reward_bound_
        was_on = self.regularized_
        alpha = self._solve_alpha(shifted)
        if alpha is None:
            # Mean reward at or above the bound: plain ALP-GMM; alpha is not updated.
            self.regularized_ = False
            self.alpha_ = math.inf
            if was_on and self.has_ladder:  # the rung is reached: the next one is lower
                self._rungs += 1
        else:
            self.regularized_ = True
            self.alpha_ = self.last_alpha_ = alpha

    def _alpha_rewards(self) -> np.ndarray:
        """The rewards that set this fit's alpha: at the first fit all the bootstrap's (the
        paper's initial exploration, longer or shorter than ``fit_rate``), then the window's."""
        n = self.history_.n
        if n == self.first_fit_at:
            return self.history_.rewards[:n]
        return self.window_rewards()

    def _solve_alpha(self, shifted_rewards: np.ndarray) -> float | None:
        """Extension point: the alpha for a fit window of shifted rewards (``None``: off)."""
        return solve_alpha(shifted_rewards, self._fit_bound)

    def _alp(self, rewards: np.ndarray, nn_rewards: np.ndarray) -> np.ndarray:
        if not self.regularized_:
            return np.abs(rewards - nn_rewards)
        return np.abs(squash(rewards - 1.0, self.alpha_) - squash(nn_rewards - 1.0, self.alpha_))

    def _fit_record(self, alps: np.ndarray, mixture: Mixture | None) -> dict[str, float]:
        rec = super()._fit_record(alps, mixture)
        rec.update(
            alpha=self.alpha_, regularized=float(self.regularized_), mean_reward=self._window_mean
        )
        return rec

    def _restored_extras(self) -> list[dict[str, Any]]:
        return [
            {"alpha": f["alpha"], "regularized": f["regularized"] == 1.0, "reward_bound": bound}
            for f, bound in zip(self.fits_, self.rungs(), strict=True)
        ]

    def _record_extras(self) -> dict[str, Any]:
        return {
            "alpha": float(self.alpha_),
            "regularized": bool(self.regularized_),
            "reward_bound": float(self._fit_bound),
        }

    def metrics(self) -> dict[str, float]:
        """ALP-GMM's, plus ``alpha``, ``regularized`` and ``reward_bound`` (the bound in force)."""
        out = super().metrics()
        out.update(
            alpha=self.alpha_, regularized=float(self.regularized_), reward_bound=self.reward_bound_
        )
        return out

    def _get_scalars(self) -> dict[str, Any]:
        s = super()._get_scalars()
        s.update(
            alpha=self.alpha_,
            last_alpha=self.last_alpha_,
            regularized=self.regularized_,
            window_mean=self._window_mean,
        )
        return s

    def _set_scalars(self, s: dict[str, Any]) -> None:
        self.alpha_ = get_real(s, "alpha", where="scalar")
        self.last_alpha_ = get_real(s, "last_alpha", where="scalar")
        self.regularized_ = get_bool(s, "regularized", where="scalar")
        self._window_mean = get_real(s, "window_mean", where="scalar")
        if not self.alpha_ > 0 or self.regularized_ != math.isfinite(self.alpha_):
            raise ValueError(
                f"scalar 'alpha' is {self.alpha_!r} with 'regularized' {self.regularized_}: "
                "alpha must be finite and > 0 exactly when the squashing is on (inf when off)"
            )
        if not (math.isnan(self.last_alpha_) or 0 < self.last_alpha_ < math.inf):
            raise ValueError(f"scalar 'last_alpha' must be NaN or > 0, got {self.last_alpha_!r}")
        if not (math.isnan(self._window_mean) or -1.0 <= self._window_mean <= 0.0):
            raise ValueError(
                f"scalar 'window_mean' must be NaN or in [-1, 0], got {self._window_mean!r}"
            )
        self._rungs = self._count_rungs()
        super()._set_scalars(s)

    def _count_rungs(self) -> int:
        """Steps down the ladder made by the fits of ``fits_``: one per switch from on to off
        (so the state needs no column for the bound: the fit log determines every rung)."""
        if not self.has_ladder:
            return 0
        on = [False, *(f["regularized"] == 1.0 for f in self.fits_)]
        return sum(1 for before, now in pairwise(on) if before and not now)

    def rungs(self) -> list[float]:
        """The bound in force at each fit of ``fits_`` (what its :class:`FitRecord` holds)."""
        bounds, steps, before = [], 0, False
        for f in self.fits_:
            bounds.append(self.rung(steps))
            now = f["regularized"] == 1.0
            steps += int(self.has_ladder and before and not now)
            before = now
        return bounds

    def _check_fit_columns(self, fits: np.ndarray) -> None:
        """Also: alpha > 0 (inf when off), regularised 0/1, mean shifted reward in [-1, 0], and
        the last record agreeing with the alpha in force."""
        super()._check_fit_columns(fits)
        alpha, regularized, mean_reward = fits[:, 4], fits[:, 5], fits[:, 6]
        if not (
            (alpha > 0).all()
            and np.isin(regularized, (0.0, 1.0)).all()
            and ((regularized == 1.0) == np.isfinite(alpha)).all()
            and ((mean_reward >= -1.0) & (mean_reward <= 0.0)).all()
        ):
            raise ValueError(
                "array 'fits' has an alpha <= 0 or NaN, a 'regularized' other than 0/1 or "
                "disagreeing with alpha, or a mean reward outside [-1, 0]"
            )
        on = alpha[regularized == 1.0]
        if len(fits):
            last = (alpha[-1], bool(regularized[-1]), mean_reward[-1])
        else:
            last = (math.inf, False, math.nan)
        last_alpha = on[-1] if on.size else math.nan
        if (
            (self.alpha_, self.regularized_) != last[:2]
            or not _same(self._window_mean, last[2])
            or not _same(self.last_alpha_, last_alpha)
        ):
            raise ValueError(
                f"scalars 'alpha' {self.alpha_!r}, 'regularized' {self.regularized_}, "
                f"'last_alpha' {self.last_alpha_!r}, 'window_mean' {self._window_mean!r} "
                "disagree with the fit records"
            )


def _same(a: float, b: float) -> bool:
    """Equal, NaN equal to NaN."""
    return a == b or (math.isnan(a) and math.isnan(b))
