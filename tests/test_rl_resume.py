"""A resumed PPO run equals the uninterrupted one, bit for bit (after a clean stop or a kill -9).

Tiny point-mass runs: rollouts of 64 env steps, one epoch of two minibatches, [16, 16] networks,
episodes of at most 30 steps, 2 test contexts per set (20 steps), an ALP-GMM teacher fitting
every 4 episodes. Compared: the evaluation rows, the policy and optimiser bytes in the final
model zip, the teacher state, the fit log, the checkpoint's state file (tasks in flight, episode
counts) and its student state (random streams, pending rollout).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from _helpers import rl_cli

pytest.importorskip("stable_baselines3")

TINY = """
[ppo]
n_steps = {n_steps}
batch_size = 32
n_epochs = 1
net_arch = [16, 16]

[teacher]
fit_rate = 4
k_range = [2, 2]

[env]
max_episode_steps = 30

[evaluation]
n_tasks = 2
max_episode_steps = 20

[logging]
tensorboard = false
"""


def _config(tmp_path: Path, n_steps: int = 64) -> Path:
    path = tmp_path / f"tiny{n_steps}.toml"
    path.write_text(TINY.format(n_steps=n_steps), encoding="utf-8")
    return path


def _argv(out: Path, steps: int, eval_every: int, n_envs: int = 1) -> list[str]:
    return ["train", "point-mass", "--algo", "ppo", "--teacher", "alp-gmm", "--steps", str(steps),
            "--eval-every", str(eval_every), "--n-envs", str(n_envs), "--seed", "3",
            "--out", str(out), "--no-progress"]  # fmt: skip


def _zip_member(path: Path, name: str) -> bytes:
    with zipfile.ZipFile(path) as z:
        return z.read(name)


def assert_same_run(a: Path, b: Path, step: int) -> None:
    """Runs ``a`` and ``b`` wrote the same numbers and the same final checkpoint."""
    assert (a / "evaluation.csv").read_text() == (b / "evaluation.csv").read_text()
    assert (a / "fits.csv").read_text() == (b / "fits.csv").read_text()
    ca, cb = a / "checkpoints", b / "checkpoints"
    for member in ("policy.pth", "policy.optimizer.pth"):
        assert _zip_member(ca / f"model_{step}.zip", member) == _zip_member(
            cb / f"model_{step}.zip", member
        ), member
    with np.load(ca / f"teacher_{step}.npz") as ta, np.load(cb / f"teacher_{step}.npz") as tb:
        assert sorted(ta.files) == sorted(tb.files)
        for key in ta.files:
            np.testing.assert_array_equal(ta[key], tb[key], err_msg=key)
    sa = json.loads((ca / f"state_{step}.json").read_text())
    sb = json.loads((cb / f"state_{step}.json").read_text())
    assert sa == sb
    with np.load(ca / sa["student"]) as xa, np.load(cb / sb["student"]) as xb:
        for key in xa.files:
            np.testing.assert_array_equal(xa[key], xb[key], err_msg=key)


def test_ppo_resume_equals_the_uninterrupted_run(tmp_path, capsys):
    config = _config(tmp_path)
    straight, split = tmp_path / "straight", tmp_path / "split"
    assert rl_cli(*_argv(straight, 256, 64), "--config", str(config)) == 0
    assert rl_cli(*_argv(split, 128, 64), "--config", str(config)) == 0
    assert rl_cli(*_argv(split, 256, 64), "--resume") == 0
    assert_same_run(straight, split, 256)
    # The checkpoint holds the evaluated policy (before the rollout's update) and the rollout.
    state = json.loads((split / "checkpoints" / "state_256.json").read_text())
    assert state["envs"] == "envs_256.npz" and state["student"] == "student_256.npz"
    with np.load(split / "checkpoints" / "student_256.npz") as student:
        assert bool(student["rollout_pending"]) and student["rollout_observations"].shape[0] == 64
    # Only the newest student and env state are kept.
    assert sorted(p.name for p in (split / "checkpoints").glob("*_128.npz")) == ["teacher_128.npz"]
    capsys.readouterr()
    # The model of the newest checkpoint is the one its row evaluated.
    assert rl_cli("evaluate", str(split), "--no-progress") == 0
    last = (split / "evaluation.csv").read_text().splitlines()[-1]
    assert (split / "reevaluation.csv").read_text().splitlines()[-1] == last


def test_ppo_resume_with_workers_and_evaluations_inside_rollouts(tmp_path):
    # Two workers, rollouts of 2 x 32 = 64 steps, evaluations every 48 steps: most evaluations
    # fall inside rollouts, their checkpoints at the rollouts' ends (64, 128, 192, ...).
    config = _config(tmp_path, n_steps=32)
    straight, split = tmp_path / "straight", tmp_path / "split"
    assert rl_cli(*_argv(straight, 384, 48, n_envs=2), "--config", str(config)) == 0
    assert rl_cli(*_argv(split, 192, 48, n_envs=2), "--config", str(config)) == 0
    ckpt = split / "checkpoints"
    assert [p.name for p in sorted(ckpt.glob("state_*.json"))] == [
        "state_128.json", "state_192.json", "state_64.json",
    ]  # fmt: skip
    # Resume in worker processes: the saved env workers go on there.
    assert rl_cli(*_argv(split, 384, 48, n_envs=2), "--resume", "--vec-env", "subproc") == 0
    steps = [int(line.split(",")[0]) for line in
             (straight / "evaluation.csv").read_text().splitlines()[1:]]  # fmt: skip
    assert steps == [48, 96, 144, 192, 240, 288, 336, 384]
    assert_same_run(straight, split, 384)


def test_ppo_session_ending_between_evaluations_checkpoints_after_its_final_row(tmp_path):
    # 128 steps, evaluations every 48: rows at 48 and 96 inside rollouts, and the final one at
    # 128 after the last update; the checkpoint of 128 holds that updated policy.
    config = _config(tmp_path, n_steps=32)
    out = tmp_path / "run"
    assert rl_cli(*_argv(out, 128, 48, n_envs=2), "--config", str(config)) == 0
    state = json.loads((out / "checkpoints" / "state_128.json").read_text())
    with np.load(out / "checkpoints" / state["student"]) as student:
        assert not bool(student["rollout_pending"])
    assert rl_cli("evaluate", str(out), "--no-progress") == 0
    last = (out / "evaluation.csv").read_text().splitlines()[-1]
    assert last.startswith("128,")
    assert (out / "reevaluation.csv").read_text().splitlines()[-1] == last


_KILLED = textwrap.dedent(
    """
    import sys
    from spalp.cli import main
    sys.exit(main(sys.argv[1:]))
    """
)


def test_ppo_resume_after_kill_9_equals_the_uninterrupted_run(tmp_path):
    config = _config(tmp_path)
    straight, killed = tmp_path / "straight", tmp_path / "killed"
    steps = 512
    assert rl_cli(*_argv(straight, steps, 64), "--config", str(config)) == 0
    rng = np.random.default_rng(int(time.time()))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILLED, *_argv(killed, steps, 64), "--config", str(config)],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    latest = killed / "checkpoints" / "latest.json"
    deadline = time.monotonic() + 120
    while not latest.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(float(rng.uniform(0.0, 1.5)))  # a random moment after the first checkpoint
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert latest.exists()
    assert rl_cli(*_argv(killed, steps, 64), "--resume") == 0
    assert_same_run(straight, killed, steps)


SAC_TINY = """
[sac]
buffer_size = 500
batch_size = 16
learning_starts = 16
train_freq = 1
net_arch = [8]
device = "cpu"
[env]
max_episode_steps = 30
[evaluation]
n_tasks = 1
max_episode_steps = 10
[logging]
tensorboard = false
"""


def test_sac_resume_reseeds_the_restarted_envs_with_seed_plus_step(tmp_path, monkeypatch):
    # SAC checkpoints mid-collection: the resumed run restarts the interrupted episodes, on envs
    # seeded with seed + step (SB3's load would reseed them with the run's seed: the start's
    # env randomness again).
    from stable_baselines3.common.vec_env import DummyVecEnv

    config = tmp_path / "sac.toml"
    config.write_text(SAC_TINY, encoding="utf-8")
    out = tmp_path / "run"
    argv = ["train", "point-mass", "--algo", "sac", "--teacher", "random", "--eval-every", "32",
            "--seed", "3", "--out", str(out), "--no-progress"]  # fmt: skip
    seeds = []
    reset = DummyVecEnv.reset

    def recording_reset(self):
        seeds.append(list(self._seeds))
        return reset(self)

    monkeypatch.setattr(DummyVecEnv, "reset", recording_reset)
    assert rl_cli(*argv, "--steps", "32", "--config", str(config)) == 0
    assert rl_cli(*argv, "--steps", "64", "--resume") == 0
    assert seeds == [[3], [3 + 32]]
