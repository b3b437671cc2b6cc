import dataclasses
import importlib.util
import subprocess
import sys
import warnings

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.base import Controller
from robust_ctrl.errors import (
    ConfigurationError,
    DesignWarning,
    SimulationDiverged,
    UnsupportedModelError,
)
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.mujoco import TwinCoordinates, mujoco_model, run_in_mujoco
from robust_ctrl.robots.scara import load_scara

#: Largest |M_mujoco - M_pinocchio| and |bias_mujoco - nle| allowed, in
#: kg m^2 and N m. Both engines evaluate the same rigid-body algorithms
#: (composite rigid bodies, recursive Newton-Euler) in double precision:
#: over 20 states, measured at most 5.3e-15 on M and 3.9e-14 on the bias on
#: the four arms (bias up to 59 N m), 1.1e-13 and 3.4e-13 on the random tree
#: (bias up to 584 N m); a wrong inertia frame was a 7.4e-3 error in M.
DYNAMICS_TOLERANCE = 1e-12
#: Largest |q_mujoco - q_toolkit| of the same closed loop, in rad: the same
#: RK4 steps on the same model by different code (measured 1.4e-15 on the
#: Kinova, 1.4e-17 on the UR5 over 0.3 s). It needs tracking errors well
#: above 1e-8 rad on continuous joints: below, Pinocchio's SO(2) difference
#: returns 0 when the relative rotation's trace rounds above 2, so one ulp
#: of q switches e between 0 and its value (a Kinova whose nominal model is
#: exact tracks to 1e-9 rad and the runs part by 1.3e-10 rad in 1 s).
TRAJECTORY_TOLERANCE = 1e-12
PERIOD = 1e-3
STEP = 1e-4
DURATION = 0.3
PANDA_FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]


def random_tree(rng):
    """A branching arm of every joint type the twin converts, shape nq 8, nv 6.

    Joint 1 carries two branches: an unaligned revolute then a continuous
    joint about y; an unaligned prismatic, a prismatic along x and an
    unaligned continuous joint. Random placements and inertias.
    """

    def unit():
        axis = rng.normal(size=3)
        return axis / np.linalg.norm(axis)

    def inertia(mass):
        rotation = pin.exp3(rng.normal(size=3))
        moments = rng.uniform(1.0, 2.0, 3) * 1e-2  # triangle inequality holds
        return pin.Inertia(
            mass, rng.normal(size=3) * 0.1, rotation @ np.diag(moments) @ rotation.T
        )

    model = pin.Model()
    joints = [
        (0, pin.JointModelRZ()),
        (1, pin.JointModelRevoluteUnaligned(unit())),
        (2, pin.JointModelRUBY()),
        (1, pin.JointModelPrismaticUnaligned(unit())),
        (4, pin.JointModelPX()),
        (5, pin.JointModelRevoluteUnboundedUnaligned()),
    ]
    for i, (parent, joint) in enumerate(joints, start=1):
        placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.3)
        j = model.addJoint(parent, joint, placement, f"joint{i}")
        model.appendBodyToJoint(j, inertia(1.0 + i), pin.SE3.Identity())
    model.armature[:] = rng.uniform(0.01, 0.1, model.nv)
    model.damping[:] = rng.uniform(0.1, 1.0, model.nv)
    model.friction[:] = rng.uniform(0.1, 1.0, model.nv)
    return RobotModel(model, name="tree")


ARMS = {
    "scara": lambda: load_scara(),
    "ur5": lambda: RobotModel.from_example_robot_data("ur5").with_armature(0.05),
    "panda": lambda: RobotModel.from_example_robot_data(
        "panda", locked_joints=PANDA_FINGERS
    ),
    # six continuous joints: q is (cos, sin) pairs, nq = 9, nv = 6
    "kinova": lambda: RobotModel.from_example_robot_data("kinova"),
    "tree": lambda: random_tree(np.random.default_rng(7)),
}


def mass_matrix(model, data):
    """MuJoCo's M(q), shape (nv, nv), column by column through mj_mulM.

    (mj_fullM's arguments changed between MuJoCo 3 and 4; M times the unit
    vectors is the same matrix under both.)
    """
    columns = []
    for unit in np.eye(model.nv):
        column = np.zeros(model.nv)
        mujoco.mj_mulM(model, data, column, unit)
        columns.append(column)
    return np.column_stack(columns)


