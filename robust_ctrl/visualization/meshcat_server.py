"""A Meshcat server that listens on loopback only and never outlives its owner.

meshcat 0.3.2's ``ZMQWebSocketBridge`` calls tornado's ``app.listen(port)``
with no address, so its web port listens on every interface even though it
prints 127.0.0.1. The launcher here (``python -m
robust_ctrl.visualization.meshcat_server``) binds both the ZeroMQ and the web
socket to 127.0.0.1.

Ports: the server process itself binds, trying ``first, first + 1, ...`` and
moving on only when a port is in use (``EADDRINUSE``), so two servers started
at the same moment cannot race between "this port looks free" and the bind.
Any other bind error ends the start with that error.

Lifetime: the owner holds the write end of a pipe (the *lifeline*) whose read
end only the server has; when the owner ends in any way (closed, killed by
SIGKILL, a Jupyter kernel shut down), the kernel closes the write end and the
server sees end-of-file at once. A copy of the write end inherited by a
process forked from the owner (``os.fork``, a ``fork`` process pool) keeps the
pipe open, so the server also polls its parent process id. The server's
output goes to a file, never to a pipe nobody reads: meshcat prints a line per
browser connection and a traceback per failed websocket write, and a full
pipe would freeze the server's event loop, owner checks included.

Known meshcat 0.3.2 pitfalls avoided here: ``Visualizer.wait()`` breaks the
ZeroMQ link (never called), ``Visualizer.close()`` raises (the server is
ended by process id instead).
"""

from __future__ import annotations

import argparse
import errno
import os
import selectors
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from types import TracebackType
from typing import IO, Any, NoReturn, TypeVar

from robust_ctrl.errors import ConfigurationError, MeshcatServerError
from robust_ctrl.lifetime import OWNER_POLL_PERIOD, owner_gone

#: Loopback address every socket of the server binds to.
LOOPBACK = "127.0.0.1"
#: First web port tried (meshcat's own default); the next free one is used.
DEFAULT_WEB_PORT = 7000
#: First ZeroMQ port tried (meshcat's own default).
DEFAULT_ZMQ_PORT = 6000
#: Ports tried from the first one before giving up.
PORT_ATTEMPTS = 100
#: How long to wait for the server to report its addresses, in s.
START_TIMEOUT = 20.0

_Bound = TypeVar("_Bound")


