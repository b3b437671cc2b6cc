"""The two physics engines: the compiled one must be the numpy one, faster."""

import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.controllers.base import Controller, TrackingState
from robust_ctrl.controllers.pd import PDController
from robust_ctrl.disturbance import SinusoidalDisturbance
from robust_ctrl.friction import JointFriction
from robust_ctrl.model import RobotModel
from robust_ctrl.paper import PaperScenario
from robust_ctrl.physics import (
    NativePhysics,
    PythonPhysics,
    make_physics,
    native_available,
    native_unsupported,
    resolve_engine,
)
from robust_ctrl.plant import Plant
from robust_ctrl.problem import TrackingProblem
from robust_ctrl.robots.closed_form import ClosedFormScara
from robust_ctrl.robots.scara import TABLE_2
from robust_ctrl.simulation import SimulationDiverged, simulate, simulate_many
from robust_ctrl.uncertainty import paper_uncertainty

#: Laws whose torque is Lipschitz in the state, so that rounding differences
#: between engines (none on this machine) cannot be amplified by a switch.
SMOOTH = ("pd", "pid", "computed_torque", "adaptive_additive", "smc_sat")


def test_native_engine_was_built():
    assert native_available(), (
        "robust_ctrl._stepper is missing: pip could not compile it (a C++17 "
        "compiler is needed at install); the pip output says why"
    )


@pytest.fixture(scope="module")
def robots():
    return {
        "scara": paper_uncertainty(PaperScenario().problem().nominal),
        "ur5": RobotModel.from_example_robot_data("ur5"),
        "panda": RobotModel.from_example_robot_data("panda"),
        "pendulum": RobotModel.from_example_robot_data("double_pendulum_continuous"),
    }


@pytest.mark.parametrize("name", ["scara", "ur5", "panda", "pendulum"])
def test_rebuilt_model_has_pinocchios_aba(robots, name):
    # the C++ model is rebuilt from joints and inertias: its ABA must be the
    # wheel's pin.aba on the Python model (Panda has unaligned prismatic
    # fingers, the pendulum continuous joints with nq = 2 nv)
    robot = robots[name]
    plant = Plant.from_model(robot)
    native = NativePhysics(plant, 1e-3, "rk4", "per_step")
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        v, tau = rng.uniform(-2, 2, (2, model.nv))
        expected = pin.aba(model, data, q, v, tau)
        np.testing.assert_allclose(
            native.aba(q, v, tau), expected, rtol=1e-12, atol=1e-12
        )


def logs_of(problem, names, engine, **options):
    return simulate_many(
        problem.plant(),
        [problem.controller(n) for n in names],
        problem.reference,
        problem.duration,
        q0=problem.q0,
        dq0=problem.dq0,
        control_period=problem.control_period,
        engine=engine,
        **options,
    )


def assert_same_runs(first, second, atol=1e-12, tau_tolerance=1e-9):
    for a, b in zip(first, second):
        assert not isinstance(a, SimulationDiverged)
        assert not isinstance(b, SimulationDiverged)
        np.testing.assert_allclose(a.q, b.q, rtol=0, atol=atol)
        np.testing.assert_allclose(a.dq, b.dq, rtol=0, atol=1e3 * atol)
        np.testing.assert_allclose(
            a.tau, b.tau, rtol=tau_tolerance, atol=tau_tolerance
        )


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"coulomb_sign": "per_stage"},
        {"integrator": "semi_implicit_euler"},
    ],
    ids=["rk4-per-step", "rk4-per-stage", "semi-implicit-euler"],
)
def test_engines_give_the_same_runs_on_the_scara(options):
    problem = PaperScenario(duration=0.3, initial_state="at_rest_at_zero").problem()
    assert_same_runs(
        logs_of(problem, SMOOTH, "python", **options),
        logs_of(problem, SMOOTH, "native", **options),
    )


def test_engines_agree_with_smooth_coulomb_friction():
    # libm's tanh and numpy's differ in the last bit now and then; the
    # friction's slope h / eps (about 1e4 / s on joint 4) grows that to
    # 1e-10 rad, and sat SMC's gain k / phi inside its layer to 1e-4 N m
    problem = PaperScenario(duration=0.3, coulomb_model="smooth").problem()
    assert_same_runs(
        logs_of(problem, SMOOTH, "python"),
        logs_of(problem, SMOOTH, "native"),
        atol=1e-9,
        tau_tolerance=1e-3,
    )


@pytest.mark.parametrize("name", ["panda", "pendulum"])
def test_engines_agree_on_other_robots(robots, name):
    # the pendulum integrates on the circle (pin.integrate in both engines)
    problem = TrackingProblem.for_robot(robots[name], duration=0.2)
    names = ("pd", "computed_torque", "adaptive_additive")
    assert_same_runs(
        logs_of(problem, names, "python"), logs_of(problem, names, "native")
    )


def test_thread_count_does_not_change_a_bit():
    plant = PaperScenario().problem().plant()
    rng = np.random.default_rng(3)
    Q, V, tau = rng.uniform(-1, 1, (3, 16, 4))
    one = NativePhysics(plant, 1e-4, "rk4", "per_stage", threads=1)
    two = NativePhysics(plant, 1e-4, "rk4", "per_stage", threads=2)
    outputs = []
    for physics in (one, two):
        Q_out, V_out = np.empty((16, 4)), np.empty((16, 4))
        peak = physics.step(0.0, Q, V, tau, Q_out, V_out)
        outputs.append((Q_out, V_out, peak))
    for got, expected in zip(*outputs):
        np.testing.assert_array_equal(got, expected)


