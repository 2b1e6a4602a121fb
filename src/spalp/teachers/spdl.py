"""SPDL (Klink et al., 2020, "Self-Paced Deep Reinforcement Learning"), as psclklnk/spdl runs it.

Tasks (contexts) come from a Gaussian ``p = N(m, L L^T)`` with a full covariance, in task units,
each draw clipped to the task-space bounds (as the reference clips). The teacher moves ``p`` from
a wide initial Gaussian towards a target ``mu = N(target_mean, diag(target_std^2))``, usually a
narrow one at a hard task, at the pace the learner can follow:

- every ``update(task, reward)`` appends ``(context, V)`` to a FIFO of at most ``max_buffer``
  episodes; ``V`` is the reward (the observed return) unless the call passes ``value=v``, the
  learner's value estimate of the episode's start, which then replaces it;
- iterations: with an int ``update_every`` one ends every ``update_every`` episodes; with
  ``update_every=None`` one ends at each :meth:`SPDL.end_iteration` call of the learner (PPO:
  after each rollout's episodes were fed). They are counted from 0, as the reference's PPO
  callback counts them: the end of iteration ``offset`` (the ``offset + 1``-th) and of every
  later one updates ``p`` from the buffer and empties it (so the first update sees every episode
  since the start, up to ``max_buffer``);
- the update solves, over the packed vector ``[m, log diag L, the strictly lower entries of L]``
  with ``scipy.optimize.minimize(method="trust-constr")``, under the trust region
  ``KL(p_old || p_new) <= max_kl`` (``P(p) = (1/N) sum_i p(c_i) / p_old(c_i) V_i`` is the
  importance-weighted performance):

  * ``variant="spdl"``: maximise ``P(p_new) - alpha KL(p_new || mu)``, where ``alpha`` is 0 for
    the first ``alpha_offset - 1`` updates, then ``min(zeta max(mean reward, 0) /
    max(KL(p_old || mu), 1e-10), 1e5)``;
  * ``variant="spdl2"`` (default): if ``P`` at the start point is at least ``perf_lb``, remember
    it and minimise ``KL(p_new || mu)`` subject to ``P(p_new) >= perf_lb`` as well; before that
    was ever the case, maximise ``P(p_new)``; after, while ``P`` is below it, do not update;

  while ``KL(p_old || mu) > kl_threshold`` the entries of ``L``'s diagonal are bounded below by
  ``std_lower_bound`` (and the start point clipped into that bound). The trust region, the
  performance constraint and the bound go to scipy with ``keep_feasible=True``, as the reference
  passes them. A result is kept if the solver reports success, or else if it satisfies the
  constraints and bounds and its objective is below the objective at ``p_old`` itself (the
  unclipped current parameters, as the reference compares); anything else (or anything
  non-finite) keeps ``p_old``.

Deviations from the reference (``docs/baselines.md`` has the list): with an int ``update_every``
the schedule counts episodes, not 2048-step batches of environment steps; ``V`` is the observed
return unless the learner passes ``value=`` (the reference's default is the critic's value, its
``--true_rewards`` the return); gradients are analytic numpy formulas (the reference: torch
autograd), the solver's iterations capped at :data:`MAX_SOLVER_ITERATIONS`; huge values are
scaled by a power of two and log importance weights capped so that every objective stays finite;
where the clipped start point lies outside the trust region scipy refuses ``keep_feasible`` with
a ``ValueError``, which stops the reference's run and here keeps ``p_old`` (``n_rejected``).

Read top to bottom: :meth:`SPDL._sample_unit`, :meth:`SPDL._update`, :meth:`SPDL.end_iteration`,
:meth:`SPDL._step`, :meth:`SPDL._solve`.
"""

from __future__ import annotations

import math
import warnings
from collections import deque
from typing import Any

import numpy as np
from scipy.optimize import Bounds, NonlinearConstraint, minimize

