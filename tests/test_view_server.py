"""The meshcat server binds only where it is told (loopback by default) and reports bad ports."""

import socket
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor

import psutil
import pytest

from crane_pin.exceptions import CranePinError
from crane_pin.view.server import MeshcatServer, ViewerError


def _listening(pid: int) -> list[tuple[str, int]]:
    return [(c.laddr.ip, c.laddr.port) for c in psutil.Process(pid).net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN]


def _port_in_use_is_refused() -> None:
    blocker = socket.socket()
    blocker.bind(("127.0.0.1", 0))
    blocker.listen()
    port = blocker.getsockname()[1]
    try:
        with pytest.raises(ViewerError, match="already in use"):
            MeshcatServer(port=port)
    finally:
        blocker.close()


@pytest.fixture(scope="module")
def starts() -> Iterator[dict[str, Future]]:
    """The two server starts of the tests below, side by side in threads: each waits 3-4 s on
    its child's imports (another interpreter, so the second core)."""
    with ThreadPoolExecutor(2) as pool:
        futures = {"loopback": pool.submit(MeshcatServer),
                   "port in use": pool.submit(_port_in_use_is_refused)}
        try:
            yield futures
        finally:
            if not futures["loopback"].exception():
                futures["loopback"].result().close()


def test_server_listens_on_loopback_only(starts):
    with starts["loopback"].result() as server:
        sockets = _listening(server.pid)
        # the web/websocket port and the ZeroMQ port, nothing else, both on 127.0.0.1
        assert len(sockets) == 2, sockets
        assert {ip for ip, _ in sockets} == {"127.0.0.1"}
        assert server.port in {port for _, port in sockets}
        assert server.web_url.startswith("http://127.0.0.1:")
        assert server.zmq_url.startswith("tcp://127.0.0.1:")
    assert server.process.poll() is not None


def test_port_in_use_is_a_clear_error(starts):
    starts["port in use"].result()


@pytest.mark.parametrize("port", [0, 70000, -1])
def test_invalid_port_number(port):
    with pytest.raises(CranePinError, match=str(port)):
        MeshcatServer(port=port)
