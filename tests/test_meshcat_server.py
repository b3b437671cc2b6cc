import asyncio
import os
import socket
import subprocess
import sys
import textwrap
import threading
import time
import urllib.request

import pytest
from tornado.websocket import websocket_connect

from robust_ctrl.errors import ConfigurationError, MeshcatServerError
from robust_ctrl.visualization.meshcat_server import LOOPBACK, MeshcatServer

#: The brief: a server is gone within this long of its owner's end, in s.
EXIT_BOUND = 5.0


def alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as stat:  # a zombie is gone for our purpose
            return stat.read().split(")")[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def time_to_exit(pid, timeout=10.0):
    """Seconds until ``pid`` is gone (inf if it outlives ``timeout``)."""
    start = time.monotonic()
    while alive(pid):
        if time.monotonic() - start > timeout:
            return float("inf")
        time.sleep(0.01)
    return time.monotonic() - start


def listening_ports(pid):
    listening = subprocess.run(
        ["ss", "-ltnpH"], capture_output=True, text=True, check=True
    ).stdout
    return [line.split()[3] for line in listening.splitlines() if f"pid={pid}," in line]


def owner_process(body=""):
    """A Python process that starts a server, prints its pid, runs ``body``."""
    code = textwrap.dedent(
        """
        import os, sys, time
        from robust_ctrl.visualization.meshcat_server import MeshcatServer
        server = MeshcatServer()
        print(server.pid, flush=True)
        """
    ) + textwrap.dedent(body)
    owner = subprocess.Popen(
        [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE
    )
    pid = int(owner.stdout.readline())
    assert alive(pid)
    return owner, pid


def test_server_listens_on_loopback_only():
    with MeshcatServer() as server:
        ours = listening_ports(server.pid)
        assert len(ours) == 2  # ZeroMQ and web
        for address in ours:
            assert address.startswith(f"{LOOPBACK}:"), address
        assert server.web_url.startswith(f"http://{LOOPBACK}:{server.web_port}/")
        with urllib.request.urlopen(server.web_url, timeout=10) as page:
            assert b"MeshCat" in page.read()


def test_taken_port_moves_to_the_next_free_one(capsys):
    blocker = socket.socket()
    blocker.bind((LOOPBACK, 0))
    blocker.listen()
    taken = blocker.getsockname()[1]
    try:
        with MeshcatServer(web_port=taken) as server:
            assert server.web_port > taken
            assert (
                f"port {taken} is taken, using {server.web_port}"
                in capsys.readouterr().err
            )
    finally:
        blocker.close()


def test_servers_started_at_the_same_moment_get_distinct_ports():
    count = 5
    start = threading.Barrier(count)
    servers, errors = [], []

    def launch():
        start.wait()
        try:
            servers.append(MeshcatServer())
        except Exception as error:  # reported below
            errors.append(error)

    threads = [threading.Thread(target=launch) for _ in range(count)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    try:
        assert not errors, errors
        assert len({s.web_port for s in servers}) == count
        assert len({s.zmq_url for s in servers}) == count
        for server in servers:
            # each server really holds the two ports it reports
            ours = set(listening_ports(server.pid))
            zmq_port = server.zmq_url.rsplit(":", 1)[1]
            assert ours == {
                f"{LOOPBACK}:{server.web_port}",
                f"{LOOPBACK}:{zmq_port}",
            }
    finally:
        for server in servers:
            server.close()


def _consecutive_listeners(count):
    for first in range(20000, 40000, 97):
        sockets = []
        try:
            for port in range(first, first + count):
                blocker = socket.socket()
                sockets.append(blocker)
                blocker.bind((LOOPBACK, port))
                blocker.listen()
        except OSError:
            for blocker in sockets:
                blocker.close()
            continue
        return first, sockets
    raise RuntimeError("no run of free ports")


def test_every_port_taken_raises_naming_the_ports_and_the_os_error():
    first, blockers = _consecutive_listeners(3)
    try:
        with pytest.raises(MeshcatServerError) as raised:
            MeshcatServer(web_port=first, zmq_port=first + 1000, port_attempts=3)
    finally:
        for blocker in blockers:
            blocker.close()
    message = str(raised.value)
    assert f"no free web port on {LOOPBACK}: tried {first}..{first + 2}" in message
    assert "Address already in use" in message


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"web_port": 7010, "zmq_port": 7010}, "web_port and zmq_port must differ"),
        ({"web_port": 0}, "web_port must be in 1..65535, got 0"),
        ({"zmq_port": 65536}, "zmq_port must be in 1..65535, got 65536"),
        ({"web_port": "7000"}, "web_port must be an int in 1..65535, got '7000'"),
        ({"zmq_port": 6000.0}, "zmq_port must be an int"),
        ({"web_port": True}, "web_port must be an int"),
        ({"port_attempts": 0}, "port_attempts must be >= 1"),
    ],
)
def test_bad_ports_are_configuration_errors(kwargs, message):
    with pytest.raises(ConfigurationError, match=message):
        MeshcatServer(**kwargs)


