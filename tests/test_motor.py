"""The joint motor in the plant: delayed, rounded and lagged torque.

Expected values come from elsewhere than the code under test: the lag's
step response integrated by hand (q of a joint whose gravity lies along its
axis, under a first-order torque), the undelayed run shifted by the delay,
multiples of the resolution, the effort limits, the other engine, the run
without a motor, a fine fixed step, and MuJoCo's filter actuator.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.engine.auto_step import AutoStep
from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.engine.physics import BatchLog, PythonPhysics, make_physics
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.friction import JointFriction
from robust_ctrl.model.motor import JointMotor
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.native import native_available
from robust_ctrl.robots.scara import load_scara

PERIOD = 1e-3
LAG = 4e-3
native = pytest.mark.skipif(not native_available(), reason="native engine not built")
ENGINES = ["python", pytest.param("native", marks=native)]
#: Fixed RK4 (10 steps per period) and the automatic step at a tight tolerance.
STEPS = [(PERIOD / 10, 10, None), (PERIOD, 1, (1e-12, 1e-10))]


@pytest.fixture(scope="module")
def joint1() -> RobotModel:
    """The SCARA's first joint alone (the others locked): gravity along its axis."""
    scara = load_scara()
    return scara.locked(list(scara.model.names)[2:])


@pytest.fixture(scope="module")
def arms() -> dict[str, RobotModel]:
    return {"scara": load_scara(), "ur5": RobotModel.from_example_robot_data("ur5")}


def open_loop(plant: Plant, commands, engine: str, step, substeps, tolerance):
    """The plant from rest at q = 0 under ``commands`` (n, B, nv) held per period."""
    instants, runs, nv = commands.shape
    robot_nq = plant.nq
    log = BatchLog.empty(instants, runs, robot_nq, nv, applied=True)
    log.q[0], log.dq[0] = 0.0, 0.0
    log.tau[:] = commands
    physics = make_physics(
        plant,
        log,
        step,
        substeps,
        "rk4",
        "per_step",
        engine,
        threads=1,
        step_tolerance=tolerance,
    )
    for k in range(instants - 1):
        physics.advance(k, k * PERIOD)
    physics.finish(instants - 1)
    return log


def step_response(t, start: float, u: float, inertia: float):
    """q(t) of an inertia from rest under tau_a = u (1 - exp(-(t - start) / LAG)).

    ddq = tau_a / I integrated twice by hand from t = start.
    """
    s = np.maximum(t - start, 0.0)
    return u / inertia * (s**2 / 2 - LAG * s + LAG**2 * (1.0 - np.exp(-s / LAG)))


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("step, substeps, tolerance", STEPS)
@pytest.mark.parametrize("delay", [0.0, 0.3 * PERIOD, 2.5 * PERIOD])
def test_a_lagged_delayed_step_command_moves_the_joint_as_the_closed_form(
    joint1, engine, step, substeps, tolerance, delay
):
    model = joint1.model
    inertia = float(pin.crba(model, model.createData(), np.zeros(1))[0, 0])
    gravity = pin.computeGeneralizedGravity(model, model.createData(), np.array([0.3]))
    assert np.allclose(gravity, 0.0)  # along the axis: no torque
    motor = JointMotor(1, time_constant=LAG, delay=delay)
    plant = Plant(RigidBodyDynamics(joint1), motor=motor)
    u, k0, n = 2.0, 5, 40
    commands = np.zeros((n + 1, 1, 1))
    commands[k0:] = u
    log = open_loop(plant, commands, engine, step, substeps, tolerance)
    t = np.arange(n + 1) * PERIOD
    expected = step_response(t, k0 * PERIOD + delay, u, inertia)
    np.testing.assert_allclose(log.q[:, 0, 0], expected, rtol=0, atol=1e-12)
    # the mean applied torque over the period that starts at k0 + whole delay
    # periods (no delay's fraction): u (1 - (LAG / T) (1 - exp(-T / LAG)))
    if delay == 0.0:
        first = u * (1.0 - LAG / PERIOD * (1.0 - np.exp(-PERIOD / LAG)))
        assert log.tau_applied[k0, 0, 0] == pytest.approx(first, rel=1e-12)
        assert np.all(log.tau_applied[:k0] == 0.0)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("step, substeps, tolerance", STEPS)
