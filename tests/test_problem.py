"""Any Pinocchio robot: example-robot-data arms through the generic entry points."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.controllers.registry import make_controller
from robust_ctrl.errors import UnsupportedModelError
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import add_payload, paper_uncertainty, scale_links
from robust_ctrl.paper import paper_reference
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.reference.joint_space import Sinusoid

ROBOTS = ("ur5", "panda", "double_pendulum_continuous")
#: Panda's second finger mimics the first: the arm is loaded with both locked.
LOCKED = {"panda": ["panda_finger_joint1", "panda_finger_joint2"]}


def load(name):
    return RobotModel.from_example_robot_data(name, locked_joints=LOCKED.get(name))


@pytest.fixture(scope="module", params=ROBOTS)
def problem(request):
    return TrackingProblem.for_robot(
        load(request.param), duration=0.5, control_period=1e-3
    )


def test_every_controller_closes_the_loop_on_the_nominal_plant(problem):
    limit = problem.plant().effort_limit
    for name in CONTROLLER_NAMES:
        log = problem.run(name)  # raises SimulationDiverged otherwise
        assert np.abs(log.e).max() < 0.5, name
        if limit is not None:
            assert np.all(np.abs(log.tau) <= limit), name


def test_computed_torque_with_exact_model_tracks_to_discretization_error(problem):
    # Started on the reference, exact knowledge leaves only zero-order hold:
    # the error is first order in the control period.
    errors = []
    for period in (problem.control_period, problem.control_period / 2):
        p = TrackingProblem.for_robot(
            problem.nominal, duration=0.5, control_period=period, effort_limits=False
        )
        errors.append(np.abs(p.run("computed_torque").e).max())
    assert errors[0] < 1e-3
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.1)


def test_errors_match_pin_difference_when_nq_differs_from_nv():
    robot = RobotModel.from_example_robot_data("double_pendulum_continuous")
    assert (robot.nq, robot.nv) == (4, 2)
    log = TrackingProblem.for_robot(robot, duration=0.2, control_period=1e-3).run(
        "pd_smc"
    )
    assert log.q.shape[1] == 4 and log.e.shape[1] == 2
    for k in range(0, log.t.shape[0], 50):
        np.testing.assert_allclose(
            log.e[k], pin.difference(robot.model, log.q[k], log.q_ref[k]), atol=1e-15
        )
    norms = log.q[:, 0] ** 2 + log.q[:, 1] ** 2
    np.testing.assert_allclose(norms, 1.0, atol=1e-12)


def test_payload_and_mass_mismatch_on_ur5_is_felt_by_computed_torque():
    robot = RobotModel.from_example_robot_data("ur5")
    true = add_payload(scale_links(robot, mass=np.full(6, 1.15)), "tool0", 2.0)
    exact = TrackingProblem.for_robot(robot, duration=0.5, control_period=1e-3).run(
        "computed_torque"
    )
    mismatched = TrackingProblem.for_robot(
        robot, true=true, duration=0.5, control_period=1e-3
    )
    for name in CONTROLLER_NAMES:
        mismatched.run(name)  # closes the loop despite the mismatch
    felt = np.abs(mismatched.run("computed_torque").e).max()
    assert felt > 100 * np.abs(exact.e).max()


def test_scara_generic_path_is_bit_identical_to_scara_path():
    from pathlib import Path

    scenario = PaperScenario(duration=0.2)
    specific = scenario.problem().run("adaptive_additive")
    urdf = Path(__file__).resolve().parents[1] / "urdf" / "scara.urdf"
    robot = RobotModel.from_urdf(urdf)
    generic = TrackingProblem.for_robot(
        robot,
        true=paper_uncertainty(robot),
        reference=paper_reference(),
        parameters=scenario.parameters(),
        duration=0.2,
        control_period=1e-4,
        physics_step=None,  # the design's fixed step, as the paper's path
        effort_limits=False,
    ).run("adaptive_additive")
    np.testing.assert_array_equal(specific.q, generic.q)
    np.testing.assert_array_equal(specific.tau, generic.tau)


def test_floating_base_robot_is_refused():
    with pytest.raises(UnsupportedModelError, match="floating-base"):
        RobotModel.from_example_robot_data("solo12")


def test_unknown_robot_joint_and_wrong_sizes_are_refused(scara):
    with pytest.raises(ValueError, match="no robot 'r2d2'"):
        RobotModel.from_example_robot_data("r2d2")
    with pytest.raises(ValueError, match="joint 'elbow' does not exist"):
        scale_links(scara, mass={"elbow": 1.1})
    robot = RobotModel.from_example_robot_data("ur5")
    with pytest.raises(ValueError, match=r"reference has \(nq, nv\) = \(4, 4\)"):
        TrackingProblem.for_robot(robot, reference=paper_reference())
    with pytest.raises(ValueError, match=r"kp must have shape \(6,\)"):
        TrackingProblem.for_robot(
            robot, control_period=1e-3, parameters={"pd": {"kp": np.ones(4)}}
        )
    with pytest.raises(ValueError, match="true model joints"):
        TrackingProblem.for_robot(robot, true=scara)
    with pytest.raises(ValueError, match="unknown controller 'lqr'"):
        TrackingProblem.for_robot(robot, duration=0.1, control_period=1e-3).controller(
            "lqr"
        )
    with pytest.raises(ValueError, match=r"amplitude must have shape|reference has"):
        TrackingProblem.for_robot(robot, reference=Sinusoid(np.zeros(5), np.ones(5)))


def test_named_mass_factor_changes_only_that_link(scara):
    robot = scale_links(scara, mass={"joint3": 2.0})
    masses = [robot.model.inertias[j].mass for j in range(1, 5)]
    np.testing.assert_allclose(masses, [15.0, 12.0, 6.0, 3.0])


def test_make_controller_refuses_mismatched_gains(scara):
    from robust_ctrl.model.nominal import NominalModel

    with pytest.raises(ValueError, match=r"kp must have shape \(4,\), got \(6,\)"):
        make_controller("pd", NominalModel(scara), {"kp": np.ones(6), "kd": 1.0})
    with pytest.raises(ValueError, match=r"parameters of 'pd'.*'k'"):
        make_controller("pd", NominalModel(scara), {"kp": 1.0, "kd": 1.0, "k": 1.0})


def test_run_options_live_in_one_place_and_read_as_attributes(scara):
    from robust_ctrl.engine.options import RunOptions
    from robust_ctrl.engine.sensor import Sensor
    from robust_ctrl.errors import ConfigurationError

    problem = TrackingProblem.for_robot(
        scara, duration=0.1, control_period=1e-3, integrator="semi_implicit_euler"
    )
    options = problem.options
    assert isinstance(options, RunOptions)
    assert problem.control_period == options.control_period == 1e-3
    assert problem.physics_step == options.step
    assert 1e-3 / problem.physics_step == pytest.approx(options.substeps)
    assert problem.integrator == "semi_implicit_euler"
    sensor = Sensor(position_noise=1e-4)
    noisy = dataclasses.replace(problem, sensor=sensor, engine="python")
    assert noisy.sensor is sensor and noisy.options.sensor is sensor
    assert noisy.engine == "python" and noisy.integrator == "semi_implicit_euler"
    assert problem.sensor is None  # replace made a new problem
    finer = dataclasses.replace(problem, physics_step=1e-4)
    assert finer.options.substeps == 10 and finer.nominal is problem.nominal
    # the gains and their ZOH checks were designed for 1e-3 s: another period
    # needs another design, not the old gains
    with pytest.raises(ConfigurationError, match=r"design was made for \(0\.001 s\)"):
        dataclasses.replace(problem, control_period=5e-4, physics_step=5e-4)
    # given gains (Section 6's) hold at any rate: the simulator checks them
    paper = PaperScenario(duration=0.01).problem()
    slower = dataclasses.replace(paper, control_period=2e-4, physics_step=2e-4)
    assert slower.control_period == 2e-4 and not slower.design.for_the_rate
    with pytest.raises(ConfigurationError, match="'intgrator'"):
        dataclasses.replace(problem, intgrator="rk4")


def test_paper_scenario_folds_its_run_keywords_into_its_options():
    from robust_ctrl.engine.options import RunOptions
    from robust_ctrl.errors import ConfigurationError

    scenario = PaperScenario(
        duration=0.2, control_period=2e-4, physics_step=1e-4, engine="python"
    )
    assert scenario.options == RunOptions(
        control_period=2e-4, physics_step=1e-4, engine="python"
    )
    assert (scenario.control_period, scenario.physics_step) == (2e-4, 1e-4)
    problem = scenario.problem()
    assert problem.options == scenario.options
    conditions = scenario.conditions()
    assert conditions["control_period"] == 2e-4
    assert conditions["physics_step"] == 1e-4
    assert conditions["engine"] == "python" and conditions["duration"] == 0.2
    # the physics step defaults to the control period, as everywhere
    assert PaperScenario(control_period=5e-4).physics_step == 5e-4
    with pytest.raises(ConfigurationError, match="initial_state"):
        PaperScenario(initial_state="moving")
    with pytest.raises(ConfigurationError, match="'period'"):
        PaperScenario(period=1e-4)
