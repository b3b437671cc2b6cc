"""The analysis of designed laws: reports, zero-order hold, bounds, Lyapunov.

:class:`DesignReport` (:mod:`.report`), the zero-order-hold stability of a
law and a period (:mod:`.zoh`), a centre pose proposed for a refused
reference (:mod:`.feasibility`), the bounds of |rho| and of the model
mismatch along a reference (:mod:`.bounds`), what the declared motors can
follow of a law (:mod:`.motor`) and the Lyapunov functions of eq. (28) and
(46) along a log (:mod:`.lyapunov`).
"""

from robust_ctrl.analysis.bounds import mismatch_along_reference, rho_along_reference
from robust_ctrl.analysis.lyapunov import adaptive_lyapunov, sliding_lyapunov
from robust_ctrl.analysis.motor import motor_bandwidth, motor_findings, motor_phase
from robust_ctrl.analysis.report import DesignReport
from robust_ctrl.analysis.zoh import (
    check_control_period,
    held_mode,
    largest_stable_period,
    zoh_limit,
)

__all__ = [
    "DesignReport",
    "adaptive_lyapunov",
    "check_control_period",
    "held_mode",
    "largest_stable_period",
    "mismatch_along_reference",
    "motor_bandwidth",
    "motor_findings",
    "motor_phase",
    "rho_along_reference",
    "sliding_lyapunov",
    "zoh_limit",
]
