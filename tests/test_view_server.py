"""The meshcat server binds only where it is told (loopback by default) and reports bad ports."""

import socket

import psutil
import pytest

from crane_pin.exceptions import CranePinError
from crane_pin.view.server import MeshcatServer, ViewerError


def _listening(pid: int) -> list[tuple[str, int]]:
    return [(c.laddr.ip, c.laddr.port) for c in psutil.Process(pid).net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN]


def test_server_listens_on_loopback_only():
    with MeshcatServer() as server:
        sockets = _listening(server.pid)
        # the web/websocket port and the ZeroMQ port, nothing else, both on 127.0.0.1
        assert len(sockets) == 2, sockets
        assert {ip for ip, _ in sockets} == {"127.0.0.1"}
        assert server.port in {port for _, port in sockets}
        assert server.web_url.startswith("http://127.0.0.1:")
        assert server.zmq_url.startswith("tcp://127.0.0.1:")
    assert server.process.poll() is not None


def test_port_in_use_is_a_clear_error():
    blocker = socket.socket()
    blocker.bind(("127.0.0.1", 0))
    blocker.listen()
    port = blocker.getsockname()[1]
    try:
        with pytest.raises(ViewerError, match="already in use"):
            MeshcatServer(port=port)
    finally:
        blocker.close()


@pytest.mark.parametrize("port", [0, 70000, -1])
def test_invalid_port_number(port):
    with pytest.raises(CranePinError, match=str(port)):
        MeshcatServer(port=port)