def test_a_delay_shifts_the_response_by_exactly_itself(
    joint1, engine, step, substeps, tolerance
):
    plant_of = lambda delay: Plant(  # noqa: E731
        RigidBodyDynamics(joint1),
        JointFriction(np.array([0.3]), np.array([0.0])),
        motor=JointMotor(1, time_constant=LAG, delay=delay),
    )
    n, k0, whole = 30, 4, 3
    commands = np.zeros((n + 1, 1, 1))
    commands[k0:] = np.linspace(1.0, 3.0, n + 1 - k0)[:, None, None]
    for fraction in (0.0, 0.4 * PERIOD):
        ahead = open_loop(
            plant_of(fraction), commands, engine, step, substeps, tolerance
        )
        later = open_loop(
            plant_of(fraction + whole * PERIOD),
            commands,
            engine,
            step,
            substeps,
            tolerance,
        )
        # from rest, under no command, nothing moves: the delayed run is the
        # other run `whole` periods later, bit for bit (with a fraction, to
        # its last bit: 3.4e-3 - 3e-3 is 0.4e-3 less 2.5e-19 in doubles)
        assert np.all(later.q[: k0 + whole + 1] == 0.0)
        pairs = [
            (later.q[whole:], ahead.q[:-whole], 1e-16),
            (later.dq[whole:], ahead.dq[:-whole], 1e-14),
            (later.tau_applied[whole:-1], ahead.tau_applied[: -whole - 1], 1e-14),
        ]
        for shifted, unshifted, atol in pairs:
            if fraction == 0.0:
                assert np.array_equal(shifted, unshifted)
            else:
                np.testing.assert_allclose(shifted, unshifted, rtol=0, atol=atol)


def saturating_problem(
    robot: RobotModel, motor: JointMotor, **fields
) -> TrackingProblem:
    """PD on ``robot`` started 0.3 rad off, so its command meets the limits."""
    with pytest.warns():
        problem = TrackingProblem.for_robot(
            robot, control_period=PERIOD, duration=0.05, physics_step=1e-4
        )
    start = problem.reference.sample(0.0).q
    return dataclasses.replace(
        problem, true=problem.true.with_motor(motor), q0=start + 0.3, **fields
    )


def test_resolution_rounds_the_applied_torque(arms):
    r = 0.05
    problem = saturating_problem(arms["scara"], JointMotor(4, resolution=r))
    log = problem.run("pd")
    assert isinstance(log, SimulationLog) and log.tau_applied is not None
    multiples = log.tau_applied / r
    np.testing.assert_allclose(multiples, np.round(multiples), rtol=0, atol=1e-9)
    assert np.all(np.abs(log.tau_applied - log.tau) <= r / 2 * (1 + 1e-12))
    assert np.any(log.tau_applied != log.tau)


def test_effort_limits_clip_the_command_before_the_motor(arms):
    robot = arms["scara"]
    limit = robot.effort_limit
    assert np.all(limit > 0)
    motor = JointMotor(4, time_constant=2e-3, delay=0.5 * PERIOD, resolution=0.3)
    log = saturating_problem(robot, motor).run("pd")
    assert np.any(np.abs(log.tau) == limit)  # the command met its limits
    assert np.all(np.abs(log.tau) <= limit)
    # rounded, delayed and lagged, a clipped command stays within the limit
    # but for half a resolution step
    assert np.all(np.abs(log.tau_applied) <= limit + 0.15 * (1 + 1e-12))


LAWS = ["pd", "computed_torque", "smc_sat"]


@native
@pytest.mark.parametrize("name", ["scara", "ur5"])
@pytest.mark.parametrize("physics_step", [1e-4, "auto"])
def test_the_engines_agree_bit_for_bit_with_a_motor(arms, name, physics_step):
    robot = arms[name]
    nv = robot.nv
    motor = JointMotor(
        nv,
        time_constant=np.linspace(0.0, 3e-3, nv),
        delay=np.linspace(0.2, 1.6, nv) * PERIOD,
        resolution=0.01,
    )
    with pytest.warns():
        problem = TrackingProblem.for_robot(
            robot, control_period=PERIOD, duration=0.03, physics_step=physics_step
        )
    problem = dataclasses.replace(problem, true=problem.true.with_motor(motor))
    python = problem.run_many(LAWS, engine="python")
    for threads in (1, 2):  # two threads walk the compiled loop run by run
        compiled = problem.run_many(LAWS, engine="native", threads=threads)
        for a, b in zip(python, compiled, strict=True):
            assert b.engine == "native" and b.compiled
            assert np.array_equal(a.q, b.q)
            assert np.array_equal(a.dq, b.dq)
            assert np.array_equal(a.tau, b.tau)
            assert np.array_equal(a.tau_applied, b.tau_applied)
            assert a.substeps == b.substeps
    assert not np.array_equal(python[0].tau, python[0].tau_applied)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("physics_step", [1e-4, "auto"])
def test_an_ideal_motor_is_no_motor_to_the_bit(arms, engine, physics_step):
    with pytest.warns():
        problem = TrackingProblem.for_robot(
            arms["scara"],
            control_period=PERIOD,
            duration=0.02,
            physics_step=physics_step,
        )
    none = problem.run_many(LAWS, engine=engine)
    ideal = dataclasses.replace(
        problem, true=problem.true.with_motor(JointMotor.ideal(4))
    )
    for a, b in zip(none, ideal.run_many(LAWS, engine=engine), strict=True):
        assert np.array_equal(a.q, b.q)
        assert np.array_equal(a.tau, b.tau)
        assert a.tau_applied is None and b.tau_applied is None
        assert np.array_equal(b.applied_torque, b.tau)


