"""What the declared motors can follow: a law's switching, bandwidth and phase.

A motor with lag time constant tau_m follows torque up to its bandwidth
f_m = 1 / (2 pi tau_m) Hz; a delay d costs w d rad of phase at w rad / s.
The design (:class:`~robust_ctrl.design.basis.DesignBasis`) keeps the
largest lag and delay of the declared set; :func:`motor_findings` compares
each law's gains with them:

* a relay (sgn) switches as fast as the rate lets it, up to 1 / (2 T) Hz;
  a law with a boundary layer moves its fastest held mode at
  lambda = zoh / T rad / s (boundary layer included);
* a designed law's closed loop has the bandwidth w it reached per joint;
* the PD part's double pole at -w (kd = 2 w M, kp = w^2 M) crosses over at
  w_c = w sqrt(2 + sqrt 5) with phase margin atan(2 sqrt(2 + sqrt 5)),
  76.3 degrees; the motor takes w_c d + atan(w_c tau_m) of it.

A finding is a sentence with the numbers, for a
:class:`~robust_ctrl.errors.DesignWarning`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Protocol

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.controllers.registry import Parameters, registration
from robust_ctrl.design.basis import DesignBasis
from robust_ctrl.model.nominal import NominalModel

#: Crossover of the PD part's loop over its double-pole bandwidth w:
#: |(2 w s + w^2) / s^2| = 1 at s = j w sqrt(2 + sqrt 5).
CROSSOVER_RATIO = math.sqrt(2.0 + math.sqrt(5.0))
#: That loop's phase margin, in rad: atan(2 w_c / w), 76.3 degrees.
PHASE_MARGIN = math.atan(2.0 * CROSSOVER_RATIO)
#: Share of :data:`PHASE_MARGIN` the motor may take before the design warns.
PHASE_SHARE = 0.5
#: How far past the motor's bandwidth a rate must be to count as beyond it:
#: the design's own target T lambda = 1 lands a held mode on 1 / T to
#: rounding, which a lag tau_m = T must not be warned of.
BEYOND = 1.01


class _Law(Protocol):
    """What :func:`motor_findings` reads of a law's report."""

    @property
    def parameters(self) -> Parameters: ...
    @property
    def reached(self) -> FloatArray: ...
    @property
    def zoh(self) -> float: ...
    @property
    def zoh_joint(self) -> int: ...
    @property
    def zoh_term(self) -> str: ...


def motor_bandwidth(lag: FloatArray) -> FloatArray:
    """1 / (2 pi tau_m) per joint, in Hz; inf where there is no lag."""
    with np.errstate(divide="ignore"):
        return np.where(lag > 0.0, 1.0 / (2.0 * np.pi * lag), np.inf)


def motor_phase(bandwidth: FloatArray, lag: FloatArray, delay: FloatArray):
    """The phase the motor takes at the PD loop's crossover, per joint, in rad.

    Args:
        bandwidth: The loop's double-pole bandwidth w, shape (nv,), rad / s.
        lag: tau_m, shape (nv,), in s.
        delay: d, shape (nv,), in s.

    Returns:
        (delay part w_c d, lag part atan(w_c tau_m)), each shape (nv,).
    """
    crossover = CROSSOVER_RATIO * bandwidth
    return crossover * delay, np.arctan(crossover * lag)


def motor_findings(basis: DesignBasis, laws: Mapping[str, _Law]) -> list[str]:
    """Where the laws ask more than the declared motors can follow.

    Args:
        basis: The design basis (its ``motor_lag`` and ``motor_delay``).
        laws: Per controller key, its report (gains, reached bandwidth in
            rad / s, held mode ``zoh`` = T lambda and its joint).

    Returns:
        One sentence per law and kind (switching, bandwidth, phase); none
        when the set declares no lag and no delay.
    """
    lag, delay = basis.motor_lag, basis.motor_delay
    if not (np.any(lag > 0.0) or np.any(delay > 0.0)):
        return []
    names = basis.nominal.dof_names
    period = basis.control_period
    follows = motor_bandwidth(lag)
    found = []
    for name, law in laws.items():
        if np.any(lag > 0.0):
            controller = registration(name).build(
                NominalModel(basis.nominal), law.parameters
            )
            if getattr(controller, "switching", None) == "sign":
                rate = 1.0 / (2.0 * period)
                slow = [j for j in range(basis.nv) if rate > BEYOND * follows[j]]
                if slow:
                    found.append(
                        f"{name} switches its relay up to 1/(2T) = {rate:.4g} Hz, "
                        "beyond the declared motor bandwidth 1/(2 pi tau_m) of "
                        + ", ".join(f"{names[j]} ({follows[j]:.4g} Hz)" for j in slow)
                        + ": the motor filters the switching (chattering on "
                        "hardware); use a boundary layer or a slower rate"
                    )
            else:
                mode = law.zoh / period / (2.0 * np.pi)
                j = law.zoh_joint
                if mode > BEYOND * follows[j]:
                    way = (
                        "widen the boundary layer"
                        if law.zoh_term == "layer"
                        else "lower the bandwidth"
                    )
                    found.append(
                        f"{name}'s fastest held mode ({law.zoh_term} term), "
                        f"{mode:.4g} Hz on {names[j]}, is beyond its declared "
                        f"motor bandwidth 1/(2 pi tau_m) = {follows[j]:.4g} Hz: "
                        f"{way}"
                    )
            reached = np.asarray(law.reached) / (2.0 * np.pi)
            beyond = [j for j in range(basis.nv) if reached[j] > BEYOND * follows[j]]
            if beyond:
                found.append(
                    f"{name}'s closed-loop bandwidth is beyond the declared motor "
                    "bandwidth 1/(2 pi tau_m) on "
                    + ", ".join(
                        f"{names[j]} ({reached[j]:.4g} Hz > {follows[j]:.4g} Hz)"
                        for j in beyond
                    )
                    + ": lower the bandwidth"
                )
        reached_rad = np.asarray(law.reached)
        known = np.isfinite(reached_rad)
        delay_part, lag_part = motor_phase(
            np.where(known, reached_rad, 0.0), lag, delay
        )
        eaten = [
            j
            for j in range(basis.nv)
            if delay_part[j] + lag_part[j] > PHASE_SHARE * PHASE_MARGIN
        ]
        if eaten:
            margin = math.degrees(PHASE_MARGIN)
            found.append(
                f"{name}'s loop crosses over where the declared motor takes more "
                f"than {100 * PHASE_SHARE:g} % of its {margin:.3g} deg phase "
                "margin: "
                + ", ".join(
                    f"{names[j]} {math.degrees(delay_part[j] + lag_part[j]):.3g} "
                    f"deg (delay {math.degrees(delay_part[j]):.3g}, lag "
                    f"{math.degrees(lag_part[j]):.3g}) at "
                    f"{CROSSOVER_RATIO * reached_rad[j]:.4g} rad/s"
                    for j in eaten
                )
                + ": lower the bandwidth or declare a faster motor"
            )
    return found
