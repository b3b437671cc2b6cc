"""The two physics engines: the compiled one must be the numpy one, faster."""

import example_robot_data
import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.simulation import simulate, simulate_many
from robust_ctrl.controllers.base import Controller, TrackingState
from robust_ctrl.controllers.pd import PDController
from robust_ctrl.engine.physics import (
    BatchLog,
    NativePhysics,
    PythonPhysics,
    make_physics,
    native_unsupported,
    resolve_engine,
)
from robust_ctrl.errors import ControllerFailed, NativeEngineWarning, SimulationDiverged
from robust_ctrl.model.disturbance import SinusoidalDisturbance
from robust_ctrl.model.friction import JointFriction
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import paper_uncertainty
from robust_ctrl.native import extension as native
from robust_ctrl.native.extension import native_available, native_body
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.robots.closed_form import ClosedFormScara
from robust_ctrl.robots.scara import TABLE_2

#: Laws whose torque is Lipschitz in the state, so that rounding differences
#: between engines (none on this machine) cannot be amplified by a switch.
SMOOTH = ("pd", "pid", "computed_torque", "adaptive_additive", "smc_sat")


def test_native_engine_was_built():
    assert native_available(), (
        "robust_ctrl.native._stepper is missing: pip could not compile it (a C++17 "
        "compiler is needed at install); the pip output says why"
    )


@pytest.fixture(scope="module")
def robots():
    return {
        "scara": paper_uncertainty(PaperScenario().problem().nominal),
        "ur5": RobotModel.from_example_robot_data("ur5"),
        # the fingers as two free joints (the loader refuses the mimic): the
        # second is an unaligned prismatic joint for the C++ rebuild to get right
        "panda": RobotModel(example_robot_data.load("panda").model),
        "pendulum": RobotModel.from_example_robot_data("double_pendulum_continuous"),
    }


@pytest.mark.parametrize("name", ["scara", "ur5", "panda", "pendulum"])
def test_rebuilt_model_has_pinocchios_aba_and_rnea(robots, name):
    # the C++ model is rebuilt from joints and inertias: its ABA and batched
    # RNEA must be the wheel's pin.aba and pin.rnea on the Python model
    # (Panda has unaligned prismatic fingers, the pendulum continuous joints
    # with nq = 2 nv)
    robot = robots[name]
    body = native_body(robot.model)
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(7)
    Q = np.array(
        [
            pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
            for _ in range(200)
        ]
    )
    V, A = rng.uniform(-2, 2, (2, 200, model.nv))
    for q, v, tau in zip(Q, V, A, strict=True):
        expected = pin.aba(model, data, q, v, tau)
        np.testing.assert_allclose(
            body.aba(q, v, tau), expected, rtol=1e-12, atol=1e-12
        )
    expected = np.array(
        [pin.rnea(model, data, q, v, a) for q, v, a in zip(Q, V, A, strict=True)]
    )
    np.testing.assert_allclose(body.rnea(Q, V, A), expected, rtol=1e-12, atol=1e-12)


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
        np.testing.assert_allclose(a.tau, b.tau, rtol=tau_tolerance, atol=tau_tolerance)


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
    problem = TrackingProblem.for_robot(robots[name], duration=0.2, control_period=1e-3)
    names = ("pd", "computed_torque", "adaptive_additive")
    assert_same_runs(
        logs_of(problem, names, "python"), logs_of(problem, names, "native")
    )


def batch_log(rows, runs=16, seed=3):
    """Logs of ``rows`` instants whose row 0 holds random states and torques."""
    log = BatchLog.empty(rows, runs, 4, 4)
    rng = np.random.default_rng(seed)
    log.q[0], log.dq[0], log.tau[0] = rng.uniform(-1, 1, (3, runs, 4))
    return log


def test_thread_count_does_not_change_a_bit():
    plant = PaperScenario().problem().plant()
    logs = []
    for threads in (1, 2):
        log = batch_log(2)
        native = NativePhysics(plant, log, 1e-4, 1, "rk4", "per_stage", threads)
        native.advance(0, 0.0)
        logs.append(log)
    np.testing.assert_array_equal(logs[0].q, logs[1].q)
    np.testing.assert_array_equal(logs[0].dq, logs[1].dq)


@pytest.mark.parametrize("substeps", [1, 3])
def test_both_engines_report_the_peak_speed_and_nan(substeps):
    plant = PaperScenario().problem().plant()
    for engine in (PythonPhysics, NativePhysics):
        log = batch_log(3, runs=2)
        physics = engine(plant, log, 1e-4, substeps, "rk4", "per_step")
        assert physics.advance(0, 0.0) == np.abs(log.dq[1]).max() > 0
        log.tau[1, 1, 2] = np.nan
        assert np.isnan(physics.advance(1, 1e-4))
        assert np.isfinite(log.dq[2, 0]).all()  # the other run is untouched