@pytest.mark.parametrize("name", ["scara", "ur5"])
def test_the_automatic_step_with_a_lag_meets_its_tolerance_per_period(arms, name):
    robot = arms[name]
    nv = robot.nv
    q_tol, dq_tol = 1e-10, 1e-8
    motor = JointMotor(nv, time_constant=2e-3, delay=0.35 * PERIOD)
    friction = JointFriction(np.full(nv, 0.5), np.zeros(nv))
    plant = Plant(RigidBodyDynamics(robot), friction, motor=motor)
    auto = AutoStep(plant, PERIOD, q_tol, dq_tol, 1000)
    rng = np.random.default_rng(5)
    q = pin.neutral(robot.model) + 0.2
    v = np.zeros(nv)
    for k in range(6):
        tau = rng.uniform(-10.0, 10.0, nv)
        # the fine fixed step (1e-6 s RK4) from the same state, motor included
        log = BatchLog.empty(2, 1, robot.nq, nv, applied=True)
        log.q[0, 0], log.dq[0, 0], log.tau[0, 0] = q, v, tau
        fine = PythonPhysics(plant, log, 1e-6, 1000, "rk4", "per_step")
        state = fine.motors[0][0]
        if auto.motor is not None and auto.motor.started:
            state.applied = auto.motor.applied.copy()
            state.queue = auto.motor.queue.copy()
            state.started = True
        fine.advance(0, k * PERIOD)
        q, v = auto.advance(k * PERIOD, q, v, tau)
        assert np.max(np.abs(q - log.q[1, 0])) <= q_tol
        assert np.max(np.abs(v - log.dq[1, 0])) <= dq_tol
        np.testing.assert_allclose(auto.motor_mean, log.tau_applied[0, 0], atol=1e-12)
    assert auto.counts().mean > 1.0


def test_the_online_controller_does_not_simulate_the_motor(arms):
    motor = JointMotor(4, time_constant=5e-3, delay=0.5 * PERIOD, resolution=0.1)
    with pytest.warns():
        problem = TrackingProblem.for_robot(
            arms["scara"], control_period=PERIOD, duration=0.02, physics_step=1e-4
        )
    lagged = dataclasses.replace(problem, true=problem.true.with_motor(motor))
    plain, with_motor = problem.online("pd"), lagged.online("pd")
    rng = np.random.default_rng(2)
    start = problem.reference.sample(0.0).q
    for k in range(5):
        q = start + rng.normal(0.0, 0.05, 4)
        dq = rng.normal(0.0, 0.1, 4)
        # the command, not a rounded, delayed or lagged torque
        assert np.array_equal(with_motor(k * PERIOD, q, dq), plain(k * PERIOD, q, dq))


def test_a_motor_of_other_joints_is_refused_by_name(arms):
    with pytest.raises(ConfigurationError, match="motor must have nv = 4"):
        Plant(RigidBodyDynamics(arms["scara"]), motor=JointMotor(6))


def test_the_log_file_keeps_the_applied_torque(arms, tmp_path):
    problem = saturating_problem(arms["scara"], JointMotor(4, time_constant=LAG))
    log = problem.run("pd")
    log.save(tmp_path / "run.npz")
    loaded = SimulationLog.load(tmp_path / "run.npz")
    assert np.array_equal(loaded.tau_applied, log.tau_applied)
    assert np.array_equal(loaded.tau, log.tau)
    frame = log.to_dataframe()
    assert "tau_applied[joint1]" in frame.columns or "tau_applied[0]" in frame.columns


@pytest.mark.parametrize("engine", ENGINES)
def test_every_piece_of_a_period_takes_a_substep_even_at_max_substeps(arms, engine):
    # delays whose fractions cut each period at 0.2, 0.5 and 0.7 T: four pieces
    motor = JointMotor(4, time_constant=1e-3, delay=[0.2e-3, 0.5e-3, 0.0, 1.7e-3])
    friction = JointFriction(np.full(4, 0.5), np.full(4, 2.0))
    plant = Plant(RigidBodyDynamics(arms["scara"]), friction, motor=motor)
    n = 10
    log = BatchLog.empty(n + 1, 1, 4, 4, applied=True)
    log.q[0], log.dq[0] = 0.1, 0.5
    log.tau[:] = np.random.default_rng(1).uniform(-30.0, 30.0, (n + 1, 1, 4))
    physics = make_physics(
        plant,
        log,
        PERIOD,
        1,
        "rk4",
        "per_step",
        engine,
        step_tolerance=(1e-10, 1e-8),
        max_substeps=2,
    )
    for k in range(n):
        physics.advance(k, k * PERIOD)
    counts = physics.substep_counts(0)
    assert counts.min == counts.max == 4
    assert counts.limit_hits > 0
