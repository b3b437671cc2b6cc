"""Margins in the motor: the largest torque lag and delay a law still holds.

Not in the paper, whose torque reaches the joint at once. :func:`motor_margin`
gives the true arm's joints all one motor lag (or one delay) and finds the
largest value at which the law's run still meets the spec (the problem's,
the design's default unless told): from the ideal motor, it doubles from a
quarter of the control period until a run fails (or ``largest`` passes),
then bisects the bracket geometrically. The law's gains stay those designed
for the ideal motor, as a user who does not know the motor would have them.

What it assumes: the verdict changes once, from pass to fail, as the value
grows. What it guarantees without that assumption: every value it tried
below ``margin`` passed, the run at ``margin`` passed and the run at
``failing`` failed (:attr:`MotorMargin.tried` lists them all). A failing
window narrower than a doubling step below the first failure found (a lag
that breaks a law at 3 ms and not at 4 ms) is not seen; a lag that filters
a switching law's chattering can make the verdict non-monotone near 0, which
the runs at 0 and at each doubling step show in :attr:`MotorMargin.tried`.

Beside each lag margin, the chattering of the run at the margin: the share of
the commanded torque's power above the motor's bandwidth 1 / (2 pi tau_m)
over the last second (:func:`~robust_ctrl.engine.metrics.chattering_fraction`),
the part of the command the motor cannot follow. Welch's segments of
:data:`~robust_ctrl.engine.metrics.WELCH_SEGMENT` samples resolve
fs / WELCH_SEGMENT Hz; below :data:`RESOLVED_BINS` bins of it the slow
tracking torque leaks above the cutoff, so no chattering is given there.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from robust_ctrl._validation import FloatArray, as_count, as_positive
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.registry import registration
from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.engine.metrics import WELCH_SEGMENT, chattering_fraction
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import ConfigurationError, RunFailed
from robust_ctrl.model.motor import JointMotor

MotorQuantity = Literal["lag", "delay"]
#: The JointMotor field each quantity sets.
FIELDS = {"lag": "time_constant", "delay": "delay"}
#: Bisection steps after the bracket is found: the bracket's ends then
#: differ by a factor 2^(1 / 2^steps) (about 2 % for 5).
DEFAULT_STEPS = 5
#: Largest value tried unless told, as a fraction of the run's duration: a
#: lag or delay of a tenth of the run leaves the settled window only a few
#: of its own lengths, and no law this toolkit designs holds it.
DEFAULT_LARGEST_FRACTION = 0.1
#: The first value tried after the ideal motor, in control periods.
FIRST_PERIODS = 0.25
#: The last seconds whose torque the chattering reads.
CHATTERING_WINDOW = 1.0
#: Smallest cutoff the chattering is given at, in Welch bins: a Hann
#: segment's main lobe is 2 bins wide on each side, so below that the
#: tracking torque's own power reads as above the cutoff.
RESOLVED_BINS = 2.0


@dataclass(frozen=True)
class MotorMargin:
    """A law's margin in one motor quantity.

    Attributes:
        law: The controller key.
        quantity: ``"lag"`` (time constant tau_m) or ``"delay"``.
        margin: Largest value whose run met the spec, in s (0: none did,
            not even the ideal motor's).
        failing: Smallest value whose run broke it, in s; None when none did
            up to ``largest``.
        largest: Largest value the search would try, in s.
        runs: Simulations made.
        tried: Every value tried, in order, with its verdict: (s, passed).
        chattering: At the margin lag, per joint (nv,): the share of the
            commanded torque's power above 1 / (2 pi margin) over the last
            second; None for a delay, a zero margin, or a cutoff below
            :data:`RESOLVED_BINS` Welch bins.
    """

    law: str
    quantity: str
    margin: float
    failing: float | None
    largest: float
    runs: int
    tried: tuple[tuple[float, bool], ...]
    chattering: FloatArray | None

    def __str__(self) -> str:
        """``lag margin 4.1 ms (fails at 4.2 ms)``, in ms."""
        upper = (
            f"holds up to {1e3 * self.largest:.3g} ms tried"
            if self.failing is None
            else f"fails at {1e3 * self.failing:.3g} ms"
        )
        return f"{self.quantity} margin {1e3 * self.margin:.3g} ms ({upper})"


def with_motor_value(
    problem: TrackingProblem, quantity: MotorQuantity, value: float
) -> TrackingProblem:
    """``problem`` whose true arm has ``value`` s of lag (or delay) on every joint.

    The arm's other motor data (its resolution, the other quantity) are kept.

    Raises:
        ConfigurationError: On an unknown quantity or a value that is not a
            finite number >= 0.
    """
    _check_quantity(quantity)
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
        raise ConfigurationError(f"value must be a finite time >= 0 s, got {value!r}")
    true = problem.true
    motor = true.motor if true.motor is not None else JointMotor.ideal(true.nv)
    values = np.full(true.nv, float(value))
    changed = (
        dataclasses.replace(motor, time_constant=values)
        if quantity == "lag"
        else dataclasses.replace(motor, delay=values)
    )
    return dataclasses.replace(problem, true=true.with_motor(changed))


def motor_margin(
    problem: TrackingProblem,
    law: str,
    quantity: MotorQuantity,
    *,
    spec: TrackingSpec | None = None,
    largest: float | None = None,
    steps: int = DEFAULT_STEPS,
) -> MotorMargin:
    """The largest motor lag (or delay) at which ``law`` still meets ``spec``.

    Args:
        problem: The study, its true arm the one whose motor varies (its
            other motor data kept).
        law: A controller key (``controller_names()``) the problem designed.
        quantity: ``"lag"`` or ``"delay"``.
        spec: The spec; the problem's when None.
        largest: Largest value tried, in s, > 0;
            :data:`DEFAULT_LARGEST_FRACTION` of the duration when None.
        steps: Bisection steps once a failing value is found, >= 1: the
            bracket ends within a factor 2^(1 / 2^steps).

    Returns:
        The margin, the bracket, the values tried and the chattering at the
        margin.

    Raises:
        ConfigurationError: On an unknown quantity or law, a problem
            without a spec and none given, a ``largest`` that is not > 0,
            or ``steps`` < 1.
    """
    _check_quantity(quantity)
    registration(law)
    if law not in problem.design.laws:
        raise ConfigurationError(
            f"law {law!r} was not designed by this problem; it has "
            f"{sorted(problem.design.laws)}"
        )
    steps = as_count("steps", steps)
    largest = (
        DEFAULT_LARGEST_FRACTION * problem.duration
        if largest is None
        else as_positive("largest", largest)
    )
    if spec is not None:
        # the runs measure their settled error from the spec's settle time
        problem = dataclasses.replace(problem, spec=spec)
    spec = problem.spec
    if spec is None:
        raise ConfigurationError(
            "this problem has no spec: pass spec=TrackingSpec(...)"
        )
    tried: list[tuple[float, bool]] = []
    kept: dict[float, SimulationLog] = {}

    def holds(value: float) -> bool:
        study = with_motor_value(problem, quantity, value)
        (outcome,) = study.run_many([law], record="full")
        passed = not isinstance(outcome, RunFailed) and study.verdict(outcome).passed
        tried.append((value, passed))
        if passed and isinstance(outcome, SimulationLog):
            # only the largest passing run's log is read afterwards
            kept.clear()
            kept[value] = outcome
        return passed

    if not holds(0.0):
        return MotorMargin(law, quantity, 0.0, 0.0, largest, 1, tuple(tried), None)
    passing, failing = 0.0, None
    value = min(FIRST_PERIODS * problem.options.control_period, largest)
    while failing is None:
        if holds(value):
            passing = value
            if value >= largest:
                break
            value = min(2.0 * value, largest)
        else:
            failing = value
    if failing is not None:
        for _ in range(steps):
            # halves toward 0 until a value passes, then geometric
            middle = math.sqrt(passing * failing) if passing > 0.0 else 0.5 * failing
            if holds(middle):
                passing = middle
            else:
                failing = middle
    chattering = None
    if quantity == "lag" and passing > 0.0:
        chattering = lag_chattering(kept[passing], passing)
    return MotorMargin(
        law, quantity, passing, failing, largest, len(tried), tuple(tried), chattering
    )


def lag_chattering(log: SimulationLog, lag: float) -> FloatArray | None:
    """The commanded torque's share above 1 / (2 pi ``lag``), per joint (nv,).

    Over the last :data:`CHATTERING_WINDOW` s of ``log``; None when the
    cutoff is below :data:`RESOLVED_BINS` Welch bins of the log's rate (or
    at or above its Nyquist frequency, where nothing is above it).

    Raises:
        ConfigurationError: If ``lag`` is not > 0.
    """
    lag = as_positive("lag", lag)
    cutoff = 1.0 / (2.0 * math.pi * lag)
    rate = 1.0 / float(log.t[1] - log.t[0])
    samples = min(WELCH_SEGMENT, round(CHATTERING_WINDOW * rate) + 1)
    if cutoff < RESOLVED_BINS * rate / samples or cutoff >= 0.5 * rate:
        return None
    return chattering_fraction(log.t, log.tau, cutoff, CHATTERING_WINDOW)


def _check_quantity(quantity: str) -> None:
    if quantity not in FIELDS:
        raise ConfigurationError(
            f"quantity must be one of {sorted(FIELDS)}, got {quantity!r}"
        )
