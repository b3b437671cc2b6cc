"""Coulomb friction events of the automatic step, stiction and Stribeck friction.

The reference is independent of the engine: scipy's ``solve_ivp`` (DOP853,
rtol 1e-12) on Pinocchio's CRBA and NLE, with terminal events for velocity
reversals and for a stuck joint's needed torque leaving its band, and its own
active-set sticking (``benchmarks/friction_reference.py``, shared with the
full audit in ``benchmarks/friction_events.py``). Every period of a run is
integrated by it from the run's own state at the period's start under the
same held torque; the largest gap at the period's end must be within the
step's tolerance. Beside it: closed forms (a joint held at rest needs exactly
the torque that is not gravity's; the Stribeck curve), and the other engine.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from benchmarks.friction_reference import (
    DQ_TOL,
    PERIOD,
    Q_TOL,
    ReferencePlant,
    audit_robots,
)
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.engine.auto_step import AutoStep
from robust_ctrl.engine.physics import BatchLog, make_physics
from robust_ctrl.model.motor import JointMotor
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.uncertainty import with_friction
from robust_ctrl.native import native_available
from robust_ctrl.reference.joint_space import Sinusoid
from robust_ctrl.robots.scara import load_scara

native = pytest.mark.skipif(not native_available(), reason="native engine not built")

#: A 0.2 s window: sinusoids at 15 rad/s (UR5) and 25 rad/s (SCARA), phases
#: spread over the joints, so that several joints turn (and stick) in it.
WINDOW = 0.2


def ur5_window(stiction: bool, engine: str = "python") -> TrackingProblem:
    """Computed torque on the audit's UR5 (issue 29), optionally with stiction."""
    nominal, true = audit_robots()
    if stiction:
        true = true.with_stiction(np.full(6, 3.0), np.full(6, 0.05))
    reference = Sinusoid(
        np.array([0.0, -1.0, 1.0, 0.0, 1.0, 0.0]),
        np.full(6, 0.05),
        15.0,
        np.linspace(0.0, 2.5, 6),
    )
    return window(nominal, true, reference, engine)


def window(nominal, true, reference, engine: str) -> TrackingProblem:
    """Computed torque on ``true`` over WINDOW at the automatic step."""
    return TrackingProblem.for_robot(
        nominal,
        true,
        reference,
        duration=WINDOW,
        control_period=PERIOD,
        physics_step="auto",
        controllers=["computed_torque"],
        engine=engine,
    )


def scara_window(engine: str = "python") -> TrackingProblem:
    """Computed torque on the SCARA with its friction (5 N m s, 10 N m)."""
    robot = load_scara()
    amplitude = 0.02
    reference = Sinusoid(
        np.array([0.3, 0.5, -0.2, 0.0]),
        np.array([amplitude, amplitude, amplitude / 5.0, amplitude]),
        25.0,
        np.linspace(0.0, 2.5, 4),
    )
    return window(robot, robot, reference, engine)


def audited(problem: TrackingProblem):
    """(worst per-period error / tolerance, events by kind) of one run."""
    log = problem.run("computed_torque")
    true = problem.true
    plant = ReferencePlant(true, true.static_friction, true.stribeck_velocity)
    worst, kinds = 0.0, collections.Counter()
    for k in range(len(log.t) - 1):
        q, v, events = plant.period(log.q[k], log.dq[k], log.tau[k], PERIOD)
        kinds.update(kind for kind, _ in events)
        gap = max(
            float(np.abs(q - log.q[k + 1]).max()) / Q_TOL,
            float(np.abs(v - log.dq[k + 1]).max()) / DQ_TOL,
        )
        worst = max(worst, gap)
    return worst, kinds


@pytest.mark.parametrize(
    "make",
    [
        pytest.param(lambda: ur5_window(False), id="ur5"),
        pytest.param(lambda: ur5_window(True), id="ur5-stiction-stribeck"),
        pytest.param(scara_window, id="scara"),
    ],
)
def test_every_period_is_within_the_tolerance_of_the_event_reference(make):
    worst, kinds = audited(make())
    # a velocity reaching 0: the joint sticks there or slides the other way
    assert kinds["stick"] + kinds["reversal"] >= 3
    assert kinds["stick"] >= 1
    assert worst <= 1.0


