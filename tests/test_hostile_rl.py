"""Hostile input to ``spalp train``: a refused resume changes nothing; settings that would do
nothing, or do something else than recorded, are refused; arguments are checked before torch."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from _helpers import rl_cli

pytest.importorskip("stable_baselines3")

#: The tables both tiny configs share (tiny episodes and test sets, no TensorBoard).
_SHARED = """
[teacher]
fit_rate = 4
k_range = [2, 2]
[env]
max_episode_steps = 20
[evaluation]
n_tasks = 1
max_episode_steps = 10
[logging]
tensorboard = false
"""
PPO_TINY = """
[ppo]
n_steps = 32
batch_size = 16
n_epochs = 1
net_arch = [8]
""" + _SHARED
SAC_TINY = """
[sac]
buffer_size = 500
batch_size = 16
learning_starts = 16
train_freq = 1
net_arch = [8]
device = "cpu"
[checkpoint]
save_replay_buffer = true
""" + _SHARED


def _argv(out: Path, algo: str, steps: int = 64, eval_every: int = 32) -> list[str]:
    return ["train", "point-mass", "--algo", algo, "--teacher", "alp-gmm", "--steps", str(steps),
            "--eval-every", str(eval_every), "--out", str(out), "--no-progress"]  # fmt: skip


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished tiny run of each student (64 steps, checkpoints at 32 and 64)."""
    base = tmp_path_factory.mktemp("finished")
    runs = {}
    for algo, text in (("ppo", PPO_TINY), ("sac", SAC_TINY)):
        config = base / f"{algo}.toml"
        config.write_text(text, encoding="utf-8")
        out = base / algo
        assert rl_cli(*_argv(out, algo), "--config", str(config)) == 0
        runs[algo] = out
    return runs


