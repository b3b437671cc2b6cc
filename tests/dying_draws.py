"""Draws for :func:`robust_ctrl.campaign.pool.run_draws` whose worker dies.

A module of its own, so that workers started by spawn or forkserver (which
import a task rather than inherit it) find it too.
"""

import os
import signal
from dataclasses import dataclass


@dataclass(frozen=True)
class Draw:
    index: int


def dies_at_draw_0(draw):
    """Draw 0 SIGKILLs its own worker at once; the others give a row."""
    if draw.index == 0:
        os.kill(os.getpid(), signal.SIGKILL)
    return [{"draw": draw.index, "message": None}]


def failed_rows(draw, why):
    return [{"draw": draw.index, "message": why}]


#: What every start method gives for three draws, no retry (a draw a break
#: took down runs again).
BLAMED = [
    {"draw": 0, "message": "worker died: signal 9"},
    {"draw": 1, "message": None},
    {"draw": 2, "message": None},
]
