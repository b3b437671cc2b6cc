"""The motor margins: a bracket of the verdict's change, against closed forms.

A single joint under PD (the SCARA's first joint, the others locked, no
friction, gravity along its axis: J ddq = tau_a) is linear, so its sampled
loop is exactly a linear recurrence whose spectral radius the test computes
by hand, for a delay and for a lag. The margin's bracket must fall where
that radius crosses 1 (within what a finite run can tell), and near the
continuous-time limits (the phase margin over the crossover frequency for a
delay; Routh's tau_m < kd / kp for a lag).
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import ConfigurationError, DesignWarning, RunFailed
from robust_ctrl.model.motor import JointMotor
from robust_ctrl.robots.scara import TABLE_2, load_scara
from robust_ctrl.robustness import MotorMargin, motor_margin, with_motor_value

PERIOD = 1e-3
DURATION = 10.0
#: PD on the joint: a double pole at OMEGA rad / s, damping ZETA.
OMEGA, ZETA = 10.0, 0.7
START_ERROR = 0.05  # rad
STEPS = 5


@pytest.fixture(scope="module")
def joint() -> tuple[TrackingProblem, float, float, float]:
    """The PD study on one frictionless joint, with its inertia and gains."""
    params = dataclasses.replace(TABLE_2, viscous=(0.0,) * 4, coulomb=(0.0,) * 4)
    scara = load_scara(params)
    robot = scara.locked(list(scara.model.names)[2:])
    model = robot.model
    inertia = float(pin.crba(model, model.createData(), np.zeros(1))[0, 0])
    kp, kd = inertia * OMEGA**2, 2.0 * ZETA * inertia * OMEGA
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignWarning)
        problem = TrackingProblem.for_robot(
            robot,
            control_period=PERIOD,
            duration=DURATION,
            physics_step=PERIOD,
            controllers=["pd"],
            parameters={"pd": {"kp": kp, "kd": kd}},
        )
    start = problem.reference.sample(0.0).q + START_ERROR
    spec = TrackingSpec(max_error=START_ERROR, settle_time=DURATION / 2, limits=False)
    problem = dataclasses.replace(problem, q0=start, spec=spec, effort_limits=False)
    return problem, inertia, kp, kd


def radius(quantity: str, value: float, inertia: float, kp: float, kd: float) -> float:
    """Spectral radius of the sampled loop J ddq = tau_a, tau_c = -kp q - kd dq.

    Exact over a period: the command is held, the delay d = m T + f takes
    the command of m + 1 periods ago until f and that of m periods ago
    after; the lag's torque relaxes to the held command as exp(-t / tau_m),
    integrated twice in closed form.
    """
    T = PERIOD
    gain = np.array([[kp, kd]])
    if quantity == "delay":
        whole = math.floor(value / T + 1e-9)
        part = value - whole * T

        def inputs(s):  # the state (q, dq) moved by a unit torque held s
            return np.array([s * s / 2.0, s]) / inertia

        flow = np.array([[1.0, T], [0.0, 1.0]])
        early = np.array([[1.0, T - part], [0.0, 1.0]]) @ inputs(part)
        late = inputs(T - part)
        # z = (q, dq, u_{k-1}, ..., u_{k-whole-1})
        n = 2 + whole + 1
        step = np.zeros((n, n))
        step[:2, :2] = flow
        step[:2, n - 1] += early  # u_{k-whole-1} until f
        if whole == 0:
            step[:2, :2] -= np.outer(late, gain)  # u_k = -K x_k after f
        else:
            step[:2, 2 + whole - 1] += late  # u_{k-whole}
        step[2, :2] = -gain  # the new u_{k}
        for i in range(3, n):
            step[i, i - 1] = 1.0
        return float(max(abs(np.linalg.eigvals(step))))
    tau = value
    decay = math.exp(-T / tau)
    # tau_a(t) = u + (a0 - u) exp(-t / tau): its first and second integrals
    once = tau * (1.0 - decay)
    twice = tau * (T - once)
    # z = (q, dq, a), u = -kp q - kd dq
    step = np.array(
        [
            [1.0, T, twice / inertia],
            [0.0, 1.0, once / inertia],
            [0.0, 0.0, decay],
        ]
    )
    held = np.array([T * T / 2.0 - twice, T - once, 1.0 - decay])
    held[:2] /= inertia
    step[:, :2] -= np.outer(held, gain[0])
    return float(max(abs(np.linalg.eigvals(step))))


def crossing(quantity, target, inertia, kp, kd, low=1e-4, high=1.0) -> float:
    """The value at which the radius reaches ``target`` (bisection, monotone)."""
    for _ in range(80):
        middle = math.sqrt(low * high)
        if radius(quantity, middle, inertia, kp, kd) < target:
            low = middle
        else:
            high = middle
    return math.sqrt(low * high)


def continuous_limit(quantity: str, inertia: float, kp: float, kd: float) -> float:
    """The continuous-time loop's stability limit, in s."""
    if quantity == "lag":
        # J tau s^3 + J s^2 + kd s + kp: Routh asks J kd > J tau kp
        return kd / kp
    # |kd i w + kp| = J w^2 at the crossover; the delay eats the phase margin
    w2 = (kd**2 + math.sqrt(kd**4 + 4.0 * inertia**2 * kp**2)) / (2.0 * inertia**2)
    w = math.sqrt(w2)
    return math.atan2(kd * w, kp) / w