def tree(root: Path) -> dict[str, str]:
    """Every file and folder under ``root`` (but the lock file, which each session stamps)."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.name == ".lock":
            continue
        out[rel] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
    return out


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _garbage(path: Path) -> None:
    path.write_bytes(b"garbage \x00\xff")


def _json_edit(**changes):
    def edit(path: Path) -> None:
        data = json.loads(path.read_text())
        data.update(changes)
        path.write_text(json.dumps(data))

    return edit


def _zip_member_dropped(member: str):
    def edit(path: Path) -> None:
        with zipfile.ZipFile(path) as z:
            content = {n: z.read(n) for n in z.namelist() if n != member}
        with zipfile.ZipFile(path, "w") as z:
            for n, data in content.items():
                z.writestr(n, data)

    return edit


def _csv_cut_mid_row(path: Path) -> None:
    text = path.read_text()
    path.write_text(text[: text.rindex(",") - 3])


# (algo, file in the run, damage, what the message says)
DAMAGES = [
    ("ppo", "checkpoints/model_64.zip", _truncate, "model_64.zip"),
    ("ppo", "checkpoints/model_64.zip", _zip_member_dropped("policy.pth"), "model_64.zip"),
    ("ppo", "evaluation.csv", _truncate, "evaluation.csv"),
    ("ppo", "evaluation.csv", _csv_cut_mid_row, "evaluation.csv line 3"),
    ("ppo", "evaluation.csv", lambda p: p.write_text(""), "evaluation.csv is empty"),
    ("ppo", "checkpoints/state_64.json", _garbage, "state_64.json is not valid JSON"),
    ("ppo", "checkpoints/state_64.json", lambda p: p.write_text("[1]"), "state_64.json must"),
    ("ppo", "checkpoints/state_64.json", _json_edit(step=32), "state_64.json is the checkpoint"),
    ("ppo", "checkpoints/state_64.json", _json_edit(model="../run.json"), "'model' must name"),
    ("ppo", "checkpoints/state_64.json", _json_edit(teacher_episodes=1), "says 1"),
    ("ppo", "checkpoints/state_64.json", _json_edit(curriculum={"current": []}), "state_64.json"),
    ("ppo", "checkpoints/state_64.json", _json_edit(model="model_32.zip"), "holds a model at"),
    ("ppo", "checkpoints/latest.json", _json_edit(state="/etc/passwd"), "'state' must name"),
    ("ppo", "checkpoints/latest.json", _garbage, "latest.json is not valid JSON"),
    ("ppo", "checkpoints/teacher_64.npz", _truncate, "teacher_64.npz"),
    ("ppo", "checkpoints/student_64.npz", _truncate, "student_64.npz is damaged"),
    ("ppo", "checkpoints/student_64.npz", _zip_member_dropped("torch_rng.npy"), "student_64.npz"),
    ("ppo", "checkpoints/envs_64.npz", _truncate, "envs_64.npz is damaged"),
    ("ppo", "checkpoints/envs_64.npz", _zip_member_dropped("env_0.npy"), "envs_64.npz"),
    ("ppo", "fits.csv", lambda p: p.write_text("episode,k\n4,2,9\n"), "fits.csv line 2"),
    ("ppo", "run.json", lambda p: p.write_text("[]"), "run.json must hold"),
    ("sac", "checkpoints/model_64.zip", _truncate, "model_64.zip"),
    ("sac", "checkpoints/replay_buffer_64.pkl", _truncate, "replay_buffer_64.pkl"),
    ("sac", "checkpoints/teacher_64.npz", _garbage, "teacher_64.npz"),
]


@pytest.mark.parametrize(
    "algo,name,damage,match", DAMAGES, ids=[f"{a}-{n}-{i}" for i, (a, n, _, _) in
                                            enumerate(DAMAGES)],
)  # fmt: skip
def test_a_refused_resume_changes_nothing(finished, tmp_path, capsys, algo, name, damage, match):
    run = tmp_path / "run"
    shutil.copytree(finished[algo], run)
    damage(run / name)
    before = tree(run)
    capsys.readouterr()
    assert rl_cli(*_argv(run, algo, steps=128), "--resume") == 2
    err = capsys.readouterr().err
    assert err.startswith("spalp train: error: ") and err.count("\n") == 1, err  # one line
    assert match in err, err
    assert tree(run) == before  # summary.json, rows, checkpoints: all as they were


# ---------------------------------------------------------------------- settings refused
@pytest.mark.parametrize("algo,section", [("ppo", "sac"), ("sac", "ppo")])
def test_the_other_students_section_is_refused(tmp_path, capsys, algo, section):
    config = tmp_path / "c.toml"
    config.write_text(f"[{section}]\nbatch_size = 16\n", encoding="utf-8")
    out = tmp_path / "r"
    assert rl_cli(*_argv(out, algo), "--config", str(config)) == 2
    err = capsys.readouterr().err
    assert f"config file {config}: [{section}] sets the {section} student" in err
    assert f"this run trains {algo}" in err
    assert not out.exists()


def test_an_unusable_device_is_refused(tmp_path, capsys):
    import torch

    if torch.cuda.is_available() and torch.cuda.device_count() > 7:
        pytest.skip("this machine has a cuda:7")
    config = tmp_path / "c.toml"
    config.write_text(PPO_TINY.replace("[ppo]\n", '[ppo]\ndevice = "cuda:7"\n'), encoding="utf-8")
    out = tmp_path / "r"
    assert rl_cli(*_argv(out, "ppo"), "--config", str(config)) == 2
    err = capsys.readouterr().err
    assert f"device cuda:7 from [ppo] device of config file {config} is not available" in err
    assert not out.exists()
    config.write_text(PPO_TINY.replace("[ppo]\n", '[ppo]\ndevice = "gpu"\n'), encoding="utf-8")
    assert rl_cli(*_argv(out, "ppo"), "--config", str(config)) == 2
    assert "device 'gpu' from [ppo] device of config file" in capsys.readouterr().err


def test_resume_with_another_eval_every_is_refused(finished, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(finished["ppo"], run)
    before = tree(run)
    assert rl_cli(*_argv(run, "ppo", steps=128, eval_every=64), "--resume") == 2
    err = capsys.readouterr().err
    assert "eval_every = 64 (--eval-every)" in err and "every 32 steps" in err
    assert tree(run) == before


def test_train_help_lists_every_registered_teacher(capsys):
    from spalp.teachers import available

    assert rl_cli("train", "--help") == 0
    text = " ".join(capsys.readouterr().out.split())
    for name in available():
        assert name in text, name
    assert "riac" in text and "spdl" in text and "covar-gmm" in text


_PROBE = """
import sys
from spalp.cli import main
code = main(sys.argv[1:])
heavy = [m for m in ("torch", "stable_baselines3") if m in sys.modules]
print("EXIT", code, "HEAVY", heavy)
"""


@pytest.mark.parametrize(
    "extra,match",
    [
        (["--teacher", "nope"], "unknown teacher 'nope'"),
        (["--teacher", "random", "--reward-bound", "-0.1"], "reward_bound"),
        (["--teacher", "random", "--config", "CONFIG"], "[sac] sets the sac student"),
        (["--teacher", "random", "--config", "MISSING"], "does not exist"),
    ],
)
def test_refused_arguments_do_not_import_torch(tmp_path, extra, match):
    config = tmp_path / "c.toml"
    config.write_text("[sac]\nbatch_size = 16\n", encoding="utf-8")
    extra = [str(config) if a == "CONFIG" else str(tmp_path / "no.toml") if a == "MISSING"
             else a for a in extra]  # fmt: skip
    argv = ["train", "point-mass", "--steps", "64", "--eval-every", "32",
            "--out", str(tmp_path / "r"), "--no-progress", *extra]  # fmt: skip
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, *argv], capture_output=True, text=True, timeout=120
    )
    assert "EXIT 2 HEAVY []" in proc.stdout, (proc.stdout, proc.stderr)
    assert match in proc.stderr


# ---------------------------------------------------------------------- the SB3 vec env glue
@pytest.mark.parametrize(
    "n_envs,match",
    [(None, "got None"), (float("nan"), "got nan"), (2.0, "got 2.0"), (True, "got True"),
     (0, "got 0"), ("2", "got '2'")],
)  # fmt: skip
def test_vec_env_refuses_a_bad_worker_count(n_envs, match):
    from spalp.rl.profiles import get_profile
    from spalp.rl.vec import make_curriculum_vec_env
    from spalp.teachers import make

    profile = get_profile("point-mass")
    teacher = make("random", profile.task_space, seed=0)
    with pytest.raises(ValueError, match=f"n_envs must be a positive integer.*{match}"):
        make_curriculum_vec_env(profile.env_id, teacher, n_envs)


def test_vec_env_refuses_what_is_not_a_teacher():
    from spalp.rl.vec import make_curriculum_vec_env

    with pytest.raises(TypeError, match="make_curriculum_vec_env: teacher must be a spalp teacher"):
        make_curriculum_vec_env("spalp/PointMass-v0", object())


def test_evaluate_names_a_damaged_model(finished, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(finished["ppo"], run)
    _truncate(run / "checkpoints" / "model_64.zip")
    capsys.readouterr()
    assert rl_cli("evaluate", str(run), "--no-progress") == 2
    err = capsys.readouterr().err
    assert "spalp evaluate: error: checkpoint file" in err and "model_64.zip" in err
    assert "cannot be loaded as a PPO model" in err
