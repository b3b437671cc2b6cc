from pathlib import Path

import numpy as np
import pytest

from robust_ctrl.analysis.report import DesignReport
from robust_ctrl.closed_loop.online import OnlineController
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.simulation import simulate
from robust_ctrl.controllers.base import Controller
from robust_ctrl.controllers.registry import make_controller
from robust_ctrl.design.basis import DesignBasis
from robust_ctrl.engine.metrics import integral_absolute_error
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.nominal import NominalModel
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import UncertaintyDistribution, paper_uncertainty
from robust_ctrl.mujoco import run_in_mujoco
from robust_ctrl.paper import paper_reference
from robust_ctrl.reference.joint_space import Sinusoid
from robust_ctrl.reference.poses import default_reference

URDF = Path(__file__).resolve().parents[1] / "urdf" / "scara.urdf"
PERIOD = 1e-3
STEP = 1e-4
DURATION = 1.0
#: The stateful laws and SMC. Gains designed for 1 kHz: the paper's kd = 60
#: on the SCARA's joint 4 is stable under zero-order hold only below about
#: 6e-4 s.
LAWS = ("adaptive_additive", "adaptive_switching", "pid", "smc_sat", "smc_sgn")
STATEFUL = ("adaptive_additive", "adaptive_switching", "pid")


def designed(robot, reference, name):
    """Controller ``name`` with gains designed for 1 kHz (+-15 % declared)."""
    basis = DesignBasis.build(
        robot, reference, UncertaintyDistribution(), PERIOD, duration=DURATION
    )
    parameters = DesignReport.design(basis, [name]).parameters(name)
    return make_controller(name, NominalModel(robot), parameters)


def closed_loop(robot, true, reference, name):
    """(law, log of simulate) for controller ``name`` on ``true``, at 1 kHz."""
    law = designed(robot, reference, name)
    log = simulate(
        Plant.from_model(true),
        law,
        reference,
        DURATION,
        control_period=PERIOD,
        physics_step=STEP,
    )
    return law, log


def replay(online, log):
    """The torques ``online`` gives at every logged instant, shape (T, nv)."""
    return np.array(
        [online(t, q, dq) for t, q, dq in zip(log.t, log.q, log.dq, strict=True)]
    )


@pytest.fixture(scope="module")
def scara_runs(scara):
    reference = paper_reference()
    true = paper_uncertainty(scara)
    return reference, {name: closed_loop(scara, true, reference, name) for name in LAWS}


@pytest.fixture(scope="module")
def pendulum_runs():
    robot = RobotModel.from_example_robot_data("double_pendulum_continuous")
    assert (robot.nq, robot.nv) == (4, 2)
    reference = default_reference(robot.model)
    true = paper_uncertainty(robot, links=(0, 1))
    names = ("adaptive_additive", "pid", "smc_sat")
    return (
        robot,
        reference,
        {name: closed_loop(robot, true, reference, name) for name in names},
    )


@pytest.mark.parametrize("name", LAWS)
def test_replay_with_the_control_period_is_the_simulators_torque_bit_for_bit(
    scara, scara_runs, name
):
    reference, runs = scara_runs
    law, log = runs[name]
    online = OnlineController(law, reference, scara, control_period=PERIOD)
    assert np.array_equal(replay(online, log), log.tau)


@pytest.mark.parametrize("name", LAWS)
def test_replay_with_elapsed_time_differs_from_simulator_by_rounding_only(
    scara, scara_runs, name
):
    # t_k - t_{k-1} of the times k T is T up to one rounding (~1e-19 s), which
    # forward Euler integrates: ~1e-16 relative on the state, none on SMC
    reference, runs = scara_runs
    law, log = runs[name]
    tau = replay(OnlineController(law, reference, scara), log)
    if name in STATEFUL:
        np.testing.assert_allclose(tau, log.tau, rtol=0, atol=1e-10)
    else:
        assert np.array_equal(tau, log.tau)


@pytest.mark.parametrize("name", ["adaptive_additive", "pid", "smc_sat"])
def test_replay_on_continuous_joints_is_bit_for_bit(pendulum_runs, name):
    robot, reference, runs = pendulum_runs
    law, log = runs[name]
    # a bare pinocchio.Model is accepted too
    online = OnlineController(law, reference, robot.model, control_period=PERIOD)
    assert np.array_equal(replay(online, log), log.tau)


def test_reset_gives_a_bit_identical_second_replay(scara, scara_runs):
    reference, runs = scara_runs
    law, log = runs["adaptive_additive"]
    online = OnlineController(law, reference, scara, control_period=PERIOD)
    first = replay(online, log)
    online.reset()
    assert np.array_equal(replay(online, log), first)


def test_rejected_call_changes_nothing(scara, scara_runs):
    reference, runs = scara_runs
    law, log = runs["pid"]
    online = OnlineController(law, reference, scara, control_period=PERIOD)
    tau = []
    for k, (t, q, dq) in enumerate(zip(log.t, log.q, log.dq, strict=True)):
        if k % 7 == 3:
            with pytest.raises(ValueError, match="q must be finite"):
                online(t, np.full(4, np.nan), dq)
        tau.append(online(t, q, dq))
    assert np.array_equal(np.array(tau), log.tau)


def test_repeated_time_does_not_advance_the_law(scara, scara_runs):
    reference, runs = scara_runs
    law, log = runs["adaptive_additive"]
    online = OnlineController(law, reference, scara)
    online(log.t[0], log.q[0], log.dq[0])
    before = law.state
    online(log.t[0], log.q[0], log.dq[0])
    assert np.array_equal(law.state, before)