def test_substeps_are_steps_of_the_subdivided_period():
    # 3 substeps of h from row 0 = 3 control periods of h with the torque held
    plant = PaperScenario().problem().plant()
    coarse, fine = batch_log(2, runs=2), batch_log(4, runs=2)
    fine.tau[1], fine.tau[2] = fine.tau[0], fine.tau[0]
    NativePhysics(plant, coarse, 1e-4, 3, "rk4", "per_step").advance(0, 0.0)
    python = PythonPhysics(plant, fine, 1e-4, 1, "rk4", "per_step")
    for k in range(3):
        python.advance(k, k * 1e-4)
    np.testing.assert_allclose(coarse.q[1], fine.q[3], rtol=0, atol=1e-15)
    np.testing.assert_allclose(coarse.dq[1], fine.dq[3], rtol=0, atol=1e-12)


def test_auto_falls_back_to_python_and_native_says_why(scara):
    disturbed = Plant.from_model(
        scara, disturbance=SinusoidalDisturbance(np.ones(4), np.ones(4), np.zeros(4))
    )
    assert "disturbance" in native_unsupported(disturbed)
    assert resolve_engine(disturbed, "auto") == "python"
    log = BatchLog.empty(2, 1, 4, 4)
    assert isinstance(
        make_physics(disturbed, log, 1e-4, 1, "rk4", "per_step"), PythonPhysics
    )
    with pytest.raises(ValueError, match=r"engine='native' cannot run.*disturbance"):
        make_physics(disturbed, log, 1e-4, 1, "rk4", "per_step", engine="native")
    oracle = Plant(ClosedFormScara(TABLE_2), JointFriction.from_model(scara))
    assert "ClosedFormScara, not Pinocchio's" in native_unsupported(oracle)
    with pytest.raises(ValueError, match="engine must be 'auto', 'native' or"):
        resolve_engine(oracle, "fast")
    assert resolve_engine(Plant.from_model(scara), "auto") == "native"


def test_an_unsupported_joint_is_named_and_runs_in_python():
    # a ball joint (nq 4, nv 3): outside the engine's list, so auto is Python
    model = pin.Model()
    ball = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    model.appendBodyToJoint(
        ball, pin.Inertia(2.0, np.array([0, 0, -0.3]), np.eye(3)), pin.SE3.Identity()
    )
    plant = Plant.from_model(
        RobotModel(model, pin.GeometryModel(), pin.GeometryModel())
    )
    reason = native_unsupported(plant)
    assert "'ball' is a JointModelSpherical" in reason and "JointModelRZ" in reason
    assert resolve_engine(plant, "auto") == "python"
    with pytest.raises(ValueError, match="engine='native' cannot run"):
        NativePhysics(plant, BatchLog.empty(2, 1, 4, 3), 1e-3, 1, "rk4", "per_step")


def test_a_missing_extension_is_said_not_silent(scara, monkeypatch):
    # as after an install without a C++ compiler
    monkeypatch.setattr(native, "_stepper", None)
    plant = Plant.from_model(scara)
    assert not native_available()
    assert resolve_engine(plant, "auto") == "python"
    log = BatchLog.empty(2, 1, 4, 4)
    with pytest.warns(NativeEngineWarning, match=r"was not built.*Python engine"):
        fallback = make_physics(plant, log, 1e-4, 1, "rk4", "per_step")
    assert isinstance(fallback, PythonPhysics)
    with pytest.raises(ValueError, match=r"engine='native' cannot run.*not built"):
        resolve_engine(plant, "native")


def test_stepper_rejects_bad_logs_and_instants():
    plant = PaperScenario().problem().plant()

    def native(q, dq, tau):
        return NativePhysics(plant, BatchLog(q, dq, tau), 1e-4, 1, "rk4", "per_step")

    ok = np.zeros((3, 2, 4))
    with pytest.raises(ValueError, match="log_dq columns has size 3, expected 4"):
        native(ok, np.zeros((3, 2, 3)), ok.copy())
    with pytest.raises(ValueError, match=r"same \(T, B\)"):
        native(ok, ok.copy(), np.zeros((3, 1, 4)))
    with pytest.raises(ValueError, match=r"\(T, B, n\) arrays"):
        native(ok, ok.copy(), np.zeros((3, 8)))
    frozen = ok.copy()
    frozen.flags.writeable = False
    with pytest.raises(ValueError, match="writeable"):
        native(ok, frozen, ok.copy())
    with pytest.raises(TypeError):  # a log is never silently a copy
        native(ok, ok.copy(), np.zeros((4, 2, 3)).T)
    physics = native(ok, ok.copy(), ok.copy())
    with pytest.raises(ValueError, match=r"k = 2 outside \[0, 2\)"):
        physics.advance(2, 0.0)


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
    # a law's bug, not the plant's: the controller failed, no joint blamed
    with pytest.raises(ControllerFailed, match=r"shape \(3,\), expected \(4,\)"):
        simulate(
            Plant.from_model(scara),
            BrokenAt(0.005, np.zeros(3)),
            problem.reference,
            0.01,
        )
