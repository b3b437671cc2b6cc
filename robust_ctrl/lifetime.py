"""Child processes that never outlive their owner.

A process the toolkit starts (a campaign's pool worker, the Meshcat server)
must end when the process that started it ends in any way, ``kill -9``
included, rather than linger re-parented to init. Two mechanisms, because
neither covers every case alone:

* on Linux, ``prctl(PR_SET_PDEATHSIG)`` has the kernel signal the child the
  moment its parent dies;
* everywhere, a watch of the parent process id: re-parenting is immediate
  when the owner ends (even while it lingers as a zombie that ``os.kill``
  still finds), so ``os.getppid()`` no longer being the owner means it is
  gone.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from functools import partial

#: How often a child checks that its parent is its owner, in s (the
#: parent-death signal, or a lifeline, reports the owner's end at once; this
#: is the fallback).
OWNER_POLL_PERIOD = 0.5
#: ``PR_SET_PDEATHSIG`` of ``<linux/prctl.h>``.
_PR_SET_PDEATHSIG = 1


def owner_gone(owner: int) -> bool:
    """Whether the process ``owner`` that started this one has ended.

    Args:
        owner: Process id of the parent that started this process.
    """
    return os.getppid() != owner


def _signal_on_parent_death(signum: int) -> bool:
    """Ask the Linux kernel for ``signum`` when the parent dies; False elsewhere."""
    if not sys.platform.startswith("linux"):
        return False
    # the process's own symbols hold libc's (find_library would run a
    # subprocess, in a freshly forked worker)
    libc = ctypes.CDLL(None, use_errno=True)
    return libc.prctl(_PR_SET_PDEATHSIG, signum, 0, 0, 0) == 0


def _stat(pid: int) -> list[str] | None:
    """Fields 3 on of ``/proc/<pid>/stat`` (state first); None if unreadable.

    Raises:
        FileNotFoundError: No such process, on a system with ``/proc``.
    """
    try:
        with open(f"/proc/{pid}/stat") as handle:
            # the command name, in parentheses, may hold spaces
            return handle.read().rsplit(")", 1)[1].split()
    except FileNotFoundError:
        # illumos and NetBSD have a /proc without the stat files
        if os.path.exists("/proc/self/stat"):
            raise
    except OSError:
        pass
    return None


def start_time(pid: int) -> str | None:
    """Process ``pid``'s start time in ``/proc`` (clock ticks after boot).

    With its id it names one process: a later one may reuse the id, not the
    start time. None where there is no ``/proc`` or no such process.
    """
    try:
        fields = _stat(pid)
    except FileNotFoundError:
        return None
    return fields[19] if fields else None


def _ended(pid: int, started: str | None) -> bool:
    """Whether process ``pid``, the one that started at ``started``, has ended.

    On Linux from ``/proc`` (a zombie has ended; a start time other than
    ``started`` is a later process that reuses the id), elsewhere by
    ``os.kill(pid, 0)``.
    """
    try:
        fields = _stat(pid)
    except FileNotFoundError:
        return True
    if fields is not None:
        # "x": the dead state of kernels before 3.14
        reused = started is not None and fields[19] != started
        return fields[0] in ("Z", "X", "x") or reused
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        pass
    return False


def _watch(gone: Callable[[], bool]) -> None:
    while not gone():
        time.sleep(OWNER_POLL_PERIOD)
    # nothing of a dead owner's child is worth keeping: no clean-up
    os._exit(128 + signal.SIGKILL)


def end_with_owner(owner: int, owner_started: str | None = None) -> None:
    """End this process (as by SIGKILL) as soon as ``owner`` ends.

    Call first thing in the child (e.g. a process pool's initializer). The
    parent-death signal covers Linux; a daemon thread checking the parent
    every :data:`OWNER_POLL_PERIOD` covers the rest, and an owner that died
    before this call.

    A worker of the ``forkserver`` start method (Python 3.14's default on
    Linux) is not the owner's child but its fork server's, and the server
    outlives the owner for as long as its workers hold its pipe: the
    thread watches the owner itself, by its process id and start time.

    Args:
        owner: Process id of the process that asked for this one, read
            there (``os.getpid()`` passed down), not ``os.getppid()`` here,
            which may already be init's.
        owner_started: The owner's :func:`start_time`, read there too (read
            here, it could be a later process's that took a dead owner's
            id); None: not known.
    """
    _signal_on_parent_death(signal.SIGKILL)
    gone: Callable[[], bool] = (
        partial(owner_gone, owner)
        if os.getppid() == owner
        else partial(_ended, owner, owner_started)
    )
    # the owner may have died before the signal was asked for
    if gone():
        os._exit(128 + signal.SIGKILL)
    threading.Thread(target=_watch, args=(gone,), daemon=True).start()
