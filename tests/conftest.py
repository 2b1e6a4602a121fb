"""Session-wide test settings that must be in place before any test module is imported.

Ray (2.6x) reads ``RAY_AUTH_MODE`` and its other ``RAY_*`` variables when ``ray`` is *imported*, so
a fixture that sets them later leaves the client and a cluster it starts disagreeing about token
authentication. pytest imports this file before any test module, so the in-process Ray tests
always see the same environment, whatever the caller's shell holds: every ``RAY_*`` variable of
the caller is removed and :data:`RAY_TEST_ENV` is set (auth off for clusters this process starts
in its own tmp folder, no usage reports). The user's path, a ``spalp sweep --backend ray`` with
no ``RAY_*`` at all, is tested in a subprocess by ``tests/test_sweep_ray.py``.
"""

from __future__ import annotations

import os
import sys

#: The Ray environment of this test process (and of the subprocesses that inherit it).
RAY_TEST_ENV = {"RAY_AUTH_MODE": "disabled", "RAY_USAGE_STATS_ENABLED": "0"}


def _pin_ray_environment() -> None:
    if "ray" in sys.modules:  # a plugin imported it first: its settings are already read
        raise RuntimeError("ray was imported before tests/conftest.py could set its environment")
    for key in [k for k in os.environ if k.startswith("RAY_")]:
        del os.environ[key]
    os.environ.update(RAY_TEST_ENV)


_pin_ray_environment()


import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="session")
def _sb3_logs_stay_in_the_test_folder(tmp_path_factory):
    """SB3 gives a model without a logger a folder of its own, by default in the system's temp
    directory; point it into this session's tmp folder instead (tests touch nothing outside)."""
    os.environ["SB3_LOGDIR"] = str(tmp_path_factory.mktemp("sb3-logs"))