from spalp.schema import check_int
from spalp.tasks import TaskSpace
from spalp.teachers._alp_params import check_choices
from spalp.teachers._baseline_params import check_real
from spalp.teachers._checks import get_bool, get_float_array, get_int, get_real
from spalp.teachers._gaussian import (
    Objectives,
    kl_between,
    kl_to_diagonal,
    pack,
    row_norms,
    unpack,
)
from spalp.teachers._spdl_params import (
    STD_RANGE_LIMITS,
    check_std_scale,
    check_update_every,
    check_vector,
    or_default,
)
from spalp.teachers.base import Teacher, check_reward
from spalp.teachers.registry import register

__all__ = ["ALPHA_CAP", "MAX_SOLVER_ITERATIONS", "SPDL", "STD_RANGE_LIMITS", "VARIANTS"]

#: The two variants: SPDL2 (a performance threshold, the default) and SPDL (alpha and zeta).
VARIANTS = ("spdl2", "spdl")
#: Iterations of trust-constr per update at most (the reference: scipy's default, 1000): keeps
#: one update well under a second for up to three dimensions.
MAX_SOLVER_ITERATIONS = 200
#: trust-constr's tolerances, the reference's.
GTOL, XTOL = 1e-4, 1e-6
#: Largest alpha, and the smallest KL(p || mu) alpha divides by (the reference's).
ALPHA_CAP, KL_FLOOR = 1e5, 1e-10
#: Values beyond ``2**VALUE_EXPONENT`` in magnitude are scaled by a power of two before a solve.
VALUE_EXPONENT = 64
#: Generic defaults, as fractions of each dimension's range (the point mass's proportions).
TARGET_STD_RATIO, INIT_STD_RATIO, LOWER_STD_RATIO = 1e-3, 0.25, 0.025
_COUNTERS = ("n_updates", "n_rejected", "n_skipped")
_BUFFER_KEYS = ("buffer_contexts", "buffer_values", "buffer_rewards")


