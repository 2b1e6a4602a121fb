"""The Ray backend: a small toy sweep on a local Ray instance equals the local pool's sweep."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

ray = pytest.importorskip("ray", reason="the Ray backend needs the ray extra (spalp-rl[ray])")

from spalp.cli import main  # noqa: E402
from spalp.experiments import toy  # noqa: E402, F401
from spalp.experiments.config import sweep_config  # noqa: E402
from spalp.experiments.runs import RunSpec, is_failed  # noqa: E402
from spalp.experiments.sweep import run_sweep  # noqa: E402

pytestmark = pytest.mark.ray

SWEEP = {
    "kind": "toy", "length": 1500, "seeds": [0, 1],
    "teachers": ["random", "alp-gmm", {"name": "spalp", "reward_bound": -0.3}],
}  # fmt: skip


@pytest.fixture(scope="module")
def local_ray(tmp_path_factory):
    """A local Ray instance with 2 CPUs whose files all stay in the test's tmp folder.

    ``tests/conftest.py`` has set this process's ``RAY_*`` variables before ``ray`` was imported.
    """
    assert os.environ.get("RAY_AUTH_MODE") == "disabled"
    tmp = tmp_path_factory.mktemp("ray")
    # address "local": never a cluster that RAY_ADDRESS or a ray_current_cluster file names
    ray.init(
        address="local", num_cpus=2, _temp_dir=str(tmp), include_dashboard=False,
        log_to_driver=False, configure_logging=False,
    )  # fmt: skip
    try:
        yield tmp
    finally:
        ray.shutdown()


def _files(out):
    return {
        p.relative_to(out).as_posix(): p for p in sorted((out / "runs").rglob("*")) if p.is_file()
    }


def _assert_same(a, b):
    fa, fb = _files(a), _files(b)
    assert sorted(fa) == sorted(fb)
    for name in fa:
        if name.endswith("summary.json"):
            sa, sb = json.loads(fa[name].read_text()), json.loads(fb[name].read_text())
            sa.pop("wall_seconds"), sb.pop("wall_seconds")
            assert sa == sb, name
        elif name.endswith(".npz"):
            with np.load(fa[name]) as za, np.load(fb[name]) as zb:
                assert sorted(za.files) == sorted(zb.files)
                for key in za.files:
                    np.testing.assert_array_equal(za[key], zb[key], err_msg=f"{name}:{key}")
        else:
            assert fa[name].read_bytes() == fb[name].read_bytes(), name


@pytest.fixture(scope="module")
def local_reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "sweep"
    assert run_sweep(sweep_config(SWEEP).specs, out, jobs=2, progress=False).ok
    return out


@pytest.mark.parametrize("transfer", ["return", "shared"])
def test_ray_sweep_equals_local_sweep(local_ray, local_reference, tmp_path, transfer):
    out = tmp_path / "sweep"
    result = run_sweep(
        sweep_config(SWEEP).specs, out, backend="ray", progress=False,
        resources={"cpus": 1}, ray_options={"transfer": transfer},
    )  # fmt: skip
    assert result.ok and len(result.summaries) == 6 and result.skipped == 0
    _assert_same(out, local_reference)
    again = run_sweep(sweep_config(SWEEP).specs, out, backend="ray", progress=False)
    assert again.skipped == 6


def test_ray_failure_is_recorded_and_not_retried(local_ray, tmp_path):
    good = sweep_config({**SWEEP, "teachers": ["random"], "seeds": [0]}).specs[0]
    bad_teacher = {"name": "alp-gmm", "options": {"fit_rate": -1}}  # fails inside the run
    labels = {"env": "e", "teacher": "bad"}
    bad = RunSpec.from_dict({**good.to_dict(), "teacher": bad_teacher, "labels": labels})
    out = tmp_path / "sweep"
    result = run_sweep([good, bad], out, backend="ray", progress=False)
    assert len(result.summaries) == 1 and len(result.failures) == 1
    assert "fit_rate" in result.failures[0][1]
    record = json.loads((out / "runs" / bad.relpath / "failed.json").read_text())
    assert "Traceback" in record["traceback"]  # came back from the worker with the run's files
    assert is_failed(out / "runs" / bad.relpath)
    again = run_sweep([good, bad], out, backend="ray", progress=False)
    assert again.previously_failed == 1 and again.skipped == 1


def test_sweep_cli_with_ray_backend(local_ray, local_reference, tmp_path, capsys):
    cfg = tmp_path / "sweep.json"
    cfg.write_text(json.dumps({**SWEEP, "resources": {"cpus": 1}}))
    out = tmp_path / "sweep"
    assert main(["sweep", str(cfg), "--backend", "ray", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "6/6 runs finished" in printed and "backend ray" in printed
    _assert_same(out, local_reference)
    assert main(["sweep", str(cfg), "--address", "auto", "--out", str(out), "--quiet"]) == 2
    assert "--backend ray only" in capsys.readouterr().err


def test_sigkilled_ray_sweep_restarts_to_the_uninterrupted_results(
    local_ray, tmp_path_factory, tmp_path
):
    """SIGKILL a Ray-backed sweep (its own local instance) part-way; rerun; same results."""
    import signal
    import subprocess
    import sys
    import time

    sweep = {**SWEEP, "length": 4000, "seeds": [0, 1, 2]}
    ref = tmp_path / "ref"
    assert run_sweep(sweep_config(sweep).specs, ref, jobs=1, progress=False).ok
    cfg = tmp_path / "sweep.json"
    cfg.write_text(json.dumps(sweep))
    out = tmp_path / "out"
    env = {**os.environ, "RAY_TMPDIR": str(tmp_path_factory.mktemp("rk"))}
    cmd = [sys.executable, "-m", "spalp.cli", "sweep", str(cfg), "--backend", "ray", "--jobs",
           "2", "--out", str(out), "--quiet"]  # fmt: skip
    proc = subprocess.Popen(cmd, env=env)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not list(out.rglob("summary.json")):
            time.sleep(0.02)
    finally:
        os.kill(proc.pid, signal.SIGKILL)  # the driver; its local Ray instance goes with it
        proc.wait()
    done = len(list(out.rglob("summary.json")))
    assert 1 <= done < 9
    # Rerun (on this process's Ray instance): only the unfinished runs are done.
    result = run_sweep(sweep_config(sweep).specs, out, backend="ray", progress=False)
    assert result.ok and result.skipped == done and len(result.summaries) == 9
    _assert_same(out, ref)


def _user_environment(home, tmp, extra):
    """The caller's environment less every ``RAY_*`` variable, plus ``extra``.

    ``HOME`` and ``TMPDIR`` point into the test's folder, so whatever Ray writes for the user
    (a token in ``~/.ray``, its session files) stays there.
    """
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    return {**env, "HOME": str(home), "TMPDIR": str(tmp), **extra}


@pytest.mark.parametrize(
    "case",
    [
        "no RAY_* variables", "stale ~/.ray/auth_token", "RAY_* variables set",
        "stale ray_current_cluster", "RAY_ADDRESS set",
    ],
)  # fmt: skip
def test_sweep_command_line_with_ray_in_a_users_environment(
    case, local_reference, tmp_path_factory
):
    """``spalp sweep --backend ray`` as a user runs it: a subprocess starting its own Ray.

    Without ``--address`` the sweep starts a local instance, whatever names a cluster: the
    ``ray_current_cluster`` file of a cluster that died without ``ray stop`` (in Ray's temporary
    folder, here ``$TMPDIR/ray``), or ``RAY_ADDRESS`` (``--address auto`` is how one joins).
    """
    import subprocess
    import sys

    base = tmp_path_factory.mktemp("user")  # short: Ray's socket paths must stay < 108 bytes
    home, tmp = base / "home", base / "t"
    home.mkdir()
    tmp.mkdir()
    extra = {}
    if case == "stale ~/.ray/auth_token":
        (home / ".ray").mkdir()
        (home / ".ray" / "auth_token").write_text("0" * 32 + "\n")  # of a cluster long gone
    elif case == "RAY_* variables set":
        extra = {"RAY_AUTH_MODE": "disabled", "RAY_USAGE_STATS_ENABLED": "0"}
    elif case == "stale ray_current_cluster":
        (tmp / "ray").mkdir()
        (tmp / "ray" / "ray_current_cluster").write_text("127.0.0.1:9\n")  # nobody there
    elif case == "RAY_ADDRESS set":
        extra = {"RAY_ADDRESS": "127.0.0.1:9"}
    cfg = base / "sweep.json"
    cfg.write_text(json.dumps({**SWEEP, "resources": {"cpus": 1}}))
    out = base / "sweep"
    cmd = [sys.executable, "-m", "spalp.cli", "sweep", str(cfg), "--backend", "ray",
           "--jobs", "2", "--out", str(out), "--quiet"]  # fmt: skip
    proc = subprocess.run(
        cmd, env=_user_environment(home, tmp, extra), capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "6/6 runs finished" in proc.stdout and "backend ray" in proc.stdout
    _assert_same(out, local_reference)