@pytest.mark.parametrize("name", list(ARMS))
def test_twin_mass_matrix_and_bias_forces_are_pinocchios(name):
    robot = ARMS[name]()
    twin = mujoco_model(robot)
    coordinates = TwinCoordinates.of(robot, twin)
    dofs = coordinates.dofs
    data = mujoco.MjData(twin)
    model = robot.model
    pin_data = model.createData()
    rng = np.random.default_rng(11)
    velocities = [np.zeros(robot.nv)] + [
        rng.uniform(-3.0, 3.0, robot.nv) for _ in range(4)
    ]
    for v in velocities:
        q = pin.integrate(model, pin.neutral(model), rng.uniform(-3.0, 3.0, robot.nv))
        data.qpos[:] = coordinates.qpos(q)
        data.qvel[dofs] = v
        mujoco.mj_forward(twin, data)
        expected = pin.crba(model, pin_data, q)  # armature on its diagonal
        expected = np.triu(expected) + np.triu(expected, 1).T
        M = mass_matrix(twin, data)[np.ix_(dofs, dofs)]
        assert np.abs(M - expected).max() < DYNAMICS_TOLERANCE
        bias = pin.nonLinearEffects(model, pin_data, q, v)  # C(q, v) v + g(q)
        assert np.abs(data.qfrc_bias[dofs] - bias).max() < DYNAMICS_TOLERANCE
        # viscous damping, evaluated by MuJoCo as a passive force
        np.testing.assert_allclose(
            data.qfrc_passive[dofs], -robot.viscous * v, rtol=0, atol=1e-15
        )
        # the loop of a nonzero state is a real check, not 0 == 0
        assert np.abs(bias).max() > 1e-3


def test_twin_carries_friction_only_as_asked():
    robot = ARMS["tree"]()
    applied = mujoco_model(robot)
    constraint = mujoco_model(robot, coulomb="frictionloss")
    dofs = TwinCoordinates.of(robot, constraint).dofs
    assert not np.any(applied.dof_frictionloss)
    np.testing.assert_array_equal(constraint.dof_frictionloss[dofs], robot.coulomb)
    np.testing.assert_array_equal(applied.dof_armature[dofs], robot.armature)
    np.testing.assert_array_equal(applied.opt.gravity, robot.model.gravity.linear)


def test_continuous_angle_and_cos_sin_convert_both_ways():
    robot = ARMS["kinova"]()
    coordinates = TwinCoordinates.of(robot, mujoco_model(robot))
    angles = np.array([0.3, -2.9, 3.1, 0.0, -0.7, 1.6])
    q = np.empty(robot.nq)
    for j in range(1, robot.model.njoints):
        joint = robot.model.joints[j]
        angle = angles[joint.idx_v]
        q[joint.idx_q : joint.idx_q + joint.nq] = (
            (np.cos(angle), np.sin(angle)) if joint.nq == 2 else angle
        )
    qpos = coordinates.qpos(q)
    np.testing.assert_allclose(qpos[coordinates.dofs], angles, rtol=0, atol=1e-15)
    np.testing.assert_allclose(coordinates.q(qpos), q, rtol=0, atol=1e-16)


def test_unsupported_joints_and_massless_bodies_are_refused_by_name():
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    model.appendBodyToJoint(j, pin.Inertia.FromSphere(1.0, 0.1), pin.SE3.Identity())
    with pytest.raises(UnsupportedModelError, match="joint 'ball' is a JointModelSp"):
        mujoco_model(RobotModel(model))
    model = pin.Model()
    first = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "empty")
    second = model.addJoint(first, pin.JointModelRY(), pin.SE3.Identity(), "loaded")
    model.appendBodyToJoint(
        second, pin.Inertia.FromSphere(1.0, 0.1), pin.SE3(np.eye(3), np.ones(3))
    )
    with pytest.raises(UnsupportedModelError, match=r"joint 'empty' has mass 0\.0 kg"):
        mujoco_model(RobotModel(model))