class ConstantLaw(Controller):
    """Returns a fixed array whatever the state."""

    def __init__(self, nv, torque):
        self.nv = nv
        self.gamma = np.ones(nv)
        self.torque = np.asarray(torque, dtype=float)

    def compute(self, x):
        return self.torque

    def velocity_gain(self, x):
        return np.zeros((self.nv, self.nv))


@pytest.fixture
def online_pd(scara):
    reference = paper_reference()
    law = designed(scara, reference, "pd")
    return OnlineController(law, reference, scara, control_period=PERIOD)


@pytest.mark.parametrize(
    ("t", "q", "v", "message"),
    [
        (0.0, np.zeros(3), np.zeros(4), r"q must have shape \(4,\), got \(3,\)"),
        (0.0, np.zeros((4, 1)), np.zeros(4), r"q must have shape \(4,\)"),
        (0.0, np.zeros(4), np.zeros(5), r"v must have shape \(4,\), got \(5,\)"),
        (0.0, [0, 0, np.inf, 0], np.zeros(4), "q must be finite"),
        (0.0, np.zeros(4), [np.nan, 0, 0, 0], "v must be finite"),
        (np.nan, np.zeros(4), np.zeros(4), "t must be finite"),
        (np.inf, np.zeros(4), np.zeros(4), "t must be finite"),
    ],
)
def test_bad_arguments_raise_naming_them(online_pd, t, q, v, message):
    with pytest.raises(ConfigurationError, match=message):
        online_pd(t, q, v)


def test_time_going_back_or_off_the_period_raises(online_pd):
    online_pd(0.5, np.zeros(4), np.zeros(4))
    with pytest.raises(
        ConfigurationError, match=r"t must not be earlier .* t = 0\.5 s"
    ):
        online_pd(0.4, np.zeros(4), np.zeros(4))
    with pytest.raises(
        ConfigurationError,
        match=r"t must be a whole number of control_period = 0\.001 s after",
    ):
        online_pd(0.5015, np.zeros(4), np.zeros(4))
    online_pd(0.501, np.zeros(4), np.zeros(4))


def test_sizes_that_disagree_raise_in_init(scara):
    reference = paper_reference()
    pendulum = RobotModel.from_example_robot_data("double_pendulum_continuous")
    with pytest.raises(ValueError, match="law has nv = 2, model has nv = 4"):
        OnlineController(ConstantLaw(2, np.zeros(2)), reference, scara)
    with pytest.raises(ValueError, match=r"reference has \(nq, nv\) = \(3, 3\)"):
        OnlineController(
            ConstantLaw(4, np.zeros(4)), Sinusoid(np.zeros(3), np.ones(3)), scara
        )
    with pytest.raises(ValueError, match=r"reference has \(nq, nv\) = \(4, 4\), mod"):
        OnlineController(ConstantLaw(2, np.zeros(2)), reference, pendulum)
    with pytest.raises(ValueError, match="control_period must be a finite number"):
        OnlineController(
            ConstantLaw(4, np.zeros(4)), reference, scara, control_period=0.0
        )


@pytest.mark.parametrize(
    ("torque", "message"),
    [
        (np.zeros(3), r"torque of shape \(3,\), expected \(4,\), at t = 0\.25 s"),
        ([0.0, np.nan, 0.0, 0.0], r"non-finite torque .* \(index 1\) at t = 0\.25 s"),
    ],
)
def test_faulty_law_raises_with_the_time(scara, torque, message):
    online = OnlineController(ConstantLaw(4, torque), paper_reference(), scara)
    with pytest.raises(ValueError, match=message):
        online(0.25, np.zeros(4), np.zeros(4))


def test_returned_torque_is_a_fresh_array(scara):
    law = ConstantLaw(4, np.ones(4))
    online = OnlineController(law, paper_reference(), scara)
    online(0.0, np.zeros(4), np.zeros(4))[:] = 7.0
    assert np.array_equal(law.torque, np.ones(4))


# --- MuJoCo driven through the online API ----------------------------------

#: MuJoCo and robust_ctrl take the same RK4 steps on the same rigid-body model
#: with different code, so the trajectories differ by rounding (measured
#: 3e-17 to 6e-17 rad here); 1e-10 leaves six orders of margin for other
#: machines and versions, while a modelling difference (a mass off by 1e-9
#: relative) would exceed it.
MUJOCO_TOLERANCE = 1e-10


@pytest.mark.parametrize("name", ["smc_sat", "adaptive_additive"])
def test_mujoco_driven_online_follows_the_toolkits_simulation(name):
    # urdf/scara.urdf in both engines, its Coulomb friction applied per step
    # (the simulator's default) through qfrc_applied
    robot = RobotModel.from_urdf(URDF)
    problem = TrackingProblem.for_robot(
        robot,
        reference=paper_reference(),
        control_period=PERIOD,
        physics_step=STEP,
        duration=DURATION,
        controllers=[name],
    )
    log = problem.run(name)
    twin = run_in_mujoco(problem, name)
    assert twin.q.shape == log.q.shape
    assert np.abs(twin.q - log.q).max() < MUJOCO_TOLERANCE
    iae_mujoco = integral_absolute_error(log.t, log.q_ref - twin.q)
    # the loop tracks (not a trivially equal pair of diverged runs)
    assert np.all(iae_mujoco < 0.05)
    np.testing.assert_allclose(
        iae_mujoco,
        integral_absolute_error(log.t, log.e),
        rtol=0,
        atol=MUJOCO_TOLERANCE * DURATION,
    )