@native
@pytest.mark.parametrize(
    "make",
    [
        pytest.param(lambda e: ur5_window(False, e), id="ur5"),
        pytest.param(lambda e: ur5_window(True, e), id="ur5-stiction-stribeck"),
        pytest.param(scara_window, id="scara"),
    ],
)
def test_the_engines_agree_bit_for_bit_through_friction_events(make):
    python = make("python").run("computed_torque")
    compiled = make("native").run("computed_torque")
    assert np.array_equal(python.q, compiled.q)
    assert np.array_equal(python.dq, compiled.dq)
    assert python.substeps == compiled.substeps
    # it went through stuck joints: exact zeros in the log
    assert np.any(python.dq[1:] == 0.0)


def resting_scara(static: float, stribeck: float = 0.0, model: str = "sign"):
    """The SCARA at rest at q = 0: 0.5 N m s, Coulomb 2 N m, Fs ``static``."""
    robot = with_friction(load_scara(), np.full(4, 0.5), np.full(4, 2.0))
    robot = robot.with_stiction(np.full(4, static), np.full(4, stribeck))
    plant = Plant.from_model(robot, model)
    q = np.zeros(robot.nq)
    gravity = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    return robot, plant, q, gravity


@pytest.mark.parametrize("engine", ["python", pytest.param("native", marks=native)])
@pytest.mark.parametrize("push", [2.5, -2.5, 2.9])
def test_a_joint_pushed_between_coulomb_and_static_stays_exactly_at_rest(engine, push):
    # at rest with gravity held, every joint's needed torque is the push on
    # joint 1 (0 elsewhere): 2 < |push| < Fs = 3 holds it, analytically
    robot, plant, q, gravity = resting_scara(3.0)
    tau = gravity.copy()
    tau[0] += push
    log = BatchLog.empty(6, 1, robot.nq, robot.nv)
    log.q[0, 0], log.dq[0, 0] = q, 0.0
    log.tau[:, 0] = tau
    physics = make_physics(
        plant, log, PERIOD, 1, "rk4", "per_step", engine, step_tolerance=(Q_TOL, DQ_TOL)
    )
    for k in range(5):
        physics.advance(k, k * PERIOD)
    assert np.array_equal(log.dq[5, 0], np.zeros(robot.nv))
    assert np.array_equal(log.q[5, 0], q)
    assert physics.substep_counts(0).max == 1


@pytest.mark.parametrize("push", [3.2, -3.5])
def test_a_joint_pushed_beyond_static_friction_breaks_free_as_the_reference(push):
    robot, plant, q, gravity = resting_scara(3.0, stribeck=0.05)
    tau = gravity.copy()
    tau[0] += push
    auto = AutoStep(plant, PERIOD, Q_TOL, DQ_TOL, 1000)
    reference = ReferencePlant(robot, robot.static_friction, robot.stribeck_velocity)
    v = np.zeros(robot.nv)
    for k in range(3):
        q_ref, v_ref, _ = reference.period(q, v, tau, PERIOD)
        q, v = auto.advance(k * PERIOD, q, v, tau)
        assert np.abs(q - q_ref).max() <= Q_TOL
        assert np.abs(v - v_ref).max() <= DQ_TOL
    assert math.copysign(1.0, v[0]) == math.copysign(1.0, push)
    assert abs(v[0]) > 1e-5  # it slides: 3 periods at about 0.2 N m / 12 kg m^2
    # the others need no torque to stay: they stay
    assert np.array_equal(v[1:], np.zeros(robot.nv - 1))


def test_stribeck_sliding_friction_is_the_formula(rng):
    robot, plant, _, _ = resting_scara(3.5, stribeck=0.1)
    model, data = robot.model, robot.model.createData()
    Fc, Fs, vs, viscous = 2.0, 3.5, 0.1, 0.5
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, robot.nq)
        v = rng.uniform(-0.3, 0.3, robot.nv)
        tau = rng.uniform(-5.0, 5.0, robot.nv)
        sliding = Fc + (Fs - Fc) * np.exp(-((v / vs) ** 2))
        friction = viscous * v + np.sign(v) * sliding
        expected = pin.aba(model, data, q, v, tau - friction)
        np.testing.assert_allclose(
            plant.acceleration(0.0, q, v, tau), expected, rtol=1e-12, atol=1e-12
        )