def test_bad_options_and_a_foreign_model_raise_naming_them():
    robot = ARMS["scara"]()
    with pytest.raises(ConfigurationError, match="coulomb must be one of"):
        mujoco_model(robot, coulomb="sign")
    with pytest.raises(ConfigurationError, match="integrator must be one of"):
        mujoco_model(robot, integrator="rk4")
    with pytest.raises(ConfigurationError, match="timestep must be"):
        mujoco_model(robot, timestep=0.0)
    with pytest.raises(ConfigurationError, match="nv = 6, the robot's is 4"):
        TwinCoordinates.of(robot, mujoco_model(ARMS["ur5"]()))


def test_importing_the_module_leaves_mujoco_unloaded():
    # a fresh interpreter: this one has long imported MuJoCo
    probe = "import sys, robust_ctrl.mujoco; print('mujoco' in sys.modules)"
    result = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "False"


def test_missing_mujoco_names_the_extra(monkeypatch):
    find_spec = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *args: None if name == "mujoco" else find_spec(name, *args),
    )
    with pytest.raises(
        ConfigurationError, match=r"pip install 'robust_ctrl\[mujoco\]'"
    ):
        mujoco_model(ARMS["scara"]())


def problem_of(name, **fields):
    """SMC-ready problem on arm ``name``: 1 kHz, 1e-4 s RK4, friction declared.

    Rotors of 0.05 kg m^2 (without them the Kinova's wrist is beyond the
    1 kHz zero-order-hold limit). The URDFs ship no friction; the true arm
    gets 1-3 N m of Coulomb and 0.5-2 N m s / rad of viscous friction so
    that the twin's friction path carries real torque.
    """
    robot = ARMS[name]().with_armature(0.05)
    true = robot.copy()
    true.model.friction[:] = np.linspace(1.0, 3.0, robot.nv)
    true.model.damping[:] = np.linspace(0.5, 2.0, robot.nv)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignWarning)
        return TrackingProblem.for_robot(
            robot,
            true,
            control_period=PERIOD,
            physics_step=STEP,
            duration=DURATION,
            **fields,
        )


@pytest.fixture(scope="module")
def kinova_smc():
    problem = problem_of("kinova")
    return problem, problem.run("smc_sat")


def test_mujoco_rk4_run_of_the_designed_smc_is_the_toolkits(kinova_smc):
    problem, log = kinova_smc
    twin = run_in_mujoco(problem, "smc_sat")
    assert twin.q.shape == log.q.shape == (round(DURATION / PERIOD) + 1, 9)
    np.testing.assert_array_equal(twin.t, log.t)
    assert np.abs(twin.q - log.q).max() < TRAJECTORY_TOLERANCE
    assert np.abs(twin.dq - log.dq).max() < TRAJECTORY_TOLERANCE / STEP
    np.testing.assert_allclose(twin.e, log.e, rtol=0, atol=TRAJECTORY_TOLERANCE)
    # a tracking loop, not two equal runs that diverged
    assert np.abs(log.e).max() < 0.05


def test_mujoco_euler_is_the_toolkits_semi_implicit_euler():
    problem = problem_of(
        "ur5", integrator="semi_implicit_euler", coulomb_model="smooth"
    )
    log = problem.run("pd")
    twin = run_in_mujoco(problem, "pd")
    assert np.abs(twin.q - log.q).max() < TRAJECTORY_TOLERANCE


def test_mujoco_frictionloss_is_a_model_difference_reported_beside_it(
    kinova_smc, record_property
):
    problem, log = kinova_smc
    twin = run_in_mujoco(problem, "smc_sat", coulomb="frictionloss")
    robot = problem.true.model
    gap = np.abs(
        [pin.difference(robot, a, b) for a, b in zip(log.q, twin.q, strict=True)]
    ).max(axis=0)
    error = np.abs(log.e).max(axis=0)
    error_ratio = np.abs(twin.e).max() / np.abs(log.e).max()
    record_property("frictionloss_gap_rad", gap.tolist())
    record_property("toolkit_max_error_rad", error.tolist())
    record_property("frictionloss_over_toolkit_max_error", float(error_ratio))
    print(
        f"frictionloss: max |q - q_toolkit| per joint {gap} rad beside the "
        f"toolkit's max |e| {error} rad; max |e| frictionloss / toolkit "
        f"{error_ratio:.3f}"
    )
    # a model difference, six orders above the twin's rounding ...
    assert gap.max() > 1e6 * TRAJECTORY_TOLERANCE
    # ... and below the error the law leaves anyway: MuJoCo's friction force
    # is confined to [-h, h] like h sgn(dq) and differs from it only while a
    # joint reverses or sticks, a torque of at most 2 h that the SMC, inside
    # its zero-order-hold limit, rejects as it rejects the mismatch
    # (measured: at most 0.19 of the error, on joint 2)
    assert np.all(gap < error)


