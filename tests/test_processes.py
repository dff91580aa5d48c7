"""Children die with their command: the meshcat server of ``crane-pin view`` and the workers of a
sweep's LocalCluster end when the process that started them is killed (SIGINT, SIGTERM, SIGHUP,
SIGKILL): no orphan keeps a port or a core."""

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator

import psutil
import pytest

PARENT = """
import sys, time
from crane_pin.view.server import MeshcatServer
server = MeshcatServer()
print(server.pid, flush=True)
time.sleep(600)
"""


SIGNALS = [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGKILL]


def _start(script: str, signals: list[signal.Signals], at_once: int) -> Iterator[dict]:
    """One parent per signal running ``script``, started ``at_once`` at a time (each pays 3-7 s
    CPU of imports, so a pair keeps both cores busy where four would queue, and a parent's own
    start-up deadline, 20 s for the meshcat server, stays as far off as for one alone); the
    first line each prints, by signal; every parent is killed at the end."""
    parents: dict[signal.Signals, subprocess.Popen] = {}
    lines: dict[signal.Signals, str] = {}
    try:
        for k in range(0, len(signals), at_once):
            wave = {sig: subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                                          text=True) for sig in signals[k:k + at_once]}
            parents.update(wave)
            lines.update({sig: p.stdout.readline().strip() for sig, p in wave.items()})
        yield {sig: (parents[sig], lines[sig]) for sig in signals}
    finally:
        for p in parents.values():
            if p.poll() is None:
                p.kill()
                p.wait()


@pytest.fixture(scope="module")
def meshcat_parents() -> Iterator[dict]:
    """The four parents of the meshcat test, started together (test time 37 -> 18 s)."""
    yield from _start(PARENT, SIGNALS, at_once=2)


@pytest.mark.parametrize("sig", SIGNALS)
def test_meshcat_server_dies_with_its_parent(sig, meshcat_parents):
    parent, line = meshcat_parents[sig]
    child = psutil.Process(int(line))
    assert child.is_running()
    os.kill(parent.pid, sig)
    parent.wait(30)
    deadline = time.monotonic() + 15
    while child.is_running() and child.status() != psutil.STATUS_ZOMBIE:
        assert time.monotonic() < deadline, f"meshcat server survived {sig.name}"
        time.sleep(0.1)


CLUSTER = """
import time
from crane_pin.sweep.runner import dask_client
with dask_client(workers=1) as client:
    print("up", flush=True)
    time.sleep(600)
"""

CLUSTER_SIGNALS = [signal.SIGTERM, signal.SIGKILL]


@pytest.fixture(scope="module")
def cluster_parents() -> Iterator[dict]:
    """The two sweeps of the cluster test, started together."""
    yield from _start(CLUSTER, CLUSTER_SIGNALS, at_once=2)


@pytest.mark.parametrize("sig", CLUSTER_SIGNALS)
def test_local_cluster_workers_die_with_the_sweep(sig, cluster_parents):
    parent, line = cluster_parents[sig]
    assert line == "up"
    children = psutil.Process(parent.pid).children(recursive=True)
    assert children
    os.kill(parent.pid, sig)
    parent.wait(30)
    deadline = time.monotonic() + 20
    while any(c.is_running() and c.status() != psutil.STATUS_ZOMBIE for c in children):
        assert time.monotonic() < deadline, f"dask worker survived {sig.name}"
        time.sleep(0.2)
