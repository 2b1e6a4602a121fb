"""Every ``examples/*.py`` runs with ``--smoke`` as a user would run it: its own process, an empty
folder, headless (each smoke run takes seconds of CPU on one core)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
#: The modules each example needs beyond spalp's core (its case is skipped without them).
NEEDS = {
    "cleanrl_ppo_curriculum.py": ("gymnasium", "torch"),
    "inspect_teacher.py": ("matplotlib",),
    "jax_point_mass.py": ("jax", "optax"),
    "sb3_own_env.py": ("gymnasium", "stable_baselines3"),
    "syllabus_sb3.py": ("syllabus", "stable_baselines3"),
}
#: Wall-clock limit of one smoke run: generous, for a loaded machine (they take seconds).
TIMEOUT_S = 600


def test_every_example_is_listed():
    assert sorted(NEEDS) == [p.name for p in EXAMPLES]
    assert len(EXAMPLES) >= 5


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_smoke(path, tmp_path):
    missing = [m for m in NEEDS[path.name] if importlib.util.find_spec(m) is None]
    if missing:
        pytest.skip(f"{path.name} needs {', '.join(missing)}")
    env = {
        **os.environ,
        "MPLBACKEND": "Agg",
        "SDL_VIDEODRIVER": "dummy",
        "MUJOCO_GL": "egl",
        "OMP_NUM_THREADS": "1",
        "JAX_PLATFORMS": "cpu",
        "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT / "src"), os.getenv("PYTHONPATH")])),
    }
    done = subprocess.run([sys.executable, str(path), "--smoke"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT_S)  # fmt: skip
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    assert "Traceback" not in done.stderr
