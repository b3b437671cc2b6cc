"""Margins in the motor: the largest torque lag and delay a law still holds.

Not in the paper, whose torque reaches the joint at once. :func:`motor_margin`
gives the true arm's joints all one motor lag (or one delay) and finds, by
doubling then bisection, the largest value at which the law's run still
meets the spec (the problem's, the design's default unless told). Between
two values the verdict is assumed to change once: the margin is the largest
passing value found and the smallest failing one is reported beside it, so a
reader sees how tight the bracket is. The law's gains stay those designed
for the ideal motor, as a user who does not know the motor would have them.

Beside each lag margin, the chattering of the run at the margin: the share of
the commanded torque's power above the motor's bandwidth 1 / (2 pi tau_m)
over the last second (:func:`~robust_ctrl.engine.metrics.chattering_fraction`),
the part of the command the motor cannot follow.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from robust_ctrl._validation import FloatArray, as_count, as_positive
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.engine.metrics import chattering_fraction
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import ConfigurationError, RunFailed
from robust_ctrl.model.motor import JointMotor

MotorQuantity = Literal["lag", "delay"]
#: The JointMotor field each quantity sets.
FIELDS = {"lag": "time_constant", "delay": "delay"}
#: Bisection steps after the bracket is found: the bracket's ends then
#: differ by a factor 2^(1 / 2^steps) (about 2 % for 5).
DEFAULT_STEPS = 5
#: Largest value tried, in control periods, unless told.
DEFAULT_LARGEST_PERIODS = 200.0
#: The last seconds whose torque the chattering reads.
CHATTERING_WINDOW = 1.0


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
        chattering: At the margin lag, per joint (nv,): the share of the
            commanded torque's power above 1 / (2 pi margin) over the last
            second; None for a delay or a zero margin.
    """

    law: str
    quantity: str
    margin: float
    failing: float | None
    largest: float
    runs: int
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
    """
    true = problem.true
    motor = true.motor if true.motor is not None else JointMotor.ideal(true.nv)
    values = np.full(true.nv, value)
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
        problem: The study, its true arm the one whose motor varies.
        law: A controller key (``controller_names()``).
        quantity: ``"lag"`` or ``"delay"``.
        spec: The spec; the problem's (the design's default) when None.
        largest: Largest value tried, in s, > 0;
            :data:`DEFAULT_LARGEST_PERIODS` control periods when None.
        steps: Bisection steps once a failing value is found, >= 1.

    Returns:
        The margin, the bracket and the chattering at the margin.

    Raises:
        ConfigurationError: On an unknown quantity, a problem without a spec,
            a non-positive ``largest`` or ``steps`` < 1.
    """
    if quantity not in FIELDS:
        raise ConfigurationError(
            f"quantity must be one of {sorted(FIELDS)}, got {quantity!r}"
        )
    spec = problem.spec if spec is None else spec
    if spec is None:
        raise ConfigurationError(
            "this problem has no spec: pass spec=TrackingSpec(...)"
        )
    steps = as_count("steps", steps)
    period = problem.options.control_period
    largest = (
        DEFAULT_LARGEST_PERIODS * period
        if largest is None
        else as_positive("largest", largest)
    )
    runs = 0
    logs: dict[float, SimulationLog] = {}

    def holds(value: float) -> bool:
        nonlocal runs
        runs += 1
        study = with_motor_value(problem, quantity, value)
        (outcome,) = study.run_many([law], record="full")
        if isinstance(outcome, RunFailed):
            return False
        assert isinstance(outcome, SimulationLog)
        logs[value] = outcome
        return study.verdict(outcome, spec).passed

    if not holds(0.0):
        return MotorMargin(law, quantity, 0.0, 0.0, largest, runs, None)
    passing, failing = 0.0, None
    value = min(period / 4.0, largest)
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
            # geometric once the bracket has a passing end above 0
            middle = math.sqrt(passing * failing) if passing > 0.0 else 0.5 * failing
            if holds(middle):
                passing = middle
            else:
                failing = middle
    chattering = None
    if quantity == "lag" and passing > 0.0:
        log = logs[passing]
        chattering = chattering_fraction(
            log.t, log.tau, 1.0 / (2.0 * math.pi * passing), CHATTERING_WINDOW
        )
    return MotorMargin(law, quantity, passing, failing, largest, runs, chattering)
