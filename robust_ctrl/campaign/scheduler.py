"""Dask schedulers: their addresses, and connecting to one with a deadline.

A campaign runs on a Dask cluster through the executor of the client
:func:`connect_scheduler` returns (``client.get_executor()``, passed to
:func:`~robust_ctrl.campaign.montecarlo.run_campaign`).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import re
import socket
from typing import TYPE_CHECKING, Any

from robust_ctrl.errors import ConfigurationError
from robust_ctrl.outputs import require

if TYPE_CHECKING:
    from distributed import Client

#: How long to wait for a Dask scheduler unless told, in s: to answer when
#: connecting, and to come back once lost in the middle of a search.
SCHEDULER_TIMEOUT = 5.0

_ADDRESS = re.compile(
    r"(?:(?P<scheme>tcp|tls)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(?P<port>\d+)"
)


def parse_scheduler_address(address: str) -> str:
    """``tcp://host:port``, ``tls://host:port`` or ``host:port`` as a full address.

    Args:
        address: The scheduler's address; the scheme is tcp when omitted.

    Returns:
        ``scheme://host:port``.

    Raises:
        ConfigurationError: If it is not of that form or the port is not in
            [1, 65535].
    """
    match = _ADDRESS.fullmatch(address.strip()) if isinstance(address, str) else None
    if match is None:
        raise ConfigurationError(
            f"scheduler: {address!r} is not an address of the form tcp://host:port, "
            "tls://host:port or host:port"
        )
    port = int(match["port"])
    if not 1 <= port <= 65535:
        raise ConfigurationError(
            f"scheduler: port {port} of {address!r} is not in [1, 65535]"
        )
    return f"{match['scheme'] or 'tcp'}://{match['host']}:{port}"


async def _identity(address: str, timeout: float) -> object:
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def _run_probe(address: str, timeout: float) -> Any:
    """The far end's identity, asked on a private event loop.

    Inside a running loop (a Jupyter kernel) ``asyncio.run`` refuses to
    start, so the probe then runs on a thread of its own.
    """

    def probe() -> Any:
        # a margin over distributed's own connect timeout, so that its error
        # (a refused connection, say) arrives rather than a bare timeout
        margin = timeout + 1.0
        return asyncio.run(asyncio.wait_for(_identity(address, timeout), margin))

    try:
        asyncio.get_running_loop()
    except RuntimeError:
        return probe()
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as thread:
        return thread.submit(probe).result()


def _check_listening(address: str, timeout: float) -> None:
    """Open a plain TCP connection first, to name why it cannot be reached.

    distributed retries a refused connection until its timeout and then
    says only that it timed out; a refused or unresolvable address fails
    here at once, with the reason.
    """
    host, port = address.split("://", 1)[1].rsplit(":", 1)
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout):
            pass
    except ConnectionRefusedError:
        raise ConfigurationError(
            f"scheduler: cannot reach {address}: connection refused, nothing "
            f"listens on port {port} of {host} (is the Dask scheduler running?)"
        ) from None
    except TimeoutError:
        raise ConfigurationError(
            f"scheduler: no answer from {address} within {timeout:g} s"
        ) from None
    except OSError as error:
        raise ConfigurationError(
            f"scheduler: cannot reach {address}: {error.strerror or error}"
        ) from None


def connect_scheduler(address: str, timeout: float = SCHEDULER_TIMEOUT) -> Client:
    """A Dask client of the scheduler at ``address``, or a clear error in time.

    The scheduler is asked who it is first, under a hard ``timeout``: a
    port where something else listens (and says nothing, or something
    else) fails then, where ``distributed.Client`` alone would wait forever.

    Args:
        address: ``tcp://host:port``, ``tls://host:port`` or ``host:port``.
        timeout: Longest wait for the scheduler's answer, in s; > 0.

    Returns:
        The connected client; close it when done. Run a campaign on it with
        ``run_campaign(..., executor=client.get_executor())``.

    Raises:
        ConfigurationError: If ``distributed`` is missing, the address is
            malformed, or no Dask scheduler answers there within ``timeout``.
    """
    full = parse_scheduler_address(address)
    if not (isinstance(timeout, int | float) and 0.0 < timeout < float("inf")):
        raise ConfigurationError(f"timeout must be finite and > 0 s, got {timeout!r}")
    require("distributed", "dask", "scheduler")
    from distributed import Client

    _check_listening(full, timeout)
    try:
        identity = _run_probe(full, timeout)
    except (OSError, asyncio.TimeoutError) as error:
        reason = str(error) or "nothing answered"
        raise ConfigurationError(
            f"scheduler: cannot reach {full} within {timeout:g} s: {reason}"
        ) from error
    except Exception as error:
        # anything it sends that is not distributed's protocol lands here
        raise ConfigurationError(
            f"scheduler: cannot reach {full}: what answers is not a Dask "
            f"scheduler ({type(error).__name__})"
        ) from error
    if not (isinstance(identity, dict) and identity.get("type") == "Scheduler"):
        raise ConfigurationError(
            f"scheduler: cannot reach {full}: what answers is not a Dask scheduler"
        )
    try:
        return Client(full, timeout=timeout)
    except (OSError, asyncio.TimeoutError) as error:
        raise ConfigurationError(
            f"scheduler: cannot reach {full} within {timeout:g} s: {error}"
        ) from error
