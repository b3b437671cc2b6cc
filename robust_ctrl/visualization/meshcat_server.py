"""A Meshcat server that listens on loopback only and never outlives its owner.

meshcat 0.3.2's ``ZMQWebSocketBridge`` calls tornado's ``app.listen(port)``
with no address, so its web port listens on every interface even though it
prints 127.0.0.1. The launcher here (``python -m
robust_ctrl.visualization.meshcat_server``) binds both the ZeroMQ and the web
socket to 127.0.0.1, and exits by itself once the process that started it is
gone (a Jupyter kernel killed by a signal cannot clean up after itself).

Known meshcat 0.3.2 pitfalls avoided here: ``Visualizer.wait()`` breaks the
ZeroMQ link (never called), ``Visualizer.close()`` raises (the server is
ended by process id instead).
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from types import TracebackType

from robust_ctrl.errors import MeshcatServerError

#: Loopback address every socket of the server binds to.
LOOPBACK = "127.0.0.1"
#: First web port tried (meshcat's own default); the next free one is used.
DEFAULT_WEB_PORT = 7000
#: First ZeroMQ port tried (meshcat's own default).
DEFAULT_ZMQ_PORT = 6000
#: Ports tried above the first before giving up.
PORT_ATTEMPTS = 100
#: How often the server checks that its owner is alive, in s.
OWNER_POLL_PERIOD = 0.5
#: How long to wait for the server to report its addresses, in s.
START_TIMEOUT = 20.0


def _port_is_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((LOOPBACK, port))
        except OSError:
            return False
    return True


def _free_port(first: int) -> int:
    for port in range(first, first + PORT_ATTEMPTS):
        if _port_is_free(port):
            return port
    raise MeshcatServerError(f"no free port in [{first}, {first + PORT_ATTEMPTS})")


def _serve(web_port: int, zmq_port: int, owner: int) -> None:
    """Run the bridge in this process until the owner process exits."""
    import tornado.ioloop
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LoopbackBridge(ZMQWebSocketBridge):
        def make_app(self):
            app = super().make_app()
            listen = app.listen
            app.listen = lambda port, **kw: listen(port, address=LOOPBACK, **kw)
            return app

    bridge = LoopbackBridge(
        zmq_url=f"tcp://{LOOPBACK}:{zmq_port}", host=LOOPBACK, port=web_port
    )

    def check_owner() -> None:
        # An owner killed by a signal may linger as a zombie, which os.kill
        # still finds; its children are re-parented at once, though.
        try:
            os.kill(owner, 0)
            alive = os.getppid() == owner
        except ProcessLookupError:
            alive = False
        if not alive:
            tornado.ioloop.IOLoop.current().stop()

    tornado.ioloop.PeriodicCallback(check_owner, OWNER_POLL_PERIOD * 1000).start()
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    bridge.run()


class MeshcatServer:
    """A loopback-only Meshcat server in a child process.

    Use as a context manager, or call :meth:`close`; either ends the process
    it started (by process id). The child also exits on its own if this
    process dies.

    Args:
        web_port: First web port to try; the next free one is used.
        zmq_port: First ZeroMQ port to try.

    Attributes:
        web_url: Where a browser opens the viewer.
        zmq_url: Where ``meshcat.Visualizer(zmq_url=...)`` connects.
        web_port: The web port in use.
        requested_web_port: The port asked for (differs when it was taken).
        pid: Process id of the server.

    Raises:
        MeshcatServerError: If the server does not come up in time.
    """

    def __init__(
        self, web_port: int = DEFAULT_WEB_PORT, zmq_port: int = DEFAULT_ZMQ_PORT
    ) -> None:
        if not 0 < web_port < 65536 or not 0 < zmq_port < 65536:
            raise ValueError(f"ports must be in (0, 65536), got {web_port}, {zmq_port}")
        self.requested_web_port = web_port
        self.web_port = _free_port(web_port)
        zmq = _free_port(zmq_port)
        self._process: subprocess.Popen[str] | None = subprocess.Popen(
            [
                sys.executable,
                "-u",
                "-m",
                __name__,
                "--web-port",
                str(self.web_port),
                "--zmq-port",
                str(zmq),
                "--owner",
                str(os.getpid()),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        self.pid = self._process.pid
        self.zmq_url, self.web_url = self._read_urls()
        if self.web_port != self.requested_web_port:
            print(
                f"meshcat: port {self.requested_web_port} is taken, using "
                f"{self.web_port}: {self.web_url}",
                file=sys.stderr,
            )

    def _read_urls(self) -> tuple[str, str]:
        assert self._process is not None and self._process.stdout is not None
        deadline = time.monotonic() + START_TIMEOUT
        urls: dict[str, str] = {}
        while len(urls) < 2:
            if time.monotonic() > deadline or self._process.poll() is not None:
                self.close()
                raise MeshcatServerError("the Meshcat server did not start")
            line = self._process.stdout.readline().strip()
            key, _, value = line.partition("=")
            if key in ("zmq_url", "web_url"):
                urls[key] = value
        return urls["zmq_url"], urls["web_url"]

    @property
    def running(self) -> bool:
        """Whether the server process is alive."""
        return self._process is not None and self._process.poll() is None

    def close(self) -> None:
        """End the server process (idempotent)."""
        if self._process is None:
            return
        if self._process.poll() is None:
            os.killpg(self._process.pid, signal.SIGTERM)
            try:
                self._process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(self._process.pid, signal.SIGKILL)
                self._process.wait()
        for stream in (self._process.stdout, self._process.stderr):
            if stream is not None:
                stream.close()
        self._process = None

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()


def main(argv: Sequence[str] | None = None) -> None:
    """Entry point of the server process."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--web-port", type=int, required=True)
    parser.add_argument("--zmq-port", type=int, required=True)
    parser.add_argument("--owner", type=int, required=True)
    args = parser.parse_args(argv)
    _serve(args.web_port, args.zmq_port, args.owner)


if __name__ == "__main__":
    main()
