"""The Ray backend on a cluster of two nodes: a worker node lost mid-sweep costs nothing but time.

The cluster is ``ray.cluster_utils.Cluster`` (Ray's multi-node cluster on one machine, for tests):
a head node without CPUs, so that every run goes to a worker node, and worker nodes added and
killed (all their processes, SIGKILL) by the test. Everything Ray writes, its
``ray_current_cluster`` file included, stays in the test's tmp folder (``RAY_TMPDIR``); the
process's ``RAY_*`` variables are those of ``tests/conftest.py``.
"""

from __future__ import annotations

import json
import threading
import time

import pytest

ray = pytest.importorskip("ray", reason="the Ray backend needs the ray extra (spalp-rl[ray])")

from ray.cluster_utils import Cluster  # noqa: E402

from spalp.experiments import toy  # noqa: E402, F401
from spalp.experiments.config import sweep_config  # noqa: E402
from spalp.experiments.ray_backend import SYSTEM_RETRIES, _finish, _task  # noqa: E402
from spalp.experiments.runs import RESUMABLE_KINDS, RUN_KINDS, register_run_kind  # noqa: E402
from spalp.experiments.sweep import run_sweep  # noqa: E402
from test_sweep_ray import _assert_same  # noqa: E402

pytestmark = pytest.mark.ray

# Two ALP-GMM runs of about half a second each: long enough to be killed mid-run.
SWEEP = {"kind": "toy", "length": 4000, "seeds": [0, 1], "teachers": ["alp-gmm"]}


@pytest.fixture(scope="module")
def head(tmp_path_factory):
    """``(cluster, folder)``: the head node (0 CPUs) of a cluster of this module's own, with this
    process's driver connected to it; ``folder`` is the nodes' ``TMPDIR`` and Ray's."""
    assert not ray.is_initialized()
    base = tmp_path_factory.mktemp("rn")  # short: Ray's socket paths must stay < 108 bytes
    env = pytest.MonkeyPatch()
    env.setenv("RAY_TMPDIR", str(base))  # Ray's session files and ray_current_cluster
    env.setenv("TMPDIR", str(base))  # the worker nodes' temporary run directories
    cluster = Cluster(
        initialize_head=True, head_node_args={"num_cpus": 0, "include_dashboard": False},
        enable_token_auth=False,
    )  # fmt: skip
    try:
        ray.init(address=cluster.address, log_to_driver=False, configure_logging=False)
        yield cluster, base
    finally:
        ray.shutdown()
        cluster.shutdown()
        env.undo()


@pytest.fixture(scope="module")
def local_reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "sweep"
    assert run_sweep(sweep_config(SWEEP).specs, out, jobs=1, progress=False).ok
    return out


@pytest.mark.parametrize("transfer", ["return", "shared"])
def test_a_lost_worker_node_is_retried_to_the_results_of_a_local_sweep(
    head, local_reference, tmp_path, transfer
):
    cluster, base = head
    specs = sweep_config(SWEEP).specs
    # A run is in flight on the node once its config.json is written (in the shared run
    # directory, or for "return" in a temporary directory of the node; a killed node's stay).
    out = tmp_path / "sweep"
    if transfer == "shared":
        started, pattern = out / "runs", "*/*/seed*/config.json"
    else:
        started, pattern = base, "spalp-run-*/run/config.json"
    earlier = set(started.glob(pattern))
    node = cluster.add_node(num_cpus=1)
    done = {}

    def sweep() -> None:
        done["result"] = run_sweep(
            specs, out, backend="ray", progress=False, ray_options={"transfer": transfer}
        )

    thread = threading.Thread(target=sweep, daemon=True)
    thread.start()
    deadline = time.monotonic() + 60
    while not set(started.glob(pattern)) - earlier:
        assert thread.is_alive() and time.monotonic() < deadline, "no run started on the node"
        time.sleep(0.005)
    cluster.remove_node(node, allow_graceful=False)  # the node dies, its run with it
    assert not list(out.rglob("summary.json")), "the node died after its run, not during it"
    spare = cluster.add_node(num_cpus=1)  # where Ray runs the lost task again
    try:
        thread.join(timeout=120)
        assert not thread.is_alive(), "the sweep did not finish after the node was lost"
    finally:
        cluster.remove_node(spare)
    result = done["result"]
    assert result.ok, result.failures
    assert len(result.summaries) == 2 and not list(out.rglob("failed.json"))
    _assert_same(out, local_reference)


class _Lost:
    """Stands in for the ``ray`` module: ``get`` raises what Ray raises for a lost task."""

    exceptions = ray.exceptions

    def __init__(self, exc: BaseException) -> None:
        self.exc = exc

    def get(self, ref):
        raise self.exc


@pytest.mark.parametrize(
    "exc",
    [
        ray.exceptions.NodeDiedError("node 1 died"),
        ray.exceptions.WorkerCrashedError(),
        ray.exceptions.ObjectLostError("ab" * 14, None, ""),
        ray.exceptions.OwnerDiedError("ab" * 14, None, ""),
    ],
    ids=lambda e: type(e).__name__,
)
def test_a_system_failure_past_the_retries_leaves_the_run_unfinished(tmp_path, exc):
    """After Ray's retries: reported as a system failure, no failed.json (a plain rerun
    redoes the run), nothing written into the run directory."""
    run_dir = tmp_path / "runs" / "e" / "t" / "seed0"
    error = _finish(_Lost(exc), None, run_dir, "return", tmp_path, SYSTEM_RETRIES)
    assert error.startswith("system failure, not an error of the run")
    assert type(exc).__name__ in error and "still failing after 3 retries" in error
    assert "rerunning the same sweep retries it (no --retry-failed needed)" in error
    assert not run_dir.exists()


def test_a_task_error_is_not_a_system_failure(tmp_path):
    """A ``RayTaskError`` wraps what the task raised: not retried, reported as before."""
    cause = ModuleNotFoundError("No module named 'spalp'")
    exc = ray.exceptions.RayTaskError("_task", "Traceback ...", cause)
    error = _finish(_Lost(exc), None, tmp_path / "r", "shared", tmp_path, SYSTEM_RETRIES)
    assert error.startswith("Ray task failed:") and "system failure" not in error


@pytest.fixture
def exiting_kind():
    """A run kind whose run is stopped from outside (``SystemExit``, as a SIGTERM in Ray)."""

    @register_run_kind("test-exit")
    def _exit(spec, run_dir, *, progress):
        raise SystemExit(1)

    try:
        yield "test-exit"
    finally:
        RUN_KINDS.pop("test-exit")
        RESUMABLE_KINDS.discard("test-exit")


def test_a_stopped_shared_task_leaves_no_failed_json(exiting_kind, tmp_path):
    """A worker stopped mid-run is Ray's to retry: its run is unfinished, not failed."""
    spec = sweep_config({**SWEEP, "seeds": [0]}).specs[0].to_dict()
    spec["kind"] = exiting_kind
    run_dir = tmp_path / "run"
    with pytest.raises(SystemExit):
        _task(spec, str(run_dir), None)
    assert (run_dir / "config.json").is_file() and not (run_dir / "failed.json").exists()
    assert json.loads((run_dir / "config.json").read_text())["kind"] == exiting_kind