def test_run_refusals_name_the_setting(kinova_smc):
    problem, _ = kinova_smc
    with pytest.raises(ConfigurationError, match=r"problem\.disturbance must be None"):
        run_in_mujoco(
            dataclasses.replace(problem, disturbance=lambda t, q, v: np.zeros(6)),
            "pd",
        )
    with pytest.raises(ConfigurationError, match="coulomb_sign must be 'per_step'"):
        run_in_mujoco(dataclasses.replace(problem, coulomb_sign="per_stage"), "pd")
    with pytest.raises(
        ConfigurationError, match=r"control_period = 0\.001 s must be a whole number of"
    ):
        run_in_mujoco(problem, "pd", timestep=3e-4)
    with pytest.raises(ConfigurationError, match=r"duration = 0\.0105 s must be"):
        run_in_mujoco(problem, "pd", 0.0105)


class Shove(Controller):
    """A constant torque on the first joint, whatever the state."""

    def __init__(self, nv, torque):
        self.nv = nv
        self.gamma = np.ones(nv)
        self.torque = np.zeros(nv)
        self.torque[0] = torque

    def compute(self, x):
        return self.torque

    def velocity_gain(self, x):
        return np.zeros((self.nv, self.nv))


def test_a_run_past_the_divergence_speed_stops_with_its_log(kinova_smc):
    problem, _ = kinova_smc
    # 1e4 N m unclipped on the base joint: hundreds of rad/s^2 per period
    fast = dataclasses.replace(problem, effort_limits=False, divergence_speed=50.0)
    with pytest.raises(
        SimulationDiverged, match=r"on 'j2s6s200_joint_1' \(index 0"
    ) as e:
        run_in_mujoco(fast, Shove(6, 1e4))
    failure = e.value
    assert failure.joint == 0
    # the log stops at the last instant within the limit
    assert failure.log.t[-1] == pytest.approx(failure.time - PERIOD)
    assert np.abs(failure.log.dq).max() <= 50.0
    assert failure.log.e.shape == (failure.log.t.size, 6)


def test_an_auto_step_problem_is_refused_without_a_timestep():
    # MuJoCo's fixed step cannot repeat substeps chosen per run and period
    robot = RobotModel.from_example_robot_data("ur5").with_armature(0.05)
    problem = TrackingProblem.for_robot(robot, control_period=1e-3, duration=0.01)
    with pytest.raises(ConfigurationError, match="physics_step='auto'"):
        run_in_mujoco(problem, "pd")


def test_a_lagged_motor_is_a_filter_actuator_that_follows_the_toolkit():
    from robust_ctrl.model.motor import JointMotor

    lag = np.array([3e-3, 0.0, 2e-3, 1e-3])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignWarning)
        problem = TrackingProblem.for_robot(
            load_scara(), control_period=PERIOD, duration=DURATION, physics_step=STEP
        )
    problem = dataclasses.replace(
        problem, true=problem.true.with_motor(JointMotor(4, time_constant=lag))
    )
    model = mujoco_model(problem.true)
    filtered = model.actuator_dyntype == mujoco.mjtDyn.mjDYN_FILTER
    assert filtered.tolist() == [True, False, True, True]
    assert np.array_equal(model.actuator_dynprm[:, 0], lag)
    twin = run_in_mujoco(problem, "pd")
    log = problem.run("pd")
    # MuJoCo's RK4 integrates the lag the toolkit solves exactly: measured
    # 1.9e-12 rad apart over 0.3 s (without the lag in the twin, 1.2e-4)
    np.testing.assert_allclose(twin.e, log.e, rtol=0, atol=1e-10)


@pytest.mark.parametrize("field", ["delay", "resolution"])
def test_a_motor_delay_or_resolution_is_refused_naming_it(field):
    from robust_ctrl.model.motor import JointMotor

    robot = load_scara().with_motor(JointMotor(4, **{field: [0.0, 1e-4, 0.0, 0.0]}))
    with pytest.raises(
        UnsupportedModelError, match=rf"robot\.motor\.{field} .* 'joint2'"
    ):
        mujoco_model(robot)
