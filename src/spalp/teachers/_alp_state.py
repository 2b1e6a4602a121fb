"""State of the ALP-GMM family: what goes into a state file and the checks on the way back.

:class:`ALPState` is a mixin of :class:`~spalp.teachers.alp_gmm.ALPGMM` (and so of SPALP): the
scalars, the arrays (history, fit log, mixture) and every cross-check of a restored state, each
raising ``ValueError`` naming the field (the base class turns it into ``TeacherStateError``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from spalp.teachers._checks import (
    check_selected_score,
    get_bool,
    get_float_array,
    get_int,
    get_real,
    mixture_problem,
)
from spalp.teachers._gmm import Mixture, criterion_value
from spalp.teachers._history import MIN_NEIGHBOURS
from spalp.teachers.fits import FitRecord

if TYPE_CHECKING:
    from spalp.tasks import TaskSpace
    from spalp.teachers._history import EpisodeHistory

__all__ = ["GMM_KEYS", "ALPState"]

#: The state arrays of the mixture in force.
GMM_KEYS = ("gmm_weights", "gmm_means", "gmm_covariances", "gmm_scores")


class ALPState:
    """State hooks of :class:`~spalp.teachers.Teacher` for the ALP-GMM teachers."""

    if TYPE_CHECKING:  # set by ALPGMM
        task_space: TaskSpace
        history_: EpisodeHistory
        gmm_: Mixture | None
        fits_: list[FitRecord]
        n_random_samples_: int
        n_gmm_samples_: int
        n_episodes_: int
        criterion: str
        covariance_type: str
        fit_rate: int
        k_range: tuple[int, int]
        reg_covar: float
        normalize_tasks: bool
        reward_range: tuple[float, float] | None
        out_of_range: str
        first_fit_at: int
        ks: range
        _warned_clip: bool
        _work_low: np.ndarray
        _work_high: np.ndarray

        def _reset_state(self) -> None: ...
        def _build_sampler(self) -> None: ...
        def _finish_restore(self) -> None: ...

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
        self.n_random_samples_ = get_int(s, "n_random_samples", where="scalar")
        self.n_gmm_samples_ = get_int(s, "n_gmm_samples", where="scalar")
        self._warned_clip = get_bool(s, "warned_clip", where="scalar", default=False)
        if self._warned_clip and (self.reward_range is None or self.out_of_range != "clip"):
            raise ValueError(
                "scalar 'warned_clip' is true, but this teacher never clips a reward (it has "
                f"reward_range={self.reward_range!r}, out_of_range={self.out_of_range!r})"
            )
        has_gmm = get_bool(s, "has_gmm", where="scalar")
        pending = self._pending_gmm_arrays
        del self._pending_gmm_arrays
        if has_gmm != bool(pending) or (pending and len(pending) != len(GMM_KEYS)):
            raise ValueError(
                f"scalar 'has_gmm' is {has_gmm} but the state holds the mixture arrays "
                f"{sorted(pending)} (expected {'all of ' if has_gmm else 'none of '}"
                f"{list(GMM_KEYS)})"
            )
        self.gmm_ = self._restore_mixture(s, pending) if has_gmm else None
        self._build_sampler()

    def _restore_mixture(self, s: dict[str, Any], arrays: dict[str, np.ndarray]) -> Mixture:
        """The saved mixture, checked to be one this teacher could have fitted."""
        dim = self.task_space.dim + 1
        weights = get_float_array(arrays, "gmm_weights", (None,))
        k = len(weights)
        means = get_float_array(arrays, "gmm_means", (k, dim))
        covariances = get_float_array(arrays, "gmm_covariances", (k, dim, dim))
        scores = get_float_array(arrays, "gmm_scores", (None, 2), finite=False)
        if s.get("gmm_criterion") != self.criterion:
            raise ValueError(
                f"scalar 'gmm_criterion' is {s.get('gmm_criterion')!r}, this teacher selects "
                f"mixtures by {self.criterion!r}"
            )
        log_likelihood = get_real(s, "gmm_log_likelihood", where="scalar")
        problem = mixture_problem(weights, means, covariances, log_likelihood, dim)
        if problem is not None:
            raise ValueError(f"the saved mixture (arrays 'gmm_*') is unusable: {problem}")
        if k not in self.ks:
            raise ValueError(f"array 'gmm_weights' has k = {k} components, outside k_range")
        self._check_mixture_tasks(means, covariances)
        self._check_scores(scores, k)
        return Mixture(
            weights=weights,
            means=means,
            covariances=covariances,
            criterion=self.criterion,
            scores=scores,
            log_likelihood=log_likelihood,
        )

    def _check_mixture_tasks(self, means: np.ndarray, covariances: np.ndarray) -> None:
        """Fitted task means and variances are bounded by the working box (whatever the EM did);
        a saved mixture beyond that is damage (and could overflow the sampler)."""
        d = self.task_space.dim
        reach = float(max(np.abs(self._work_low).max(), np.abs(self._work_high).max()))
        if np.abs(means[:, :d]).max() > 2.0 * reach:
            raise ValueError(f"array 'gmm_means' has task means beyond +-{2.0 * reach!r}")
        variances = np.diagonal(covariances, axis1=1, axis2=2)[:, :d]
        if variances.max() > 16.0 * reach * reach + self.reg_covar:
            raise ValueError(
                "array 'gmm_covariances' has task variances larger than the task box allows"
            )

    def _check_scores(self, scores: np.ndarray, k: int) -> None:
        """``(k, criterion)`` rows of distinct candidates, the lowest criterion being ``k``'s."""
        ks, values = scores[:, 0], scores[:, 1]
        if not len(scores):
            raise ValueError("array 'gmm_scores' is empty")
        if not all(float(c).is_integer() and int(c) in self.ks for c in ks):
            raise ValueError(f"array 'gmm_scores' names candidates {ks.tolist()} outside k_range")
        if len(set(ks.tolist())) != len(ks) or np.isnan(values).any():
            raise ValueError("array 'gmm_scores' repeats a candidate or has a NaN criterion")
        if ks[int(np.argmin(values))] != k:
            raise ValueError(
                f"array 'gmm_scores' selects k = {ks[int(np.argmin(values))]:g}, the saved "
                f"mixture has k = {k}"
            )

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
        extra = sorted(set(arrays) - {"tasks", "rewards", "nn_rewards", "fits", *GMM_KEYS})
        if extra:
            raise ValueError(f"unexpected arrays {extra} for a {type(self).__name__}")
        tasks = get_float_array(arrays, "tasks", (None, self.task_space.dim))
        rewards = get_float_array(arrays, "rewards", (None,))
        nn_rewards = get_float_array(arrays, "nn_rewards", (None,))
        self.history_.set_arrays(tasks, rewards, nn_rewards)
        self._check_history(tasks, rewards, nn_rewards)
        keys = self._FIT_KEYS
        fits = get_float_array(arrays, "fits", (None, len(keys)), finite=False)
        dim = self.task_space.dim
        self.fits_ = [
            FitRecord.from_log(dict(zip(keys, map(float, row), strict=True)), dim) for row in fits
        ]
        self._pending_gmm_arrays = {k: arrays[k] for k in GMM_KEYS if k in arrays}

    def _check_history(self, tasks: np.ndarray, rewards: np.ndarray, nn: np.ndarray) -> None:
        """Tasks inside the working box, rewards in [0, 1] with a reward range, and neighbour
        rewards that are rewards of the history (own reward for the first episodes)."""
        outside = (tasks < self._work_low) | (tasks > self._work_high)
        if outside.any():
            i, j = (int(v) for v in np.argwhere(outside)[0])
            box = "unit cube" if self.normalize_tasks else "task bounds"
            raise ValueError(
                f"array 'tasks': episode {i} has coordinate {j} = {tasks[i, j]!r}, outside the "
                f"{box} [{self._work_low[j]!r}, {self._work_high[j]!r}]"
            )
        if self.reward_range is not None:
            for name, values in (("rewards", rewards), ("nn_rewards", nn)):
                if ((values < 0.0) | (values > 1.0)).any():
                    raise ValueError(
                        f"array {name!r} must hold normalised rewards in [0, 1] (the teacher has "
                        f"a reward_range), got values from {values.min()!r} to {values.max()!r}"
                    )
        first = min(len(rewards), MIN_NEIGHBOURS)
        if (nn[:first] != rewards[:first]).any() or not np.isin(nn, rewards).all():
            raise ValueError(
                "array 'nn_rewards' does not match 'rewards' (the first episodes must be their "
                "own neighbours, every value must be the reward of an episode)"
            )

    def _check_state(self) -> None:
        n = self.history_.n
        if self.n_episodes_ != n:
            raise ValueError(f"'n_episodes' is {self.n_episodes_}, the history holds {n} episodes")
        if self.n_gmm_samples_ and self.gmm_ is None:
            raise ValueError(
                f"scalar 'n_gmm_samples' is {self.n_gmm_samples_} but there is no mixture"
            )
        fits = np.array([[f[key] for key in self._FIT_KEYS] for f in self.fits_])
        fits = fits.reshape(len(self.fits_), len(self._FIT_KEYS))
        self._check_fit_schedule(fits[:, 0], n)
        self._check_fit_columns(fits)
        self._finish_restore()

    def _check_fit_schedule(self, episodes: np.ndarray, n: int) -> None:
        """One fit record per fit episode ``first_fit_at + j * fit_rate <= n``, in order."""
        first = self.first_fit_at
        count = 0 if n < first else (n - first) // self.fit_rate + 1
        expected = [first + self.fit_rate * j for j in range(count)]  # ints: no overflow
        if episodes.tolist() != expected:
            raise ValueError(
                f"array 'fits' has {len(episodes)} records at episodes {episodes[:5].tolist()}..., "
                f"a history of {n} episodes has {count} fits at episodes {expected[:5]}..."
            )

    def _check_fit_columns(self, fits: np.ndarray) -> None:
        """k (0 for fits with no usable mixture, whose criterion is NaN), mean ALP, and the
        agreement of the last fit that gave a mixture with the saved mixture."""
        ks, mean_alp, criterion = fits[:, 1], fits[:, 2], fits[:, 3]
        windows = np.minimum(fits[:, 0], self.fit_rate)
        ok_k = (ks == 0) | ((ks >= self.k_range[0]) & (ks <= np.minimum(self.k_range[1], windows)))
        if not (ok_k & (ks == np.round(ks))).all():
            raise ValueError(f"array 'fits' has numbers of components {ks.tolist()} out of range")
        if not (mean_alp >= 0).all():
            raise ValueError("array 'fits' has a negative or NaN mean ALP")
        if (np.isnan(criterion) != (ks == 0)).any():
            raise ValueError("array 'fits' has a NaN criterion exactly where k > 0")
        made = np.flatnonzero(ks > 0)
        if (self.gmm_ is None) != (made.size == 0):
            raise ValueError(
                f"array 'fits' records {made.size} fits with a mixture, the state "
                f"{'has no' if self.gmm_ is None else 'has a'} mixture"
            )
        if self.gmm_ is not None:
            last = fits[made[-1]]
            if last[1] != self.gmm_.k or last[3] != float(self.gmm_.scores[:, 1].min()):
                raise ValueError(
                    f"the last fit record with a mixture (k = {last[1]:g}, criterion "
                    f"{last[3]!r}) does not describe the saved mixture (k = {self.gmm_.k})"
                )
            gmm, rows = self.gmm_, int(min(last[0], self.fit_rate))
            dim = self.task_space.dim + 1
            expected = criterion_value(
                self.criterion, gmm.log_likelihood, rows, gmm.k, dim, self.covariance_type
            )
            check_selected_score(gmm.scores, gmm.k, expected, rows)
