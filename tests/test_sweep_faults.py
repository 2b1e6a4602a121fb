"""Sweeps that survive faults: SIGKILL and restart, failed runs, two sweeps on one directory."""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from spalp.cli import main
from spalp.experiments import runs, toy  # noqa: F401  (registers the "toy" run kind)
from spalp.experiments.config import load_sweep_config
from spalp.experiments.sweep import SweepLockedError, run_sweep, sweep_lock

CFG = """\
kind = "toy"
length = 2500
seeds = [0, 1, 2]
teachers = ["random", "alp-gmm", {name = "spalp", reward_bound = -0.3}]
[env]
dims = 2
"""
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


@pytest.fixture
def cfg(tmp_path) -> Path:
    path = tmp_path / "sweep.toml"
    path.write_text(CFG)
    return path


def _cmd(cfg: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "spalp.cli", "sweep", str(cfg), "--out", str(out), "--quiet",
            *extra]  # fmt: skip


def _run_files(out: Path) -> dict[str, bytes]:
    return {
        p.relative_to(out).as_posix(): p.read_bytes()
        for p in sorted((out / "runs").rglob("*"))
        if p.is_file()
    }


def _assert_same_results(a: Path, b: Path) -> None:
    """Same run files, byte for byte, except ``wall_seconds`` in the summaries."""
    fa, fb = _run_files(a), _run_files(b)
    assert sorted(fa) == sorted(fb)
    for name in fa:
        if name.endswith("summary.json"):
            sa, sb = json.loads(fa[name]), json.loads(fb[name])
            sa.pop("wall_seconds"), sb.pop("wall_seconds")
            assert sa == sb, name
        elif name.endswith(".npz"):
            with np.load(a / name) as za, np.load(b / name) as zb:
                assert sorted(za.files) == sorted(zb.files), name
                for key in za.files:
                    np.testing.assert_array_equal(za[key], zb[key], err_msg=f"{name}:{key}")
        else:
            assert fa[name] == fb[name], name


def _wait_for(pred, timeout: float = 60.0) -> bool:
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            if pred():
                return True
        except FileNotFoundError:  # a run directory vanished mid-scan (a restart clears it)
            pass
        time.sleep(0.02)
    return False


def _lock_free(out: Path) -> bool:
    fd = os.open(out / ".lock", os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    finally:
        os.close(fd)
    return True


def test_sigkilled_sweep_restarts_to_the_uninterrupted_results(tmp_path, cfg):
    """Kill the sweep (driver only, then the whole group) part-way twice; restart; compare."""
    ref = tmp_path / "ref"
    assert run_sweep(load_sweep_config(cfg).specs, ref, jobs=1, progress=False).ok
    out = tmp_path / "out"
    n_done = []
    for kill_group, after in ((False, 1), (True, 4)):
        proc = subprocess.Popen(_cmd(cfg, out, "--jobs", "2"), env=ENV, start_new_session=True)
        try:
            assert _wait_for(lambda n=after: len(list(out.rglob("summary.json"))) >= n)
            time.sleep(0.1)  # mid-run: other runs are in flight
        finally:
            if kill_group:
                os.killpg(proc.pid, signal.SIGKILL)
            else:
                os.kill(proc.pid, signal.SIGKILL)  # its pool workers die with it (pdeathsig)
            proc.wait()
        # No stale lock: the kernel drops it with its last holder, the workers included.
        assert _wait_for(lambda: _lock_free(out), timeout=10)
        n_done.append(len(list(out.rglob("summary.json"))))
    assert 1 <= n_done[0] <= n_done[1] < 9
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("summary.json")}
    res = subprocess.run(_cmd(cfg, out, "--jobs", "2"), env=ENV, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert f"9/9 runs finished in {out} ({n_done[1]} already done" in res.stdout
    for p, t in stamps.items():  # finished runs are kept, not redone
        assert p.stat().st_mtime_ns == t
    _assert_same_results(out, ref)


def test_failed_run_is_recorded_reported_and_only_retried_when_asked(
    tmp_path, cfg, monkeypatch, capsys
):
    real = runs.RUN_KINDS["toy"]
    calls = []

    def flaky(spec, run_dir, *, progress=False):
        calls.append(spec.seed)
        if spec.seed == 1 and spec.teacher["name"] == "alp-gmm":
            raise RuntimeError("simulated crash of this run")
        return real(spec, run_dir, progress=progress)

    monkeypatch.setitem(runs.RUN_KINDS, "toy", flaky)
    out = tmp_path / "out"
    argv = ["sweep", str(cfg), "--out", str(out), "--jobs", "1", "--quiet"]
    assert main(argv) == 1  # the sweep went on with the others, then exits non-zero
    err = capsys.readouterr().err
    assert "1 run(s) failed" in err and "alp-gmm/seed1" in err and "simulated crash" in err
    failed = out / "runs/d2-linear-notl/alp-gmm/seed1"
    record = json.loads((failed / "failed.json").read_text())
    assert "simulated crash" in record["error"] and "Traceback" in record["traceback"]
    assert not (failed / "summary.json").exists()
    assert len(list(out.rglob("summary.json"))) == 8 and len(calls) == 9

    # Rerun without --retry-failed: nothing runs, the failure is reported again.
    calls.clear()
    stamp = (failed / "failed.json").stat().st_mtime_ns
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert calls == [] and "failed before (not retried)" in err and "simulated crash" in err
    assert (failed / "failed.json").stat().st_mtime_ns == stamp

    # --retry-failed reruns it (now without the simulated crash).
    monkeypatch.setitem(runs.RUN_KINDS, "toy", real)
    assert main([*argv, "--retry-failed"]) == 0
    assert (failed / "summary.json").is_file() and not (failed / "failed.json").exists()
    assert "8 already done" in capsys.readouterr().out


def test_second_sweep_on_the_same_directory_is_refused(tmp_path, cfg, capsys):
    out = tmp_path / "out"
    with sweep_lock(out):
        assert main(["sweep", str(cfg), "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert f"sweep directory {out} is in use by another sweep (pid {os.getpid()}" in err
        with pytest.raises(SweepLockedError, match="in use"):
            run_sweep([], out, progress=False)
    assert not list(out.rglob("summary.json"))  # the refused sweep wrote nothing
    with sweep_lock(out):  # released by the block above
        pass


def test_lock_of_a_sigkilled_process_is_released(tmp_path):
    out = tmp_path / "out"
    code = textwrap.dedent(
        f"""
        import sys, time
        from spalp.experiments.sweep import sweep_lock
        with sweep_lock({str(out)!r}):
            print("locked", flush=True)
            time.sleep(60)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "locked"
        with pytest.raises(SweepLockedError, match=f"pid {proc.pid}"):
            with sweep_lock(out):
                pass
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()
    with sweep_lock(out):  # no stale lock after SIGKILL
        pass


def test_run_directory_of_another_spec_is_refused(tmp_path, cfg):
    out = tmp_path / "out"
    specs = load_sweep_config(cfg).specs[:2]
    assert run_sweep(specs, out, jobs=1, progress=False).ok
    longer = [runs.RunSpec.from_dict({**s.to_dict(), "episodes": 2600}) for s in specs]
    with pytest.raises(ValueError, match="2 run directories hold a run of another spec"):
        run_sweep(longer, out, jobs=1, progress=False)
    assert run_sweep(specs, out, jobs=1, progress=False).skipped == 2  # the same spec is fine
