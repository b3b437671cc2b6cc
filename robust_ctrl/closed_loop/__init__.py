"""The closed loop: the simulator, the tracking problem, the online controller.

:func:`simulate` and :func:`simulate_many` (:mod:`.simulation`, walked by
:mod:`.batch` with the checks of :mod:`.inputs` and the groups of
:mod:`.lanes`), :class:`TrackingProblem` (:mod:`.problem`: an arm, its true
plant, a reference, the designed laws), :class:`OnlineController`
(:mod:`.online`: a law inside your own loop) and the tracking benchmark of
one arm (:mod:`.track`).
"""

from robust_ctrl.closed_loop.batch import Outcome
from robust_ctrl.closed_loop.inputs import instants_of
from robust_ctrl.closed_loop.online import OnlineController
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.simulation import simulate, simulate_many
from robust_ctrl.closed_loop.track import (
    run_track,
    settled_task_error,
    task_space_error,
)

__all__ = [
    "OnlineController",
    "Outcome",
    "TrackingProblem",
    "instants_of",
    "run_track",
    "settled_task_error",
    "simulate",
    "simulate_many",
    "task_space_error",
]
