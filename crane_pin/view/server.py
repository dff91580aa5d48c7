"""A meshcat server that listens on the loopback interface only.

meshcat 0.3.2's ``ZMQWebSocketBridge`` binds its ZeroMQ socket to the host it is given but calls
``tornado.web.Application.listen(port)`` without an address, so the web page and the websocket
listen on *all* interfaces while the printed URL says 127.0.0.1. :class:`LoopbackBridge` binds
both sockets to one explicit address (``127.0.0.1`` unless the user passes another one), and
:class:`MeshcatServer` runs it in a child process (``python -m crane_pin.view.server``), the way
meshcat itself does, so the tornado event loop never competes with the caller's thread.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import errno
import io
import os
import signal
import socket
import subprocess
import sys
import time

import zmq
from meshcat.servers.tree import SceneTree, walk
from meshcat.servers.zmqserver import ZMQWebSocketBridge
from tornado.httpserver import HTTPServer
from tornado.ioloop import IOLoop
from tornado.netutil import bind_sockets

from crane_pin.children import die_with_parent
from crane_pin.exceptions import CranePinError

LOOPBACK = "127.0.0.1"


class ViewerError(CranePinError, OSError):
    """The 3-D viewer cannot start or be reached (port in use, server died, bad address)."""


def _check_port(port: int | None, what: str) -> None:
    if port is not None and not 0 < port < 65536:
        raise ViewerError(f"{what} port {port}: must be in 1..65535")


class LoopbackBridge(ZMQWebSocketBridge):
    """meshcat's ZMQ ↔ websocket bridge with every socket bound to ``host``.

    The parent ``__init__`` listens on all interfaces; this one does what it does for plain HTTP
    (no ssl, no ngrok) with explicit addresses. Port 0 lets the OS pick a free port.
    """

    def __init__(self, host: str = LOOPBACK, port: int = 0, zmq_port: int = 0) -> None:
        self.host = host
        self.websocket_pool = set()
        self.app = self.make_app()
        self.ioloop = IOLoop.current()
        sockets = bind_sockets(port, address=host, family=socket.AF_INET)
        self.zmq_socket, self.zmq_stream, _ = self.setup_zmq(
            f"tcp://{host}:{zmq_port}" if zmq_port else f"tcp://{host}:*")
        # a wildcard port is known only after bind
        self.zmq_url = self.zmq_socket.getsockopt_string(zmq.LAST_ENDPOINT)
        self.http_server = HTTPServer(self.app)
        self.http_server.add_sockets(sockets)
        self.fileserver_port = sockets[0].getsockname()[1]
        self.web_url = f"http://{host}:{self.fileserver_port}/static/"
        self.tree = SceneTree()

    def send_scene(self, websocket) -> None:
        # meshcat sends the tree depth-first, so an animation stored at the root would reach a
        # late-connecting browser before the objects it animates; send animations last
        nodes = list(walk(self.tree))
        for node in nodes:
            if node.object is not None:
                websocket.write_message(node.object, binary=True)
            for p in node.properties:
                websocket.write_message(p, binary=True)
            if node.transform is not None:
                websocket.write_message(node.transform, binary=True)
        for node in nodes:
            if node.animation is not None:
                websocket.write_message(node.animation, binary=True)


class MeshcatServer:
    """A loopback meshcat server in a child process.

    Parameters
    ----------
    host : str
        Address to bind the web page, websocket and ZeroMQ socket to; loopback by default.
        Anything else must be passed explicitly by the user.
    port : int, optional
        Web/websocket port; a free one is picked when omitted. A port in use raises
        :class:`ViewerError`.
    zmq_port : int, optional
        ZeroMQ port the Python side sends drawing commands to; free one when omitted.
    timeout : float
        Seconds to wait for the child to report its URLs [s].

    Use as a context manager, or call :meth:`close`; the child is also killed at interpreter exit,
    and ends by itself when this process dies in any other way (a signal, SIGKILL included).
    """

    def __init__(self, host: str = LOOPBACK, port: int | None = None,
                 zmq_port: int | None = None, timeout: float = 20.0) -> None:
        _check_port(port, "web")
        _check_port(zmq_port, "zmq")
        self.host = host
        args = [sys.executable, "-u", "-m", "crane_pin.view.server", "--host", host,
                "--port", str(port or 0), "--zmq-port", str(zmq_port or 0),
                "--parent", str(os.getpid())]
        self.process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True, start_new_session=True)
        atexit.register(self.close)
        self.zmq_url, self.web_url = self._read_urls(timeout)

    def _read_urls(self, timeout: float) -> tuple[str, str]:
        deadline = time.monotonic() + timeout
        found: dict[str, str] = {}
        while len(found) < 2:
            line = self.process.stdout.readline()
            if not line:
                err = self.process.stderr.read().strip().splitlines()
                self.close()
                raise ViewerError(f"meshcat server on {self.host} did not start: "
                                  f"{err[-1] if err else 'exited without a message'}")
            key, sep, value = line.strip().partition("=")
            if sep and key in ("zmq_url", "web_url"):
                found[key] = value
            if time.monotonic() > deadline:
                self.close()
                raise ViewerError(f"meshcat server on {self.host} did not start in {timeout} s")
        return found["zmq_url"], found["web_url"]

    @property
    def pid(self) -> int:
        return self.process.pid

    @property
    def port(self) -> int:
        """The web/websocket port [-]."""
        return int(self.web_url.rstrip("/").rsplit(":", 1)[1].split("/")[0])

    def visualizer(self):
        """A ``meshcat.Visualizer`` connected to this server."""
        import meshcat

        # meshcat prints the URL on stdout; the caller decides what to print
        with contextlib.redirect_stdout(io.StringIO()):
            return meshcat.Visualizer(zmq_url=self.zmq_url)

    def close(self) -> None:
        """Stop the child process (idempotent)."""
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        for stream in (self.process.stdout, self.process.stderr):
            if stream and not stream.closed:
                stream.close()
        atexit.unregister(self.close)

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "running" if self.process.poll() is None else "stopped"
        return f"MeshcatServer(web_url={self.web_url!r}, zmq_url={self.zmq_url!r}, {state})"


def _exit_with_parent(parent: int) -> None:
    """End this server when the command that started it ends, however it ends (SIGINT, SIGTERM,
    SIGHUP or SIGKILL of the parent): the kernel's parent-death signal on Linux, and a watchdog
    thread that polls the parent's pid everywhere (it started the server in a new session, so a
    terminal's signals do not reach it directly)."""
    import threading

    die_with_parent(signal.SIGTERM, parent)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(0)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def main(argv: list[str] | None = None) -> int:
    """Child-process entry point: bind, print ``zmq_url=`` and ``web_url=``, serve forever."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default=LOOPBACK)
    parser.add_argument("--port", type=int, default=0)
    parser.add_argument("--zmq-port", type=int, default=0)
    parser.add_argument("--parent", type=int, default=None,
                        help="PID of the command that started this server: exit with it.")
    ns = parser.parse_args(argv)
    if ns.parent is not None:
        _exit_with_parent(ns.parent)
    try:
        bridge = LoopbackBridge(ns.host, ns.port, ns.zmq_port)
    except OSError as exc:
        # zmq.ZMQError is an OSError too; both report EADDRINUSE
        if exc.errno == errno.EADDRINUSE:
            print(f"port already in use on {ns.host} (asked for web port {ns.port or 'any'}, "
                  f"zmq port {ns.zmq_port or 'any'})", file=sys.stderr)
        else:
            print(f"cannot bind to {ns.host}: {exc}", file=sys.stderr)
        return 1
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}")
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