def _check_port(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigurationError(
            f"{name} must be an int in 1..65535, got {value!r} ({type(value).__name__})"
        )
    if not 1 <= value <= 65535:
        raise ConfigurationError(f"{name} must be in 1..65535, got {value}")
    return value


def _ports(first: int, attempts: int) -> range:
    return range(first, min(first + attempts, 65536))


def _bind_first_free(
    what: str, bind: Callable[[int], _Bound], first: int, attempts: int
) -> tuple[_Bound, int]:
    """Bind the first port from ``first`` not in use; other errors propagate.

    Raises:
        MeshcatServerError: If every port tried is in use (names the range
            and the last OS error).
    """
    import zmq

    ports = _ports(first, attempts)
    last: Exception | None = None
    for port in ports:
        try:
            return bind(port), port
        except (OSError, zmq.ZMQError) as error:
            if error.errno != errno.EADDRINUSE:
                raise
            last = error
    raise MeshcatServerError(
        f"no free {what} port on {LOOPBACK}: tried {ports.start}..{ports.stop - 1} "
        f"({len(ports)} ports); last error: {last}"
    )


def _serve(
    web_port: int, zmq_port: int, attempts: int, owner: int, lifeline: int
) -> None:
    """Bind, report the addresses, and serve until the owner process ends."""
    import tornado.ioloop
    from meshcat.servers.tree import SceneTree
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LoopbackBridge(ZMQWebSocketBridge):
        # Mirrors ZMQWebSocketBridge.__init__ of meshcat 0.3.2 without its
        # TLS and ngrok branches, binding every socket to loopback with retries.
        def __init__(self) -> None:
            self.host = LOOPBACK
            self.websocket_pool: set[Any] = set()
            self.app = self.make_app()
            self.ioloop = tornado.ioloop.IOLoop.current()
            (self.zmq_socket, self.zmq_stream, self.zmq_url), _ = _bind_first_free(
                "ZeroMQ",
                lambda port: self.setup_zmq(f"tcp://{LOOPBACK}:{port}"),
                zmq_port,
                attempts,
            )
            _, self.fileserver_port = _bind_first_free(
                "web",
                lambda port: self.app.listen(port, address=LOOPBACK),
                web_port,
                attempts,
            )
            self.web_url = f"http://{LOOPBACK}:{self.fileserver_port}/static/"
            self.tree = SceneTree()

    try:
        bridge = LoopbackBridge()
    except Exception as error:  # reported to the owner, which raises it
        print(f"error={type(error).__name__}: {error}", flush=True)
        sys.exit(1)
    loop = tornado.ioloop.IOLoop.current()

    def lifeline_event(fd: int, events: int) -> None:
        if not os.read(fd, 1):  # end of file: the owner is gone
            loop.stop()

    def check_parent() -> None:
        if owner_gone(owner):
            loop.stop()

    loop.add_handler(lifeline, lifeline_event, loop.READ | loop.ERROR)
    tornado.ioloop.PeriodicCallback(check_parent, OWNER_POLL_PERIOD * 1000).start()
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    # From here on, stdout goes to the log file like stderr (see module doc).
    os.dup2(2, 1)
    check_parent()
    bridge.run()


class MeshcatServer:
    """A loopback-only Meshcat server in a child process.

    Use as a context manager, or call :meth:`close`; either ends the process
    it started (by process id). The child also exits on its own, within
    milliseconds, once this process ends in any way.

    Args:
        web_port: First web port to try, 1..65535; the next free one is used.
        zmq_port: First ZeroMQ port to try, 1..65535; differs from web_port.
        port_attempts: How many ports to try from each first one; >= 1.

    Attributes:
        web_url: Where a browser opens the viewer.
        zmq_url: Where ``meshcat.Visualizer(zmq_url=...)`` connects.
        web_port: The web port in use.
        requested_web_port: The port asked for (differs when it was taken).
        pid: Process id of the server.

    Raises:
        ConfigurationError: If a port is not an int in 1..65535, the two are
            equal, or port_attempts < 1.
        MeshcatServerError: If every port tried is in use (the message names
            the ports and the last OS error), another bind error occurs, or
            the server does not come up within ``START_TIMEOUT``.
    """

    def __init__(
        self,
        web_port: int = DEFAULT_WEB_PORT,
        zmq_port: int = DEFAULT_ZMQ_PORT,
        port_attempts: int = PORT_ATTEMPTS,
    ) -> None:
        self._process: subprocess.Popen[bytes] | None = None
        self._lifeline: int | None = None
        self._log: IO[bytes] | None = None
        _check_port("web_port", web_port)
        _check_port("zmq_port", zmq_port)
        if web_port == zmq_port:
            raise ConfigurationError(
                f"web_port and zmq_port must differ, both are {web_port}"
            )
        if isinstance(port_attempts, bool) or not isinstance(port_attempts, int):
            raise ConfigurationError(
                f"port_attempts must be an int >= 1, got {port_attempts!r}"
            )
        if port_attempts < 1:
            raise ConfigurationError(f"port_attempts must be >= 1, got {port_attempts}")
        self.requested_web_port = web_port
        self._log = tempfile.TemporaryFile(prefix="meshcat-server-")
        read_end, self._lifeline = os.pipe()
        try:
            self._process = subprocess.Popen(
                [
                    sys.executable,
                    "-u",
                    "-m",
                    __name__,
                    *("--web-port", str(web_port), "--zmq-port", str(zmq_port)),
                    *("--attempts", str(port_attempts), "--owner", str(os.getpid())),
                    *("--lifeline", str(read_end)),
                ],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=self._log,
                pass_fds=(read_end,),
                start_new_session=True,
            )
        except BaseException:
            self.close()
            raise
        finally:
            os.close(read_end)
        self.pid = self._process.pid
        try:
            self.zmq_url, self.web_url = self._read_urls()
        except BaseException:
            # Ctrl-C in the wait, or a failed start: never leave it running
            self.close()
            raise
        self.web_port = int(self.web_url.split(":")[2].split("/")[0])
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
        pending = b""
        with selectors.DefaultSelector() as selector:
            selector.register(self._process.stdout, selectors.EVENT_READ)
            while len(urls) < 2:
                left = deadline - time.monotonic()
                chunk = (
                    os.read(self._process.stdout.fileno(), 4096)
                    if left > 0 and selector.select(left)
                    else None
                )
                if not chunk:
                    self._fail(
                        f"the Meshcat server did not start within {START_TIMEOUT:g} s"
                        if chunk is None
                        else "the Meshcat server exited while starting"
                    )
                *lines, pending = (pending + chunk).split(b"\n")
                for line in lines:
                    key, _, value = line.decode().strip().partition("=")
                    if key == "error":
                        self._fail(value)
                    if key in ("zmq_url", "web_url"):
                        urls[key] = value
        self._process.stdout.close()
        return urls["zmq_url"], urls["web_url"]

    def _fail(self, reason: str) -> NoReturn:
        log = b""
        if self._log is not None:
            self._log.seek(0)
            log = self._log.read()[-2000:]
        self.close()
        detail = f"\nserver output:\n{log.decode(errors='replace')}" if log else ""
        raise MeshcatServerError(f"{reason}{detail}")

    @property
    def running(self) -> bool:
        """Whether the server process is alive."""
        return self._process is not None and self._process.poll() is None

    def close(self) -> None:
        """End the server process (idempotent)."""
        if self._lifeline is not None:
            os.close(self._lifeline)
            self._lifeline = None
        if self._process is not None:
            if self._process.poll() is None:
                os.killpg(self._process.pid, signal.SIGTERM)
                try:
                    self._process.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    os.killpg(self._process.pid, signal.SIGKILL)
                    self._process.wait()
            if self._process.stdout is not None:
                self._process.stdout.close()
            self._process = None
        if self._log is not None:
            self._log.close()
            self._log = None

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
        if hasattr(self, "_process"):
            self.close()


def main(argv: Sequence[str] | None = None) -> None:
    """Entry point of the server process."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--web-port", type=int, required=True)
    parser.add_argument("--zmq-port", type=int, required=True)
    parser.add_argument("--attempts", type=int, required=True)
    parser.add_argument("--owner", type=int, required=True)
    parser.add_argument("--lifeline", type=int, required=True)
    args = parser.parse_args(argv)
    _serve(args.web_port, args.zmq_port, args.attempts, args.owner, args.lifeline)


if __name__ == "__main__":
    main()