@native
@pytest.mark.parametrize(
    ("integrator", "sign"),
    [("rk4", "per_step"), ("rk4", "per_stage"), ("semi_implicit_euler", "per_step")],
)
def test_fixed_steps_with_stribeck_agree_bit_for_bit(rng, integrator, sign):
    robot, plant, _, _ = resting_scara(3.5, stribeck=0.1)
    runs = 3
    ends = {}
    for engine in ("python", "native"):
        log = BatchLog.empty(2, runs, robot.nq, robot.nv)
        states = np.random.default_rng(5)
        log.q[0] = states.uniform(-1.0, 1.0, (runs, robot.nq))
        log.dq[0] = states.uniform(-0.3, 0.3, (runs, robot.nv))
        log.tau[0] = states.uniform(-5.0, 5.0, (runs, robot.nv))
        physics = make_physics(plant, log, 1e-4, 10, integrator, sign, engine)
        physics.advance(0, 0.0)
        ends[engine] = log.dq[1].copy(), log.q[1].copy()
    assert np.array_equal(ends["python"][0], ends["native"][0])
    assert np.array_equal(ends["python"][1], ends["native"][1])


def test_fixed_steps_feel_the_stribeck_curve_and_no_static_band():
    # a fixed step has no static band: at rest, pushed below Fs, it moves off
    robot, plant, q, gravity = resting_scara(3.0)
    tau = gravity.copy()
    tau[0] += 2.5
    log = BatchLog.empty(2, 1, robot.nq, robot.nv)
    log.q[0, 0], log.dq[0, 0], log.tau[0, 0] = q, 0.0, tau
    make_physics(plant, log, 1e-4, 10, "rk4", "per_step", "python").advance(0, 0.0)
    assert log.dq[1, 0, 0] != 0.0


@native
def test_smooth_coulomb_with_stribeck_agrees_across_engines_and_never_sticks():
    robot, plant, q, gravity = resting_scara(3.0, stribeck=0.05, model="smooth")
    nv = robot.nv
    tau = gravity.copy()
    tau[0] += 2.5
    ends = {
        engine: held_periods(robot, plant, q, np.full(nv, 0.01), tau, engine).dq[3, 0]
        for engine in ("python", "native")
    }
    # tanh: libm's against numpy's, which may differ in the last bit
    np.testing.assert_allclose(ends["python"], ends["native"], rtol=1e-12, atol=1e-15)
    assert not np.any(ends["python"] == 0.0)


def held_periods(robot, plant, q, dq, tau, engine: str, periods: int = 3):
    """``periods`` automatic-step periods of one run from (q, dq) under ``tau``.

    Returns the batch log, (periods + 1) instants of one run.
    """
    log = BatchLog.empty(periods + 1, 1, robot.nq, robot.nv)
    log.q[0, 0], log.dq[0, 0] = q, dq
    log.tau[:, 0] = tau
    physics = make_physics(
        plant,
        log,
        PERIOD,
        1,
        "rk4",
        "per_step",
        engine,
        step_tolerance=(Q_TOL, DQ_TOL),
    )
    for k in range(periods):
        physics.advance(k, k * PERIOD)
    return log


def test_a_stuck_joint_dragged_past_its_band_breaks_free_within_the_period():
    # joint 2 pushed hard slides; joint 1 is held just inside its band
    # (1e-3 N m from -Fs, by the reference's own constrained dynamics), and
    # joint 2's growing speed drags it out within the first period
    robot, plant, q, gravity = resting_scara(3.0, stribeck=0.05)
    reference = ReferencePlant(robot, robot.static_friction, robot.stribeck_velocity)
    tau = gravity.copy()
    tau[1] += 8.0
    sliding = np.array([0.0, 1.0, 0.0, 0.0])
    stuck = np.array([True, False, True, True])
    needed = reference.constrained(q, np.zeros(4), tau, sliding, stuck)[1][0]
    tau[0] += -(3.0 - 1e-3) - needed
    logs = {
        engine: held_periods(robot, plant, q, np.zeros(4), tau, engine)
        for engine in (("python", "native") if native_available() else ("python",))
    }
    log = logs["python"]
    q_ref, v_ref, events = reference.period(q, np.zeros(4), tau, PERIOD)
    assert ("breakaway", 0) in events
    assert log.dq[1, 0, 0] != 0.0
    assert np.abs(log.q[1, 0] - q_ref).max() <= Q_TOL
    assert np.abs(log.dq[1, 0] - v_ref).max() <= DQ_TOL
    if "native" in logs:
        assert np.array_equal(logs["native"].q, log.q)
        assert np.array_equal(logs["native"].dq, log.dq)