def test_step_reports_the_peak_speed_and_nan():
    plant = PaperScenario().problem().plant()
    for physics in (
        PythonPhysics(plant, 1e-4, "rk4", "per_step", 2),
        NativePhysics(plant, 1e-4, "rk4", "per_step"),
    ):
        Q, V = np.zeros((2, 4)), np.array([[0.0, 3.0, 0.0, 0.0], [0, 0, -7.0, 0]])
        Q_out, V_out = np.empty((2, 4)), np.empty((2, 4))
        peak = physics.step(0.0, Q, V, np.zeros((2, 4)), Q_out, V_out)
        assert peak == np.abs(V_out).max() > 0
        peak = physics.step(0.0, Q, V, np.full((2, 4), np.nan), Q_out, V_out)
        assert np.isnan(peak)


def test_auto_falls_back_to_python_and_native_says_why(scara):
    disturbed = Plant.from_model(scara, disturbance=SinusoidalDisturbance(np.ones(4), np.ones(4), np.zeros(4)))
    assert "disturbance" in native_unsupported(disturbed)
    assert resolve_engine(disturbed, "auto") == "python"
    assert isinstance(make_physics(disturbed, 1e-4, "rk4", "per_step", 1), PythonPhysics)
    with pytest.raises(ValueError, match="engine='native' cannot run.*disturbance"):
        make_physics(disturbed, 1e-4, "rk4", "per_step", 1, engine="native")
    oracle = Plant(ClosedFormScara(TABLE_2), JointFriction.from_model(scara))
    assert "ClosedFormScara, not Pinocchio's" in native_unsupported(oracle)
    with pytest.raises(ValueError, match="engine must be 'auto', 'native' or"):
        resolve_engine(oracle, "fast")
    assert resolve_engine(Plant.from_model(scara), "auto") == "native"


def test_stepper_rejects_mis_sized_or_read_only_arrays():
    native = NativePhysics(PaperScenario().problem().plant(), 1e-4, "rk4", "per_step")
    ok, out = np.zeros((2, 4)), np.empty((2, 4))
    with pytest.raises(ValueError, match="V columns has size 3, expected 4"):
        native.step(0.0, ok, np.zeros((2, 3)), ok, out, out.copy())
    with pytest.raises(ValueError, match="tau rows has size 1, expected 2"):
        native.step(0.0, ok, ok, np.zeros((1, 4)), out, out.copy())
    with pytest.raises(ValueError, match="V_out rows has size 3, expected 2"):
        native.step(0.0, ok, ok, ok, out, np.empty((3, 4)))
    with pytest.raises(ValueError, match=r"\(B, n\) arrays"):
        native.step(0.0, np.zeros(4), np.zeros(4), np.zeros(4), out, out.copy())
    frozen = np.empty((2, 4))
    frozen.flags.writeable = False
    with pytest.raises(ValueError, match="writeable"):
        native.step(0.0, ok, ok, ok, out, frozen)
    with pytest.raises(TypeError):  # an output is never silently a copy
        native.step(0.0, ok, ok, ok, out, np.empty((4, 2)).T)


class BrokenAt(Controller):
    """PD until ``t_break``, then a given torque."""

    def __init__(self, t_break, torque):
        self.pd = PDController(4)
        self.nv, self.gamma = 4, self.pd.gamma
        self.t_break, self.torque = t_break, torque

    def compute(self, x: TrackingState):
        return self.pd.compute(x) if x.t < self.t_break else self.torque

    def velocity_gain(self, x):
        return self.pd.velocity_gain(x)


@pytest.mark.parametrize("engine", ["python", "native"])
@pytest.mark.parametrize("limits", [None, 50.0], ids=["unlimited", "clipped"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_torque_stops_its_run_only(scara, engine, limits, bad):
    # an infinite torque must not be clipped into a silent finite one
    plant = Plant.from_model(scara, effort_limit=limits)
    problem = PaperScenario(duration=0.05).problem()
    broken = BrokenAt(0.02, np.array([0.0, bad, 0.0, 0.0]))
    good, failed = simulate_many(
        plant, [PDController(4), broken], problem.reference, 0.05, engine=engine
    )
    assert isinstance(failed, SimulationDiverged)
    assert "non-finite torque" in str(failed) and failed.joint == 1
    assert failed.time == pytest.approx(0.02)
    assert failed.log.t[-1] < 0.02 and np.isfinite(failed.log.tau).all()
    alone = simulate(plant, PDController(4), problem.reference, 0.05, engine=engine)
    np.testing.assert_array_equal(good.q, alone.q)


def test_a_mis_shaped_torque_is_named(scara):
    problem = PaperScenario(duration=0.01).problem()
    with pytest.raises(SimulationDiverged, match=r"shape \(3,\), expected \(4,\)"):
        simulate(
            Plant.from_model(scara),
            BrokenAt(0.005, np.zeros(3)),
            problem.reference,
            0.01,
        )
