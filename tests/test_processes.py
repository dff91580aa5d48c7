"""Children die with their command: the meshcat server of ``crane-pin view`` ends when the process
that started it is killed by SIGINT, SIGTERM, SIGHUP or SIGKILL (no orphan keeps the port)."""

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
