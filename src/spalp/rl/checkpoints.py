"""A training run's checkpoints: reading and checking them; the student's state beside the model.

A checkpoint is a set of files in ``RUN_DIR/checkpoints/`` named after one env step, tied together
by ``state_<step>.json`` and made current by ``latest.json`` (written last, atomically):

- ``model_<step>.zip``: the SB3 model (Stable-Baselines3's format: weights, optimiser state, step
  and update counters, the last observations);
- ``teacher_<step>.npz``: the teacher (:meth:`spalp.teachers.Teacher.save`);
- ``state_<step>.json``: the step, the file names, the teacher's episode count and the tasks in
  flight per worker (:meth:`spalp.rl.vec.CurriculumVecEnv.state_dict`);
- optional: ``replay_buffer_<step>.pkl`` (SAC, ``save_replay_buffer``), ``vecnormalize_<step>.pkl``,
  and for on-policy students (PPO) ``student_<step>.npz`` (:func:`student_state`: the random
  streams of torch, NumPy and Python, and the rollout collected but not yet trained on) and
  ``envs_<step>.npz`` (:func:`read_env_states`: each env worker's whole wrapper stack, pickled,
  when the env can be pickled with its state).

:func:`latest_checkpoint` reads and checks the newest checkpoint without importing torch or
Stable-Baselines3, so that a refused resume costs no import and changes nothing; every damaged or
inconsistent file is a ``ValueError`` naming it.
"""

from __future__ import annotations

import io
import os
import pickle
import random
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from spalp.records import LATEST, read_json

__all__ = [
    "OPTIONAL_FILES",
    "CheckpointError",
    "env_states_array",
    "latest_checkpoint",
    "load_model_file",
    "read_env_states",
    "read_student_state",
    "restore_student_state",
    "student_state",
]

class CheckpointError(ValueError):
    """A checkpoint file is damaged or does not belong with the others (the message names it)."""


#: The checkpoint parts a state file may name besides ``model`` and ``teacher``.
OPTIONAL_FILES = ("replay_buffer", "vecnormalize", "student", "envs")
#: The arrays of an SB3 ``RolloutBuffer`` that a pending rollout is made of.
ROLLOUT_ARRAYS = (
    "observations", "actions", "rewards", "returns", "episode_starts", "values", "log_probs",
    "advantages",
)  # fmt: skip
_RNG_ARRAYS = ("torch_rng", "numpy_rng_keys", "numpy_rng_pos", "numpy_rng_gauss", "python_rng")


def _plain_name(value: Any, key: str, where: Path) -> str:
    """``value`` as a file name inside the checkpoint folder (no folder part, no ``..``)."""
    if not isinstance(value, str) or not value or Path(value).name != value or value in (".", ".."):
        raise CheckpointError(
            f"{where}: {key!r} must name a file in {where.parent}, got {value!r}; the checkpoint "
            "is damaged"
        )
    return value


def _int_field(state: Mapping[str, Any], key: str, where: Path) -> int:
    value = state.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise CheckpointError(
            f"{where}: {key!r} must be a non-negative integer, got {value!r}; the checkpoint is "
            "damaged"
        )
    return value


