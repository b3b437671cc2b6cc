"""How a run is carried out and what it leaves behind.

The physics of a batch (:mod:`.physics`: the Python and native engines, one
fixed step in :mod:`.fixed_step`, the automatic step in :mod:`.auto_step` and
its friction events in :mod:`.friction_events`, a motor's torque in
:mod:`.motor_step`), the sensor (:mod:`.sensor`), the run options
(:mod:`.options`), the log and its summary (:mod:`.log`), the metrics
(:mod:`.metrics`, IAE of eq. 71 and the chattering fraction among them) and
what a run must achieve (:mod:`.spec`).
"""

from robust_ctrl.engine.log import RunSummary, SimulationLog, SubstepCounts
from robust_ctrl.engine.metrics import (
    TrackingMetrics,
    chattering_fraction,
    integral_absolute_error,
)
from robust_ctrl.engine.options import RunOptions
from robust_ctrl.engine.sensor import Sensor
from robust_ctrl.engine.spec import TrackingSpec, Verdict, default_spec

__all__ = [
    "RunOptions",
    "RunSummary",
    "Sensor",
    "SimulationLog",
    "SubstepCounts",
    "TrackingMetrics",
    "TrackingSpec",
    "Verdict",
    "chattering_fraction",
    "default_spec",
    "integral_absolute_error",
]
