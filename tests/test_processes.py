"""Children die with their command: the meshcat server of ``crane-pin view`` and the workers of a
sweep's LocalCluster end when the process that started them is killed (SIGINT, SIGTERM, SIGHUP,
SIGKILL): no orphan keeps a port or a core."""

import os
import signal
import subprocess
import sys
import time

import psutil
import pytest

PARENT = """
import sys, time
from crane_pin.view.server import MeshcatServer
server = MeshcatServer()
print(server.pid, flush=True)
time.sleep(600)
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGKILL])
def test_meshcat_server_dies_with_its_parent(sig):
    parent = subprocess.Popen([sys.executable, "-c", PARENT], stdout=subprocess.PIPE, text=True)
    try:
        child = psutil.Process(int(parent.stdout.readline()))
        assert child.is_running()
        os.kill(parent.pid, sig)
        parent.wait(30)
        deadline = time.monotonic() + 15
        while child.is_running() and child.status() != psutil.STATUS_ZOMBIE:
            assert time.monotonic() < deadline, f"meshcat server survived {sig.name}"
            time.sleep(0.1)
    finally:
        if parent.poll() is None:
            parent.kill()


CLUSTER = """
import time
from crane_pin.sweep.runner import dask_client
with dask_client(workers=1) as client:
    print("up", flush=True)
    time.sleep(600)
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_local_cluster_workers_die_with_the_sweep(sig):
    parent = subprocess.Popen([sys.executable, "-c", CLUSTER], stdout=subprocess.PIPE, text=True)
    try:
        assert parent.stdout.readline().strip() == "up"
        children = psutil.Process(parent.pid).children(recursive=True)
        assert children
        os.kill(parent.pid, sig)
        parent.wait(30)
        deadline = time.monotonic() + 20
        while any(c.is_running() and c.status() != psutil.STATUS_ZOMBIE for c in children):
            assert time.monotonic() < deadline, f"dask worker survived {sig.name}"
            time.sleep(0.2)
    finally:
        if parent.poll() is None:
            parent.kill()