def latest_checkpoint(save_dir: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The newest complete checkpoint's state (``None`` if there is none); paths are absolute.

    Checks ``latest.json`` and the state file it names: their steps agree, every file they name
    lies in ``save_dir`` and exists. ``ValueError`` naming the file otherwise.
    """
    save_dir = Path(save_dir)
    latest = save_dir / LATEST
    if not latest.is_file():
        return None
    pointer = read_json(latest)
    if not isinstance(pointer, dict):
        raise CheckpointError(f"{latest} must hold a JSON object, got {pointer!r}; it is damaged")
    step = _int_field(pointer, "step", latest)
    state_path = save_dir / _plain_name(pointer.get("state"), "state", latest)
    if not state_path.is_file():
        raise FileNotFoundError(f"checkpoint file {state_path} (named by {latest}) is missing")
    state = read_json(state_path)
    if not isinstance(state, dict):
        raise CheckpointError(f"{state_path} must hold a JSON object, got {state!r}; it is damaged")
    if _int_field(state, "step", state_path) != step:
        raise CheckpointError(
            f"{state_path} is the checkpoint of step {state['step']}, {latest} says {step}; the "
            "checkpoint is damaged"
        )
    _int_field(state, "teacher_episodes", state_path)
    curriculum = state.get("curriculum")
    if curriculum is not None and not isinstance(curriculum, dict):
        raise CheckpointError(
            f"{state_path}: 'curriculum' must be an object or null, got {curriculum!r}"
        )
    for key in ("model", "teacher", *OPTIONAL_FILES):
        if key not in ("model", "teacher") and state.get(key) is None:
            state[key] = None
            continue
        path = save_dir / _plain_name(state.get(key), key, state_path)
        if not path.is_file():
            raise FileNotFoundError(f"checkpoint file {path} (named by {state_path}) is missing")
        state[key] = str(path)
    state["state_file"] = str(state_path)
    return state


def load_model_file(model_class: Any, path: str | os.PathLike[str], **kwargs: Any) -> Any:
    """``model_class.load(path, device="cpu", **kwargs)``; a damaged zip is a ``CheckpointError``
    naming it (SB3 raises whatever its zip, pickle and torch readers raise)."""
    kwargs.setdefault("device", "cpu")
    try:
        return model_class.load(path, **kwargs)
    except (OSError, CheckpointError):
        raise
    except Exception as exc:
        raise CheckpointError(
            f"checkpoint file {path} cannot be loaded as a {model_class.__name__} model "
            f"({type(exc).__name__}: {exc}); the checkpoint is damaged"
        ) from None


# ------------------------------------------------------------------ the student's own state
def _rng_arrays() -> dict[str, np.ndarray]:
    """The global random streams a Stable-Baselines3 student draws from, as arrays."""
    import torch

    # SB3 draws PPO's minibatches from NumPy's legacy global generator: its state is saved.
    _, keys, pos, has_gauss, gauss = np.random.get_state()  # noqa: NPY002
    version, internal, _ = random.getstate()
    return {
        "torch_rng": torch.get_rng_state().numpy().copy(),
        "numpy_rng_keys": np.asarray(keys, dtype=np.uint32),
        "numpy_rng_pos": np.array([pos, has_gauss], dtype=np.int64),
        "numpy_rng_gauss": np.array([gauss], dtype=np.float64),
        "python_rng": np.array([version, *internal], dtype=np.int64),
    }


def student_state(model: Any, *, rollout_pending: bool) -> dict[str, np.ndarray]:
    """The arrays of ``student_<step>.npz``: what an on-policy student needs beyond its zip.

    The global random streams (torch's CPU generator: the actions sampled while collecting;
    NumPy's legacy generator: PPO's minibatch permutations; Python's), and with
    ``rollout_pending`` the rollout buffer, collected and with its advantages computed but not
    yet trained on (the checkpoint is taken at the rollout's end, before the update).
    """
    arrays = _rng_arrays()
    arrays["rollout_pending"] = np.array(bool(rollout_pending))
    if rollout_pending:
        buffer = model.rollout_buffer
        if not buffer.full:
            raise RuntimeError("a pending rollout is saved only when the rollout buffer is full")
        for name in ROLLOUT_ARRAYS:
            arrays[f"rollout_{name}"] = np.array(getattr(buffer, name))
    return arrays


def _bad(path: Path, what: str) -> CheckpointError:
    return CheckpointError(f"checkpoint file {path} is damaged: {what}")


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    """Every array of a checkpoint's ``.npz`` file (``ValueError`` naming it when damaged)."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except (ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        raise _bad(path, f"not a readable .npz file ({exc})") from None


def read_student_state(path: str | os.PathLike[str], model: Any) -> dict[str, np.ndarray]:
    """``student_<step>.npz`` read and checked against ``model`` (``ValueError`` naming it).

    Every random state is tried on a fresh generator; a pending rollout must have the shapes
    and dtypes of ``model``'s rollout buffer and finite values.
    """
    import torch

    path = Path(path)
    arrays = _read_npz(path)
    pending_key = arrays.get("rollout_pending")
    expected = {*_RNG_ARRAYS, "rollout_pending"}
    if pending_key is not None and pending_key.shape == () and pending_key.dtype == bool:
        if bool(pending_key):
            expected |= {f"rollout_{n}" for n in ROLLOUT_ARRAYS}
    if set(arrays) != expected:
        raise _bad(path, f"it holds {sorted(arrays)}, expected {sorted(expected)}")
    try:
        torch.Generator().set_state(torch.from_numpy(arrays["torch_rng"].copy()))
    except (RuntimeError, TypeError) as exc:
        raise _bad(path, f"torch_rng is not a torch generator state ({exc})") from None
    pos = arrays["numpy_rng_pos"]
    gauss = arrays["numpy_rng_gauss"]
    keys = arrays["numpy_rng_keys"]
    if pos.shape != (2,) or gauss.shape != (1,) or keys.shape != (624,) or keys.dtype != np.uint32:
        raise _bad(path, "the NumPy generator state has the wrong shapes")
    try:
        np.random.RandomState().set_state(
            ("MT19937", keys, int(pos[0]), int(pos[1]), float(gauss[0]))
        )
        if not 0 <= int(pos[0]) <= 624 or int(pos[1]) not in (0, 1):
            raise ValueError(f"position {int(pos[0])}, has_gauss {int(pos[1])}")
    except (ValueError, TypeError) as exc:
        raise _bad(path, f"not a NumPy generator state ({exc})") from None
    py = arrays["python_rng"]
    try:
        if py.ndim != 1 or py.size != 626:
            raise ValueError(f"{py.size} values, expected 626")
        random.Random().setstate((int(py[0]), tuple(int(v) for v in py[1:]), None))
        if not 0 <= int(py[-1]) <= 624 or np.any(py[1:-1] < 0) or np.any(py[1:-1] >= 2**32):
            raise ValueError("words or position out of range")
    except (ValueError, TypeError, OverflowError) as exc:
        raise _bad(path, f"not a Python random state ({exc})") from None
    if bool(arrays["rollout_pending"]):
        buffer = model.rollout_buffer
        for name in ROLLOUT_ARRAYS:
            got, want = arrays[f"rollout_{name}"], getattr(buffer, name)
            if got.shape != want.shape or got.dtype != want.dtype:
                raise _bad(
                    path, f"rollout_{name} is {got.dtype} {got.shape}, the model's rollout "
                    f"buffer holds {want.dtype} {want.shape} (was the run's config changed?)",
                )  # fmt: skip
            if not np.all(np.isfinite(got)):
                raise _bad(path, f"rollout_{name} holds non-finite values")
    return arrays


def _restore_rngs(arrays: Mapping[str, np.ndarray]) -> None:
    import torch

    torch.set_rng_state(torch.from_numpy(arrays["torch_rng"].copy()))
    pos, gauss = arrays["numpy_rng_pos"], arrays["numpy_rng_gauss"]
    np.random.set_state(  # noqa: NPY002
        ("MT19937", arrays["numpy_rng_keys"], int(pos[0]), int(pos[1]), float(gauss[0]))
    )
    py = arrays["python_rng"]
    random.setstate((int(py[0]), tuple(int(v) for v in py[1:]), None))


def restore_student_state(model: Any, arrays: Mapping[str, np.ndarray], total_steps: int) -> None:
    """Continue where :func:`student_state` was taken: the random streams, then the update.

    With a pending rollout, the rollout buffer is refilled and trained on (``model.train()``)
    at the progress an uninterrupted ``learn(total_steps)`` would have had, as SB3's
    ``OnPolicyAlgorithm.learn`` does right after collecting it.
    """
    _restore_rngs(arrays)
    if not bool(arrays["rollout_pending"]):
        return
    buffer = model.rollout_buffer
    buffer.reset()
    for name in ROLLOUT_ARRAYS:
        getattr(buffer, name)[...] = arrays[f"rollout_{name}"]
    buffer.pos, buffer.full = buffer.buffer_size, True
    model._update_current_progress_remaining(model.num_timesteps, total_steps)
    model.train()


# ------------------------------------------------------------------ the env workers' state
def env_states_array(states: list[bytes]) -> dict[str, np.ndarray]:
    """The arrays of ``envs_<step>.npz``: worker ``i``'s pickled env stack as ``env_<i>``."""
    return {f"env_{i}": np.frombuffer(s, dtype=np.uint8) for i, s in enumerate(states)}


def read_env_states(path: str | os.PathLike[str], n_envs: int) -> list[bytes]:
    """The pickled env stacks of ``envs_<step>.npz``, one per worker, checked by unpickling.

    ``ValueError`` naming the file when it is damaged, holds another number of workers, or an
    entry is not a Gymnasium env. (Pickles run code when loaded: resume only runs you trust,
    as with any Stable-Baselines3 model file.)
    """
    import gymnasium as gym

    path = Path(path)
    arrays = _read_npz(path)
    expected = [f"env_{i}" for i in range(n_envs)]
    if sorted(arrays) != sorted(expected):
        raise _bad(path, f"it holds {sorted(arrays)}, expected {expected} (n_envs = {n_envs})")
    states = []
    for name in expected:
        data = arrays[name]
        if data.dtype != np.uint8 or data.ndim != 1:
            raise _bad(path, f"{name} is {data.dtype} {data.shape}, expected bytes")
        blob = data.tobytes()
        try:
            env = pickle.load(io.BytesIO(blob))  # the run's own pickled env
        except Exception as exc:  # any unpickling failure means a damaged file
            raise _bad(path, f"{name} does not unpickle ({type(exc).__name__}: {exc})") from None
        if not isinstance(env, gym.Env):
            raise _bad(path, f"{name} is a {type(env).__name__}, not a Gymnasium env")
        env.close()
        states.append(blob)
    return states