@register("spdl")
class SPDL(Teacher):
    """SPDL / SPDL2 teacher (defaults: the reference's point-mass settings where they are
    generic; see ``docs/baselines.md``).

    Parameters
    ----------
    task_space: the task space.
    target_mean, target_std: mean and (diagonal) standard deviations of the target ``mu``, task
        units, one per dimension (``None``: the centre of the space, range / 1000).
    init_mean, init_std: the initial Gaussian (diagonal; ``None``: the centre, range / 4).
    std_lower_bound: lower bound of ``L``'s diagonal while ``KL(p || mu) > kl_threshold``
        (``None``: range / 40, the point mass's 0.2 on a range of 8).
    max_kl: the trust region, ``KL(p_old || p_new) <= max_kl`` (0.05).
    zeta, alpha_offset: ``spdl`` only: scale of alpha (1.6) and the update from which it is
        non-zero (10: the updates before the 10th have alpha = 0).
    offset: the index of the first iteration that ends with an update, iterations counted from
        0 as the reference's PPO callback counts them (5: the first update ends the 6th
        iteration, episode 120 with ``update_every=20``; 0: the first). Earlier versions of
        spalp counted from 1 (the first update one iteration earlier), so SPDL results of the
        default settings moved with this change (state files written by them after their first
        update count one update more and are refused).
    update_every: episodes per iteration (20: the reference's 2048 steps of 100-step episodes),
        or ``None``: an iteration ends only when the learner calls :meth:`end_iteration`
        (episodes then only fill the buffer).
    max_buffer: episodes the FIFO holds at most (1000).
    perf_lb: ``spdl2`` only: the performance threshold, in units of ``V`` (3.5).
    kl_threshold: ``KL(p || mu)`` above which the std bound applies (8000).
    variant: ``"spdl2"`` (default) or ``"spdl"``.
    seed: seed of the context draws.

    Notes
    -----
    ``update(task, reward, value=v)`` uses ``v`` (a finite number; ``None`` means none) instead of
    ``reward`` as the episode's value. The reference's default ``V`` is its critic's value at the
    episode's first observation (context included), computed at update time for every buffered
    episode by the critic of that moment (PPO: just after the policy update on the iteration's
    rollout). spalp's learners that pass ``value=`` (the JAX PPO path) compute the critic's value
    at the episode's first observation when they feed the episode, so the values of episodes
    buffered over several iterations come from the critics of their own iterations. Without
    ``value=``, ``V`` is the reward (the reference's ``--true_rewards``). An ``update`` or
    :meth:`end_iteration` that raises leaves the teacher as it was.
    """

    _param_names = (
        "target_mean",
        "target_std",
        "init_mean",
        "init_std",
        "std_lower_bound",
        "max_kl",
        "zeta",
        "alpha_offset",
        "offset",
        "update_every",
        "max_buffer",
        "perf_lb",
        "kl_threshold",
        "variant",
    )

    def __init__(
        self,
        task_space: TaskSpace,
        *,
        target_mean: Any = None,
        target_std: Any = None,
        init_mean: Any = None,
        init_std: Any = None,
        std_lower_bound: Any = None,
        max_kl: float = 0.05,
        zeta: float = 1.6,
        alpha_offset: int = 10,
        offset: int = 5,
        update_every: int | None = 20,
        max_buffer: int = 1000,
        perf_lb: float = 3.5,
        kl_threshold: float = 8000.0,
        variant: str = "spdl2",
        seed: int | None = None,
    ):
        super().__init__(task_space, seed=seed)
        self.target_mean = check_vector("target_mean", target_mean, task_space, inside=True)
        self.target_std = check_vector("target_std", target_std, task_space)
        self.init_mean = check_vector("init_mean", init_mean, task_space, inside=True)
        self.init_std = check_vector("init_std", init_std, task_space)
        self.std_lower_bound = check_vector("std_lower_bound", std_lower_bound, task_space)
        self.max_kl = check_real("max_kl", max_kl, low=0.0, open_low=True)
        self.zeta = check_real("zeta", zeta, low=0.0)
        self.alpha_offset = check_int("alpha_offset", alpha_offset, ge=0)
        self.offset = check_int("offset", offset, ge=0)
        self.update_every = check_update_every(update_every)
        self.max_buffer = check_int("max_buffer", max_buffer)
        self.perf_lb = check_real("perf_lb", perf_lb, low=-math.inf)
        self.kl_threshold = check_real("kl_threshold", kl_threshold, low=0.0)
        check_choices(variant=(variant, VARIANTS))
        self.variant = variant
        width = task_space.high - task_space.low
        centre = task_space.low / 2 + task_space.high / 2
        self._target = (
            or_default(self.target_mean, centre, "target_mean"),
            or_default(self.target_std, width * TARGET_STD_RATIO, "target_std"),
        )
        self._init = (
            or_default(self.init_mean, centre, "init_mean"),
            or_default(self.init_std, width * INIT_STD_RATIO, "init_std"),
        )
        self._lower_std = or_default(self.std_lower_bound, width * LOWER_STD_RATIO,
                                      "std_lower_bound")  # fmt: skip
        for name, std in (("target_std", self._target[1]), ("init_std", self._init[1]),
                          ("std_lower_bound", self._lower_std)):  # fmt: skip
            check_std_scale(name, std, task_space)
        self._reset_state()

    def _reset_state(self) -> None:
        self.mean_ = self._init[0].copy()
        self.chol_ = np.diag(self._init[1])
        self.buffer_: deque[tuple[np.ndarray, float, float]] = deque(maxlen=self.max_buffer)
        for name in _COUNTERS:
            setattr(self, name + "_", 0)
        self.iterations_ = 0  # ended by end_iteration() (update_every=None only)
        self.reached_ = False
        self.alpha_ = 0.0
        self.performance_ = math.nan  # P at the start point of the last update
        self.step_kl_ = 0.0  # KL(p_old || p_new) of the last update (0: none or kept p_old)

    @property
    def covariance(self) -> np.ndarray:
        """The current covariance ``L L^T`` (task units squared)."""
        return self.chol_ @ self.chol_.T

    @property
    def n_iterations(self) -> int:
        """Iterations ended so far: ``n_episodes // update_every``, or with
        ``update_every=None`` the :meth:`end_iteration` calls."""
        if self.update_every is None:
            return self.iterations_
        return self.n_episodes_ // self.update_every

    def kl_to_target(self) -> float:
        """``KL(p || mu)`` of the current distribution."""
        with np.errstate(over="ignore"):
            return kl_to_diagonal(pack(self.mean_, self.chol_), *self._target)[0]

    # ------------------------------------------------------------------ sampling
    def _sample_unit(self) -> np.ndarray:
        space = self.task_space
        with np.errstate(over="ignore", invalid="ignore"):
            context = self.mean_ + self.chol_ @ self.rng_.standard_normal(space.dim)
        if not np.isfinite(context).all():  # only for distributions near the float limits
            context = np.where(np.isnan(context), self.mean_, context)
        return space.to_unit(np.clip(context, space.low, space.high))

    # ------------------------------------------------------------------ learning
    def _update(self, unit_task: np.ndarray, reward: float, info: dict[str, Any]) -> None:
        value = _value_of(reward, info)
        episode = (self.task_space.from_unit(unit_task), value, reward)
        every, n = self.update_every, self.n_episodes_ + 1
        if every is None or n % every or n // every - 1 < self.offset:
            self.buffer_.append(episode)
            return
        # The end of iteration n // every - 1 (from 0), at or past the offset: an update.
        self._update_from([*self.buffer_, episode][-self.max_buffer :], ends_iteration=False)

    def end_iteration(self) -> None:
        """The learner calls it after each of its iterations (PPO: after each rollout's episodes
        were fed). With ``update_every=None`` it ends an iteration: from iteration ``offset``
        on (counted from 0) it updates ``p`` from the buffer and empties it (an iteration that
        found the buffer empty makes no update). With an int ``update_every`` the episodes end
        the iterations and this is a no-op."""
        if self.update_every is not None:
            return
        if self.iterations_ < self.offset or not self.buffer_:
            self.iterations_ += 1
            return
        self._update_from(list(self.buffer_), ends_iteration=True)

    def _update_from(self, rows: list[tuple[np.ndarray, float, float]], *,
                     ends_iteration: bool) -> None:  # fmt: skip
        """Update ``p`` from ``rows`` (context, value, reward), then empty the buffer (and count
        the iteration if ``ends_iteration``); all or nothing: a raise restores the teacher."""
        contexts = np.array([row[0] for row in rows])
        values = np.array([row[1] for row in rows])
        rewards = np.array([row[2] for row in rows])
        saved = dict(self.__dict__)
        try:
            self._step(contexts, values, rewards)
            self.buffer_ = deque(maxlen=self.max_buffer)  # emptied at each update
            self.iterations_ += int(ends_iteration)
        except BaseException:
            self.__dict__.clear()
            self.__dict__.update(saved)
            raise

    def _step(self, contexts: np.ndarray, values: np.ndarray, rewards: np.ndarray) -> None:
        """One update of ``p`` from the buffer's episodes (and the one just reported)."""
        self.n_updates_ += 1
        d = self.task_space.dim
        x_old = pack(self.mean_, self.chol_)
        kl_old = kl_to_diagonal(x_old, *self._target)[0]
        shift = _exponent(values)
        terms = Objectives((self.mean_, self.chol_), self._target, contexts,
                           np.ldexp(values, -shift))  # fmt: skip
        lower = None
        if kl_old > self.kl_threshold:
            lower = np.full(len(x_old), -np.inf)
            lower[d : 2 * d] = np.log(self._lower_std)
        x0 = x_old if lower is None else np.maximum(x_old, lower)
        start = terms.performance(x0)[0]
        self.performance_ = _unscaled(start, shift)
        perf_lb = math.ldexp(self.perf_lb, -shift)
        if self.variant == "spdl":
            self.alpha_ = self._alpha(rewards, kl_old)
            mode, weight = "spdl", math.ldexp(self.alpha_, -shift)
        elif start >= perf_lb:
            self.reached_ = True
            mode, weight = "kl", 0.0
        elif not self.reached_:
            mode, weight = "performance", 0.0
        else:
            self.n_skipped_ += 1
            self.step_kl_ = 0.0
            return
        x = self._solve(terms, (x_old, x0), lower, mode, weight, perf_lb)
        if x is None:
            self.n_rejected_ += 1
            self.step_kl_ = 0.0
            return
        self.step_kl_ = max(terms.kl_step(x)[0], 0.0)  # >= 0 also after round-off
        self.mean_, self.chol_ = unpack(x, d)

    def _alpha(self, rewards: np.ndarray, kl_old: float) -> float:
        """SPDL's alpha for this update (the counter already counts it)."""
        if self.n_updates_ < self.alpha_offset:
            return 0.0
        with np.errstate(over="ignore"):
            alpha = self.zeta * max(_mean(rewards), 0.0) / max(kl_old, KL_FLOOR)
        return float(min(alpha, ALPHA_CAP))

    def _solve(
        self,
        terms: Objectives,
        points: tuple[np.ndarray, np.ndarray],
        lower: np.ndarray | None,
        mode: str,
        weight: float,
        perf_lb: float,
    ) -> np.ndarray | None:
        """The solver's result for ``mode`` from the start point ``x0`` of ``points = (x_old,
        x0)`` (``x_old``: the current parameters, ``x0`` them clipped into the bounds), or
        ``None`` when it is to be rejected."""
        x_old, x0 = points

        def objective(x: np.ndarray) -> tuple[float, np.ndarray]:
            if mode == "kl":
                return terms.kl_target(x)
            value, grad = terms.performance(x)
            if mode == "spdl" and weight > 0.0:
                kl, kl_grad = terms.kl_target(x)
                return weight * kl - value, weight * kl_grad - grad
            return -value, -grad

        # keep_feasible on all three, as the reference passes them. A start point outside the
        # trust region (only a clipped one can be) makes scipy raise ValueError: p stays.
        constraints = [_constraint(terms.kl_step, -np.inf, self.max_kl)]
        if mode == "kl":  # x0 satisfies it: that is what chose this mode
            constraints.append(_constraint(terms.performance, perf_lb, np.inf))
        bounds = None
        if lower is not None:
            bounds = Bounds(lower, np.full(len(lower), np.inf), keep_feasible=True)
        options = {"gtol": GTOL, "xtol": XTOL, "maxiter": MAX_SOLVER_ITERATIONS}
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")  # BFGS and barrier warnings on tiny problems
            try:
                result = minimize(
                    objective, x0, jac=True, method="trust-constr", bounds=bounds,
                    constraints=constraints, options=options,
                )  # fmt: skip
            except (ValueError, ArithmeticError):
                return None
            x = np.asarray(result.x, dtype=np.float64)
            if not self._usable(x):
                return None
            if result.success:
                return x
            # The reference's fallback: constraints and bounds hold, and the objective improved
            # on the current, unclipped parameters (not on the start point).
            feasible = terms.kl_step(x)[0] <= self.max_kl
            feasible &= lower is None or bool((x >= lower).all())
            feasible &= mode != "kl" or terms.performance(x)[0] >= perf_lb
            return x if feasible and objective(x)[0] < objective(x_old)[0] else None

    def _usable(self, x: np.ndarray) -> bool:
        """A finite result whose Gaussian is finite with a positive diagonal and a finite KL
        to the target and from the current distribution."""
        if not np.isfinite(x).all():
            return False
        chol = unpack(x, self.task_space.dim)[1]
        if not (np.isfinite(chol).all() and (np.diag(chol) > 0.0).all()):
            return False
        kls = (kl_to_diagonal(x, *self._target)[0], kl_between(self.mean_, self.chol_, x)[0])
        return all(math.isfinite(kl) for kl in kls)

    # ------------------------------------------------------------------ reporting
    def metrics(self) -> dict[str, float]:
        out = super().metrics()
        out.update(
            kl_to_target=self.kl_to_target(),
            alpha=float(self.alpha_),
            performance=float(self.performance_),
            step_kl=float(self.step_kl_),
            reached=float(self.reached_),
            n_updates=float(self.n_updates_),
            n_rejected=float(self.n_rejected_),
            n_skipped=float(self.n_skipped_),
            buffer_size=float(len(self.buffer_)),
        )
        stds = row_norms(self.chol_)
        for name, mean, std in zip(self.task_space.names, self.mean_, stds, strict=True):
            out[f"mean_{name}"] = float(mean)
            out[f"std_{name}"] = float(std)
        return out

    # ------------------------------------------------------------------ state
    def _get_scalars(self) -> dict[str, Any]:
        scalars: dict[str, Any] = {name: getattr(self, name + "_") for name in _COUNTERS}
        scalars.update(reached=self.reached_, alpha=self.alpha_, performance=self.performance_,
                       step_kl=self.step_kl_)  # fmt: skip
        if self.update_every is None:  # else the episodes count the iterations
            scalars["n_iterations"] = self.iterations_
        return scalars

    def _set_scalars(self, scalars: dict[str, Any]) -> None:
        for name in _COUNTERS:
            setattr(self, name + "_", get_int(scalars, name, where="scalar"))
        self.reached_ = get_bool(scalars, "reached", where="scalar")
        self.alpha_ = get_real(scalars, "alpha", where="scalar")
        self.performance_ = get_real(scalars, "performance", where="scalar")
        self.step_kl_ = get_real(scalars, "step_kl", where="scalar")
        if self.update_every is None:
            self.iterations_ = get_int(scalars, "n_iterations", where="scalar")
        elif "n_iterations" in scalars:
            raise ValueError(
                f"scalar 'n_iterations' is kept only with update_every = None; with update_every "
                f"= {self.update_every} the episodes count the iterations"
            )
        if not 0.0 <= self.alpha_ <= ALPHA_CAP or (self.variant == "spdl2" and self.alpha_):
            cap = 0.0 if self.variant == "spdl2" else ALPHA_CAP
            raise ValueError(f"scalar 'alpha' must be in [0, {cap}], got {self.alpha_!r}")
        if not (math.isfinite(self.step_kl_) and self.step_kl_ >= 0.0):
            raise ValueError(f"scalar 'step_kl' must be finite and >= 0, got {self.step_kl_!r}")
        if math.isnan(self.performance_) != (self.n_updates_ == 0):
            raise ValueError(
                f"scalar 'performance' is {self.performance_!r} after {self.n_updates_} updates "
                "(NaN exactly before the first)"
            )

    def _get_arrays(self) -> dict[str, np.ndarray]:
        d, rows = self.task_space.dim, list(self.buffer_)
        return {
            "mean": self.mean_.copy(),
            "chol": self.chol_.copy(),
            "buffer_contexts": np.array([r[0] for r in rows], dtype=np.float64).reshape(-1, d),
            "buffer_values": np.array([r[1] for r in rows], dtype=np.float64),
            "buffer_rewards": np.array([r[2] for r in rows], dtype=np.float64),
        }

    def _set_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        extra = sorted(set(arrays) - {"mean", "chol", *_BUFFER_KEYS})
        if extra:
            raise ValueError(f"unexpected arrays {extra} for a {type(self).__name__}")
        space, d = self.task_space, self.task_space.dim
        mean = get_float_array(arrays, "mean", (d,))
        chol = get_float_array(arrays, "chol", (d, d))
        if np.triu(chol, 1).any() or not (np.diag(chol) > 0.0).all():
            raise ValueError(
                "array 'chol' must be lower triangular with a positive diagonal, got "
                f"{chol.tolist()!r}"
            )
        with np.errstate(over="ignore", invalid="ignore"):
            kl = kl_to_diagonal(pack(mean, chol), *self._target)[0]
        if not math.isfinite(kl):
            raise ValueError("arrays 'mean' / 'chol' give an infinite KL to the target")
        contexts = get_float_array(arrays, "buffer_contexts", (None, d))
        values = get_float_array(arrays, "buffer_values", (len(contexts),))
        rewards = get_float_array(arrays, "buffer_rewards", (len(contexts),))
        if len(contexts) > self.max_buffer:
            raise ValueError(
                f"array 'buffer_contexts' holds {len(contexts)} episodes, more than max_buffer = "
                f"{self.max_buffer}"
            )
        if ((contexts < space.low) | (contexts > space.high)).any():
            raise ValueError("array 'buffer_contexts' has contexts outside the task bounds")
        self._reset_state()
        self.mean_, self.chol_ = mean, chol
        rows = zip(contexts, values.tolist(), rewards.tolist(), strict=True)
        self.buffer_.extend((c.copy(), v, r) for c, v, r in rows)

    def _check_state(self) -> None:
        """Counters, flag and buffer agree with the schedule after ``n_episodes`` episodes."""
        self._check_schedule()
        if self.n_rejected_ + self.n_skipped_ > self.n_updates_:
            raise ValueError("scalars 'n_rejected' + 'n_skipped' exceed 'n_updates'")
        if self.variant == "spdl" and (self.reached_ or self.n_skipped_):
            raise ValueError("scalars 'reached' / 'n_skipped' are set for variant 'spdl'")
        if self.n_skipped_ and not self.reached_:
            raise ValueError("scalar 'n_skipped' is set but 'reached' is not")
        if self.reached_ and not self.n_updates_:
            raise ValueError("scalar 'reached' is set before any update")
        if self.alpha_ and self.n_updates_ < self.alpha_offset:
            raise ValueError(
                f"scalar 'alpha' is {self.alpha_!r} before update alpha_offset = "
                f"{self.alpha_offset}"
            )

    def _check_schedule(self) -> None:
        """The update count and the buffer's length are those of the schedule (with
        ``update_every=None``: possible after ``n_iterations`` iterations)."""
        n, every = self.n_episodes_, self.update_every
        if every is None:
            top = max(0, self.iterations_ - self.offset)
            if self.n_updates_ > top:
                raise ValueError(
                    f"scalar 'n_updates' is {self.n_updates_}, {self.iterations_} iterations "
                    f"with offset {self.offset} make at most {top} updates"
                )
            # Before the first update the buffer holds every episode; an update empties it.
            full, held = min(n, self.max_buffer), len(self.buffer_)
            if held > full:
                raise ValueError(
                    f"array 'buffer_contexts' holds {held} episodes, more than {full} (the {n} "
                    f"episodes reported so far, at most max_buffer = {self.max_buffer})"
                )
            if self.n_updates_ == 0 and held != full:
                raise ValueError(
                    f"array 'buffer_contexts' holds {held} episodes, before the first update "
                    f"the buffer holds all {n} episodes (at most max_buffer = {self.max_buffer})"
                )
            return
        iterations = n // every
        updates = max(0, iterations - self.offset)  # iterations counted from 0
        since = n - iterations * every if updates else n
        if self.n_updates_ != updates:
            raise ValueError(
                f"scalar 'n_updates' is {self.n_updates_}, {n} episodes make {updates} updates"
            )
        if len(self.buffer_) != min(since, self.max_buffer):
            raise ValueError(
                f"array 'buffer_contexts' holds {len(self.buffer_)} episodes, after {n} episodes "
                f"the buffer holds {min(since, self.max_buffer)}"
            )