def rerun_passes(problem: TrackingProblem, quantity: str, value: float) -> bool:
    """An independent run of the joint with ``value`` on its motor, judged."""
    field = {"lag": "time_constant", "delay": "delay"}[quantity]
    motor = JointMotor(1, **{field: value})
    study = dataclasses.replace(problem, true=problem.true.with_motor(motor))
    (outcome,) = study.run_many(["pd"])
    assert study.spec is not None
    metrics = outcome if isinstance(outcome, RunFailed) else outcome.metrics
    return study.spec.verdict(metrics).passed


@pytest.mark.parametrize("quantity", ["delay", "lag"])
def test_the_margin_brackets_where_the_sampled_loop_loses_stability(joint, quantity):
    problem, inertia, kp, kd = joint
    found = motor_margin(problem, "pd", quantity, steps=STEPS)
    assert isinstance(found, MotorMargin) and found.failing is not None
    assert 0.0 < found.margin < found.failing
    assert found.failing / found.margin <= 2.0 ** (1.0 / 2**STEPS) * (1 + 1e-12)
    # the sampled loop's own limit sits near the continuous one (the held
    # command costs about half a period of phase)
    limit = crossing(quantity, 1.0, inertia, kp, kd)
    continuous = continuous_limit(quantity, inertia, kp, kd)
    assert continuous - 2 * PERIOD < limit < continuous
    # a run that passes has its slowest mode shrunk to at most the start
    # error by the settle time; one that fails grew it over the run: the
    # values at which the radius makes a factor 1e-2 over the settle time's
    # periods and 1e2 over the run's bound the change of verdict
    settle, run = DURATION / 2 / PERIOD, DURATION / PERIOD
    surely_passes = crossing(quantity, 1e-2 ** (1 / settle), inertia, kp, kd)
    surely_fails = crossing(quantity, 1e2 ** (1 / run), inertia, kp, kd)
    assert surely_passes < limit < surely_fails < 2 * surely_passes
    assert surely_passes <= found.failing and found.margin <= surely_fails
    # every value tried below the margin passed; the two ends re-run alone
    assert all(ok for value, ok in found.tried if value <= found.margin)
    assert rerun_passes(problem, quantity, found.margin)
    assert not rerun_passes(problem, quantity, found.failing)


def test_a_spec_no_run_meets_gives_no_margin(joint):
    problem = joint[0]
    never = TrackingSpec(max_error=1e-12, settle_time=0.0, limits=False)
    found = motor_margin(problem, "pd", "delay", spec=never)
    assert (found.margin, found.failing, found.runs) == (0.0, 0.0, 1)
    assert found.tried == ((0.0, False),)
    assert found.chattering is None


def test_a_spec_every_run_meets_holds_to_the_largest_value(joint):
    problem = joint[0]
    always = TrackingSpec(max_error=1e6, settle_time=0.0, limits=False)
    largest = 4.0 * PERIOD
    found = motor_margin(problem, "pd", "lag", spec=always, largest=largest)
    assert found.failing is None and found.margin == largest
    # 0, then T / 4 doubled up to the largest: 0.25, 0.5, 1, 2, 4 periods
    assert [v for v, _ in found.tried] == pytest.approx(
        [0.0, *(PERIOD * 2.0**i for i in range(-2, 3))]
    )
    assert "holds up to 4 ms tried" in str(found)


def test_the_chattering_is_given_at_a_lag_the_window_resolves(joint):
    problem = joint[0]
    always = TrackingSpec(max_error=1e6, settle_time=0.0, limits=False)
    # 1 ms: a cutoff of 159 Hz, far above the 3.9 Hz bins of a 1 kHz log
    found = motor_margin(problem, "pd", "lag", spec=always, largest=1e-3)
    assert found.chattering is not None and found.chattering.shape == (1,)
    assert 0.0 <= found.chattering[0] <= 1.0
    # 0.1 s (stable, below the 0.14 s limit): 1.6 Hz, below two bins: not given
    slow = motor_margin(problem, "pd", "lag", spec=always, largest=0.1)
    assert slow.margin == 0.1 and slow.chattering is None


def test_with_motor_value_keeps_the_other_motor_data(joint):
    problem = joint[0]
    motor = JointMotor(1, time_constant=2e-3, resolution=0.01)
    study = dataclasses.replace(problem, true=problem.true.with_motor(motor))
    delayed = with_motor_value(study, "delay", 3e-4).true.motor
    assert delayed is not None
    assert delayed.delay.tolist() == [3e-4]
    assert delayed.time_constant.tolist() == [2e-3]
    assert delayed.resolution.tolist() == [0.01]


@pytest.mark.parametrize(
    "arguments, name",
    [
        ({"quantity": "inertia"}, "quantity"),
        ({"law": "no_such_law"}, "no_such_law"),
        ({"law": "smc_sat"}, "law 'smc_sat'"),
        ({"largest": 0.0}, "largest"),
        ({"largest": float("nan")}, "largest"),
        ({"steps": 0}, "steps"),
    ],
)
def test_bad_inputs_are_refused_by_name(joint, arguments, name):
    problem = joint[0]
    call = {"law": "pd", "quantity": "lag", **arguments}
    with pytest.raises(ConfigurationError, match=name):
        motor_margin(problem, call.pop("law"), call.pop("quantity"), **call)


def test_a_problem_without_a_spec_is_refused(joint):
    problem = dataclasses.replace(joint[0], spec=None)
    with pytest.raises(ConfigurationError, match="spec"):
        motor_margin(problem, "pd", "lag")


def test_a_negative_value_is_refused_by_name(joint):
    with pytest.raises(ConfigurationError, match="value"):
        with_motor_value(joint[0], "lag", -1e-3)
