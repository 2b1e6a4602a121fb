"""The SAC student: its Stable-Baselines3 arguments, building or loading it, its torch threads.

Torch threads: by default torch uses one intra-op thread per core. The networks here are small
(400 x 300 at most) and a gradient step's matrices take microseconds, so the threads spend their
time synchronising, and on a machine shared by several runs they compete for the same cores: on
2 cores SB3 SAC ran 5-13x slower with torch's default threads than with one. A training session
therefore runs with one thread (:data:`TORCH_THREADS`) unless told otherwise (``--torch-threads``).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from spalp.schema import MAX_JOBS, Field

if TYPE_CHECKING:
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import VecEnv

__all__ = [
    "TORCH_THREADS",
    "activation_fn",
    "init_hold_position",
    "load_model",
    "new_model",
    "sac_kwargs",
    "set_run_logger",
    "using_torch_threads",
]

#: Torch intra-op threads of a training session (``--torch-threads``, ``train(torch_threads=)``).
TORCH_THREADS = Field(int, default=1, ge=1, le=MAX_JOBS, help="torch intra-op threads")


@contextmanager
def using_torch_threads(n: int) -> Iterator[None]:
    """Run the block with ``torch.set_num_threads(n)``; the previous count is restored after."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def activation_fn(name: str) -> Any:
    """The torch module class of an activation name of the config (``"relu"`` -> ``nn.ReLU``)."""
    import torch

    activations = {
        "relu": torch.nn.ReLU,
        "tanh": torch.nn.Tanh,
        "elu": torch.nn.ELU,
        "leaky_relu": torch.nn.LeakyReLU,
    }
    return activations[name]


def sac_kwargs(cfg: dict[str, Any], n_envs: int) -> dict[str, Any]:
    """``SAC(...)`` keyword arguments from the resolved config's ``[sac]`` section."""
    sac = cfg["sac"]
    # "auto": n_envs gradient steps per train_freq vec steps (train_freq * n_envs transitions),
    # i.e. one gradient step per 10 transitions with the default train_freq = 10.
    grad = n_envs if sac["gradient_steps"] == "auto" else sac["gradient_steps"]
    return {
        "learning_rate": sac["learning_rate"],
        "buffer_size": sac["buffer_size"],
        "batch_size": sac["batch_size"],
        "gamma": sac["gamma"],
        "tau": sac["tau"],
        "ent_coef": sac["ent_coef"],
        "learning_starts": sac["learning_starts"],
        "train_freq": (sac["train_freq"], "step"),
        "gradient_steps": grad,
        "policy_kwargs": {
            "net_arch": list(sac["net_arch"]),
            "activation_fn": activation_fn(sac["activation"]),
        },
    }


def init_hold_position(model: SAC) -> None:
    """Make a fresh SB3 SAC policy's mean action exactly zero for every observation.

    Zeroes the weights and bias of the actor's mean output layer (``model.policy.actor.mu``, an
    ``nn.Linear``): the pre-squash mean is then 0, ``tanh(0) = 0``, and SB3 maps the squashed 0 to
    the middle of the action box, i.e. to 0 for a symmetric box (ball catching: zero desired
    joint velocities, "hold position"). The log-std head and the critics are left as built, so
    exploration noise is unchanged. The original behaviour-cloned zero actions instead; the
    resulting mean policy is the same.
    """
    import torch

    actor = model.policy.actor
    mu = getattr(actor, "mu", None)
    if not isinstance(mu, torch.nn.Linear):
        raise ValueError(
            f"init_hold_position needs a SAC actor whose mean head is an nn.Linear (no gSDE), "
            f"got {type(mu).__name__}"
        )
    low, high = model.action_space.low, model.action_space.high
    if not (low == -high).all():
        raise ValueError(
            f"init_hold_position needs a symmetric action box (low = -high), got {low} .. {high}"
        )
    with torch.no_grad():
        mu.weight.zero_()
        mu.bias.zero_()


def new_model(
    venv: VecEnv, cfg: dict[str, Any], n_envs: int, seed: int, *, hold_position: bool
) -> SAC:
    """A fresh SAC on ``venv`` (SB3 seeds torch with ``seed``); optionally holding position."""
    from stable_baselines3 import SAC

    model = SAC(
        "MlpPolicy", venv, seed=seed, device=cfg["sac"]["device"], verbose=0,
        **sac_kwargs(cfg, n_envs),
    )  # fmt: skip
    if hold_position:
        init_hold_position(model)
    return model


def load_model(checkpoint: dict[str, Any], venv: VecEnv, cfg: dict[str, Any]) -> SAC:
    """The checkpoint's SAC on ``venv``, with its replay buffer when the checkpoint saved one."""
    from stable_baselines3 import SAC

    from spalp.rl.checkpoints import CheckpointError, load_model_file

    # _last_obs of the saved model belongs to the killed process's envs: drop it so that
    # learn() resets the envs (restarting the tasks in flight).
    model = load_model_file(
        SAC, checkpoint["model"], env=venv, device=cfg["sac"]["device"],
        custom_objects={"_last_obs": None},
    )  # fmt: skip
    if checkpoint.get("replay_buffer"):
        try:
            model.load_replay_buffer(checkpoint["replay_buffer"])
        except OSError:
            raise
        except Exception as exc:  # whatever SB3's pickle reader raises
            raise CheckpointError(
                f"checkpoint file {checkpoint['replay_buffer']} cannot be loaded as a replay "
                f"buffer ({type(exc).__name__}: {exc}); the checkpoint is damaged"
            ) from None
    return model


def set_run_logger(model: SAC, run_dir: Path, cfg: dict[str, Any], start: int) -> None:
    """SB3's logger: TensorBoard files in ``run_dir/tb``, or CSV in ``run_dir/logs_<start>``."""
    from stable_baselines3.common.logger import configure

    tensorboard = cfg["logging"]["tensorboard"]
    formats = ["tensorboard"] if tensorboard else ["csv"]
    log_dir = run_dir / "tb" if tensorboard else run_dir / f"logs_{start}"
    model.set_logger(configure(str(log_dir), formats))