def test_close_ends_the_server_process():
    server = MeshcatServer()
    pid = server.pid
    server.close()
    server.close()
    assert not server.running
    assert time_to_exit(pid) < EXIT_BOUND


def test_server_exits_when_its_owner_is_killed():
    owner, pid = owner_process("time.sleep(600)\n")
    owner.kill()
    owner.wait()
    elapsed = time_to_exit(pid)
    print(f"owner SIGKILL -> server exit: {elapsed:.3f} s")
    assert elapsed < EXIT_BOUND


def test_server_exits_when_its_owner_exits_without_closing_it():
    owner, pid = owner_process("sys.stdin.readline()\nos._exit(0)\n")
    owner.communicate(b"\n")
    elapsed = time_to_exit(pid)
    print(f"owner exit -> server exit: {elapsed:.3f} s")
    assert elapsed < EXIT_BOUND


def test_server_exits_when_a_forked_child_keeps_its_lifeline_open():
    # the fork inherits the lifeline's write end: only the parent poll sees the end
    owner, pid = owner_process(
        "child = os.fork()\n"
        "if child == 0:\n    time.sleep(60)\n    os._exit(0)\n"
        "print(child, flush=True)\ntime.sleep(600)\n"
    )
    child = int(owner.stdout.readline())
    try:
        owner.kill()
        owner.wait()
        elapsed = time_to_exit(pid)
        print(f"owner SIGKILL, fork alive -> server exit: {elapsed:.3f} s")
        assert elapsed < EXIT_BOUND
    finally:
        os.kill(child, 9)


@pytest.mark.parametrize("now", [False, True], ids=["graceful", "immediate"])
def test_server_exits_when_its_jupyter_kernel_shuts_down(now):
    jupyter_client = pytest.importorskip("jupyter_client")
    manager = jupyter_client.KernelManager(kernel_name="python3")
    manager.start_kernel()
    client = manager.client()
    client.start_channels()
    try:
        client.wait_for_ready(timeout=60)
        output = []
        client.execute_interactive(
            "from robust_ctrl.visualization.meshcat_server import MeshcatServer\n"
            "server = MeshcatServer()\nprint(server.pid)\n",
            output_hook=output.append,
            timeout=60,
        )
        streams = [m["content"]["text"] for m in output if m["msg_type"] == "stream"]
        pid = int(streams[-1].split()[-1])
        kernel = manager.provisioner.process.pid
        assert alive(pid)
        manager.shutdown_kernel(now=now)
        assert not alive(kernel)
        elapsed = time_to_exit(pid)
        print(f"kernel shutdown (now={now}) -> server exit: {elapsed:.3f} s")
        assert elapsed < EXIT_BOUND
    finally:
        client.stop_channels()
        if manager.has_kernel:
            manager.shutdown_kernel(now=True)


def test_server_keeps_serving_after_many_browser_connections():
    # meshcat prints two lines per connection; on a pipe nobody reads they
    # filled it after ~417 connections and froze the server (owner checks too)
    async def churn(url, count):
        for _ in range(count):
            connection = await asyncio.wait_for(websocket_connect(url), 5.0)
            connection.close()

    with MeshcatServer() as server:
        url = server.web_url.replace("http://", "ws://").replace("/static/", "/")
        asyncio.run(churn(url, 600))
        with urllib.request.urlopen(server.web_url, timeout=5) as page:
            assert b"MeshCat" in page.read()
