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


def _watch(owner: int) -> None:
    while not owner_gone(owner):
        time.sleep(OWNER_POLL_PERIOD)
    # nothing of a dead owner's child is worth keeping: no clean-up
    os._exit(128 + signal.SIGKILL)


def end_with_owner(owner: int) -> None:
    """End this process (as by SIGKILL) as soon as ``owner`` ends.

    Call first thing in the child (e.g. a process pool's initializer). The
    parent-death signal covers Linux; a daemon thread checking the parent
    every :data:`OWNER_POLL_PERIOD` covers the rest, and an owner that died
    before this call.

    Args:
        owner: Process id of the parent, read in the parent
            (``os.getpid()`` passed down), not ``os.getppid()`` here, which
            may already be init's.
    """
    _signal_on_parent_death(signal.SIGKILL)
    # the owner may have died before the signal was asked for
    if owner_gone(owner):
        os._exit(128 + signal.SIGKILL)
    threading.Thread(target=_watch, args=(owner,), daemon=True).start()
