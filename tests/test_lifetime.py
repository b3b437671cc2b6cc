"""How a child tells that the process that owns it has ended (robust_ctrl.lifetime).

A forkserver's worker is not its owner's child, so it watches the owner by
process id and start time; these are checked on real processes: this one,
a zombie child and a reaped one.
"""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from robust_ctrl.lifetime import _ended, start_time

linux = pytest.mark.skipif(
    not os.path.exists("/proc/self/stat"), reason="needs /proc/<pid>/stat"
)


@linux
def test_a_running_process_with_its_own_start_time_has_not_ended():
    me = os.getpid()
    assert start_time(me) is not None
    assert not _ended(me, start_time(me))


@linux
def test_the_same_id_with_another_start_time_is_a_later_process():
    me = os.getpid()
    assert _ended(me, str(int(start_time(me)) - 1))
    # an owner whose start time is not known is told by its id alone
    assert not _ended(me, None)


@linux
def test_a_zombie_has_ended_and_so_has_a_reaped_child():
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    started = start_time(child.pid)
    deadline = time.monotonic() + 30.0
    stat = Path(f"/proc/{child.pid}/stat")
    while stat.read_text().rsplit(")", 1)[1].split()[0] != "Z":
        assert time.monotonic() < deadline, "the child never ended"
        time.sleep(0.01)
    assert _ended(child.pid, started)
    child.wait()
    assert _ended(child.pid, started)
    assert start_time(child.pid) is None
