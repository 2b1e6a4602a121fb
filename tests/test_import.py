"""``import spalp`` (and the teachers) stays light: no RL, simulator, plotting or Ray imports."""

import subprocess
import sys

HEAVY = (
    "torch",
    "stable_baselines3",
    "gymnasium",
    "Box2D",
    "mujoco",
    "matplotlib",
    "ray",
    "pandas",
)


def test_import_spalp_is_light():
    code = (
        "import sys, spalp, spalp.teachers, spalp.experiments.runs; "
        f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"heavy modules imported: {out.stdout.strip()}"


def test_cli_help_is_light():
    code = (
        "import sys; from spalp.cli import build_parser; build_parser(); "
        f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"heavy modules imported: {out.stdout.strip()}"


def test_import_spalp_envs_is_light_and_registers_the_ids_when_gymnasium_comes():
    """``import spalp.envs`` does not import Gymnasium, yet its ids exist once Gymnasium is in."""
    code = (
        "import sys, importlib.util, spalp.envs; "
        "light = 'gymnasium' not in sys.modules; "
        "importlib.util.find_spec('gymnasium'); "  # a look-up alone must not spend the hook
        "import gymnasium; "
        "print(light, 'spalp/StumpTracks-v0' in gymnasium.registry, "
        "'spalp/BallCatching-v0' in gymnasium.registry)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "True", "True"]
    code = "import gymnasium, spalp.envs; print('spalp/StumpTracks-v0' in gymnasium.registry)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"