def motor_periods(commands, lag: float, delay: float):
    """Per period, the applied torque of a lag ``lag`` and a delay ``delay`` < T.

    The motor model in closed form, written here: over [0, delay) the joint
    takes the previous command (the first before t = 0), then this one;
    tau_a = u + (tau_a(start) - u) exp(-(t - start) / lag), from tau_a(0) =
    the first command (tau_a = u at once when ``lag`` is 0). Returns per
    period (the pieces as :meth:`ReferencePlant.period` takes them, the mean
    of tau_a over it).
    """
    applied = commands[0].copy()
    periods = []
    for k in range(len(commands) - 1):
        older, newer = (commands[k - 1] if k else commands[0]), commands[k]
        if lag == 0.0:
            pieces = [(delay, lambda t, u=older: u), (PERIOD, lambda t, u=newer: u)]
            mean = (older * delay + newer * (PERIOD - delay)) / PERIOD
            periods.append((pieces, mean))
            continue
        start = applied
        middle = older + (start - older) * math.exp(-delay / lag)
        applied = newer + (middle - newer) * math.exp(-(PERIOD - delay) / lag)
        pieces = [
            (delay, lambda t, u=older, a=start: u + (a - u) * math.exp(-t / lag)),
            (
                PERIOD,
                lambda t, u=newer, a=middle: u + (a - u) * math.exp(-(t - delay) / lag),
            ),
        ]
        integral = (
            older * delay
            + newer * (PERIOD - delay)
            + lag * (start - older) * -math.expm1(-delay / lag)
            + lag * (middle - newer) * -math.expm1(-(PERIOD - delay) / lag)
        )
        periods.append((pieces, integral / PERIOD))
    return periods


@pytest.mark.parametrize("lag", [2e-3, 0.0], ids=["lag-delay", "delay"])
def test_events_under_a_lagged_and_delayed_motor_meet_the_reference_on_both_engines(
    lag,
):
    # stiction and Stribeck on the UR5 under a 2 ms lag and a 0.3 ms delay:
    # the stages and the events' needed torques take the varying applied
    # torque; the delay's switch is a substep end, where without a lag the
    # applied torque jumps and the friction state is settled again
    delay = 0.3e-3
    motor = JointMotor(6, time_constant=lag, delay=delay)
    logs = {}
    for engine in ("python", "native") if native_available() else ("python",):
        problem = ur5_window(True, engine)
        problem = dataclasses.replace(problem, true=problem.true.with_motor(motor))
        logs[engine] = problem.run("computed_torque")
    log = logs["python"]
    assert log.tau_applied is not None
    true = problem.true
    plant = ReferencePlant(true, true.static_friction, true.stribeck_velocity)
    worst, kinds = 0.0, collections.Counter()
    for k, (pieces, mean) in enumerate(motor_periods(log.tau, lag, delay)):
        np.testing.assert_allclose(log.tau_applied[k], mean, rtol=1e-12, atol=1e-11)
        q, v, events = plant.period(log.q[k], log.dq[k], None, PERIOD, pieces)
        kinds.update(kind for kind, _ in events)
        gap = max(
            float(np.abs(q - log.q[k + 1]).max()) / Q_TOL,
            float(np.abs(v - log.dq[k + 1]).max()) / DQ_TOL,
        )
        worst = max(worst, gap)
    assert kinds["stick"] >= 1
    assert np.any(log.dq[1:] == 0.0)  # held exactly while stuck
    assert worst <= 1.0
    if "native" in logs:
        compiled = logs["native"]
        assert np.array_equal(compiled.q, log.q)
        assert np.array_equal(compiled.dq, log.dq)
        assert np.array_equal(compiled.tau_applied, log.tau_applied)
        assert compiled.substeps == log.substeps
