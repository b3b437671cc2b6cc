import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from robust_ctrl.robots.scara import load_scara

#: The one line the session ends with when the browser test was skipped:
#: tests/test_visualization.py looks for Debian's ``chromium`` on PATH.
BROWSER_HINT = (
    "the browser test was skipped: Debian's chromium is not on PATH; install "
    "it with `apt-get install chromium` (as root) and run the tests again"
)


def _skipped_for_the_browser(report) -> bool:
    """Whether a skip is for want of the browser (its reason names chromium)."""
    reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else ""
    return "chromium" in str(reason).lower()


def pytest_terminal_summary(terminalreporter):
    skipped = terminalreporter.stats.get("skipped", [])
    if any(_skipped_for_the_browser(report) for report in skipped):
        terminalreporter.write_line(BROWSER_HINT, yellow=True)


@pytest.fixture(scope="session")
def scara():
    return load_scara()


@pytest.fixture
def rng():
    return np.random.default_rng(20170301)


def random_states(rng, n, nq=4):
    """Configurations over the SCARA's range and velocities of a few rad/s."""
    q = rng.uniform([-2.6, -2.6, -0.42, -6.0], [2.6, 2.6, 0.0, 6.0], size=(n, nq))
    dq = rng.uniform(-3.0, 3.0, size=(n, nq))
    return q, dq


def _meshcat_processes():
    pids = set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmdline = f.read().replace(b"\0", b" ")
            with open(f"/proc/{entry}/stat") as f:
                zombie = f.read().split(")")[1].split()[0] == "Z"
        except OSError:
            continue
        if not zombie and (
            b"meshcat_server" in cmdline or b"meshcat.servers" in cmdline
        ):
            pids.add(int(entry))
    return pids


@pytest.fixture(scope="session", autouse=True)
def no_meshcat_server_outlives_the_tests():
    before = _meshcat_processes()
    yield
    deadline = time.monotonic() + 5.0
    while (left := _meshcat_processes() - before) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not left, f"meshcat server processes left running: {sorted(left)}"


def dask_processes():
    """A local Dask scheduler and one single-threaded worker, as processes.

    Returns:
        The scheduler's address and the two processes (each in its own
        session, so that a test can kill the scheduler alone).
    """
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    scheduler = subprocess.Popen(
        [
            *(sys.executable, "-m", "distributed.cli.dask_scheduler"),
            *("--host", "127.0.0.1", "--port", str(port), "--no-dashboard"),
        ],
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    worker = subprocess.Popen(
        [
            *(sys.executable, "-m", "distributed.cli.dask_worker", address),
            *("--nthreads", "1", "--nworkers", "1", "--no-dashboard"),
        ],
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    return address, scheduler, worker