def _constraint(term: Any, low: float, high: float) -> NonlinearConstraint:
    """The constraint ``low <= term(x)[0] <= high`` with the term's gradient as Jacobian, kept
    feasible along the solver's iterates (``keep_feasible=True``, the reference's)."""
    return NonlinearConstraint(lambda x: term(x)[0], low, high,
                               jac=lambda x: term(x)[1][None, :], keep_feasible=True)  # fmt: skip


def _value_of(reward: float, info: dict[str, Any]) -> float:
    """The episode's value: ``info["value"]`` if given (and not ``None``), else ``reward``."""
    value = info.get("value")
    if value is None:
        return reward
    try:
        return check_reward(value)
    except ValueError as exc:
        raise ValueError(f"value must be a finite real number (or None), got {value!r}") from exc


def _exponent(values: np.ndarray) -> int:
    """The power of two dividing ``values`` so that none exceeds ``2**VALUE_EXPONENT``."""
    top = float(np.abs(values).max())
    return 0 if top <= 2.0**VALUE_EXPONENT else math.frexp(top)[1] - VALUE_EXPONENT


def _unscaled(value: float, shift: int) -> float:
    """``value * 2**shift``, saturating at the largest float."""
    top = float(np.finfo(np.float64).max)
    with np.errstate(over="ignore"):
        return float(np.clip(np.ldexp(value, shift), -top, top))


def _mean(values: np.ndarray) -> float:
    """The mean of finite ``values``, finite even where their sum would overflow."""
    shift = _exponent(values)
    return _unscaled(float(np.mean(np.ldexp(values, -shift))), shift)
