"""Task-space references: inverse kinematics with consistent q, dq, ddq."""

import math
import pickle
import warnings

import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl import RobotModel, TrackingProblem
from robust_ctrl.closed_loop.track import settled_task_error, task_space_error
from robust_ctrl.errors import ConfigurationError, DesignWarning
from robust_ctrl.model.uncertainty import scale_links
from robust_ctrl.reference.poses import default_reference
from robust_ctrl.reference.task_space import TaskSpaceReference

#: A UR5 pose with the elbow bent (its neutral pose is stretched: singular).
UR5_POSE = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
PANDA_FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]


@pytest.fixture(scope="module")
def ur5():
    return RobotModel.from_example_robot_data("ur5").with_armature(0.05)


@pytest.fixture(scope="module")
def panda():
    return RobotModel.from_example_robot_data(
        "panda", locked_joints=PANDA_FINGERS
    ).with_armature(0.05)


def placement(robot, frame, q):
    """The frame's placement by Pinocchio's forward kinematics, not the module's."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q, dtype=float))
    return data.oMf[robot.model.getFrameId(frame)]


def positions(robot, frame, q):
    return np.array([placement(robot, frame, row).translation for row in q])


def circle_points(center, radius, frequency, times):
    """The circle in the xy plane by its formula: p = c + r (cos w t, sin w t, 0)."""
    angle = frequency * times
    return center + radius * np.stack(
        [np.cos(angle), np.sin(angle), np.zeros_like(angle)], axis=1
    )


def assert_consistent(reference, times, step=1e-5):
    """dq and ddq equal central differences of q and dq (q through pin.difference)."""
    model = reference.robot.model
    _, dq, ddq = reference.sample_many(times)
    q_plus, dq_plus, _ = reference.sample_many(times + step)
    q_minus, dq_minus, _ = reference.sample_many(times - step)
    velocity = np.array(
        [
            pin.difference(model, a, b) / (2.0 * step)
            for a, b in zip(q_minus, q_plus, strict=True)
        ]
    )
    acceleration = (dq_plus - dq_minus) / (2.0 * step)
    assert np.max(np.abs(dq)) > 0.1 and np.max(np.abs(ddq)) > 0.1
    np.testing.assert_allclose(dq, velocity, atol=1e-7)
    np.testing.assert_allclose(ddq, acceleration, atol=1e-6)


@pytest.fixture(scope="module")
def ur5_circle(ur5):
    return TaskSpaceReference.circle(
        ur5, "tool0", radius=0.1, frequency=math.pi, pose=UR5_POSE, orientation=True
    )


@pytest.fixture(scope="module")
def panda_circle(panda):
    return TaskSpaceReference.circle(
        panda, "panda_hand_tcp", radius=0.1, frequency=math.pi
    )


# off the knots (every 5 ms) and past one period
TIMES = np.linspace(0.0, 2.5, 211) + 1.234e-4


def test_the_frame_draws_the_asked_circle(ur5, ur5_circle):
    center = placement(ur5, "tool0", UR5_POSE).translation
    drawn = positions(ur5, "tool0", ur5_circle.sample_many(TIMES)[0])
    expected = circle_points(center, 0.1, math.pi, TIMES)
    assert np.max(np.linalg.norm(drawn - expected, axis=1)) < 1e-9
    # the orientation is held at the pose's
    held = placement(ur5, "tool0", UR5_POSE).rotation
    for q in ur5_circle.sample_many(TIMES[::20])[0]:
        rotation = placement(ur5, "tool0", q).rotation
        assert np.linalg.norm(pin.log3(held.T @ rotation)) < 1e-9


def test_a_redundant_arm_keeps_its_posture_in_the_null_space(panda, panda_circle):
    q = panda_circle.sample_many(TIMES)[0]
    center = placement(panda, "panda_hand_tcp", panda_circle.task.pose).translation
    drawn = positions(panda, "panda_hand_tcp", q)
    assert (
        np.max(
            np.linalg.norm(drawn - circle_points(center, 0.1, math.pi, TIMES), axis=1)
        )
        < 1e-9
    )
    # the four redundant directions of the 7-DOF arm do not move
    null = panda_circle.task.null
    assert null.shape == (7, 4)
    np.testing.assert_allclose((q - panda_circle.task.pose) @ null, 0.0, atol=1e-12)


@pytest.mark.parametrize("name", ["ur5_circle", "panda_circle"])
def test_circle_velocity_and_acceleration_are_derivatives(name, request):
    reference = request.getfixturevalue(name)
    assert_consistent(reference, TIMES)
    # one period later it is the same point: a circle repeats
    q, dq, ddq = reference.sample_many(TIMES)
    q2, dq2, ddq2 = reference.sample_many(TIMES + 2.0)
    np.testing.assert_allclose(q2, q, atol=1e-12)
    np.testing.assert_allclose(dq2, dq, atol=1e-9)
    np.testing.assert_allclose(ddq2, ddq, atol=1e-8)


def test_a_line_runs_from_start_to_end_at_rest_at_both(ur5):
    start = placement(ur5, "tool0", UR5_POSE).translation
    displacement = np.array([0.1, -0.05, 0.08])
    reference = TaskSpaceReference.line(
        ur5, "tool0", displacement=displacement, duration=0.8, pose=UR5_POSE
    )
    times = np.array([-0.1, 0.0, 0.4, 0.8, 1.0])
    q, dq, _ = reference.sample_many(times)
    drawn = positions(ur5, "tool0", q)
    # quintic time law: s(1/2) = 1/2 exactly; before and after, the ends
    expected = start + np.outer([0.0, 0.0, 0.5, 1.0, 1.0], displacement)
    np.testing.assert_allclose(drawn, expected, atol=1e-9)
    np.testing.assert_allclose(dq[[0, 1, 3, 4]], 0.0, atol=1e-12)
    assert_consistent(reference, np.linspace(0.01, 0.79, 57))
    # every point of the path lies on the segment
    inside = positions(ur5, "tool0", reference.sample_many(np.linspace(0, 0.8, 97))[0])
    offsets = inside - start
    along = offsets @ displacement / (displacement @ displacement)
    np.testing.assert_allclose(offsets, np.outer(along, displacement), atol=1e-9)


def test_waypoints_are_passed_at_their_times(panda):
    start = placement(panda, "panda_hand_tcp", default_reference(panda).origin)
    start = start.translation
    points = start + np.array(
        [[0.0, 0.0, 0.0], [0.05, 0.02, 0.0], [0.05, 0.08, -0.04], [0.0, 0.05, 0.0]]
    )
    times = np.array([0.0, 0.4, 1.0, 1.5])
    reference = TaskSpaceReference.waypoints(panda, "panda_hand_tcp", points, times)
    q, dq, _ = reference.sample_many(times)
    np.testing.assert_allclose(positions(panda, "panda_hand_tcp", q), points, atol=1e-9)
    np.testing.assert_allclose(dq[[0, -1]], 0.0, atol=1e-12)
    assert_consistent(reference, np.linspace(0.01, 1.49, 61))


def test_a_reference_ships_to_a_worker_without_meshes(ur5_circle):
    shipped = pickle.loads(pickle.dumps(ur5_circle))
    assert len(pickle.dumps(ur5_circle)) < 2_000_000
    for a, b in zip(shipped.sample_many(TIMES), ur5_circle.sample_many(TIMES)):
        np.testing.assert_array_equal(a, b)


def test_task_error_is_the_distance_from_the_path(ur5, ur5_circle):
    times = np.linspace(0.0, 1.0, 11)
    q = ur5_circle.sample_many(times)[0]
    assert np.max(ur5_circle.task_error(times)) < 1e-9
    # the arm held at the pose is the radius away from every point of the circle
    still = np.repeat(UR5_POSE[None], len(times), axis=0)
    np.testing.assert_allclose(ur5_circle.task_error(times, still), 0.1, atol=1e-12)
    assert q.shape == (11, 6)


def test_a_path_past_a_joint_limit_is_refused_by_joint_and_time(panda, panda_circle):
    q = panda_circle.sample_many(np.linspace(0.0, 2.0, 401))[0]
    # the same pose, so the same joint path (a new range moves the default one)
    pose = panda_circle.task.pose
    tight = panda.copy()
    tight.model.upperPositionLimit[1] = q[:, 1].max() - 0.01
    with pytest.raises(ConfigurationError, match=r"panda_joint2.*position limits.*t ="):
        TaskSpaceReference.circle(tight, "panda_hand_tcp", 0.1, math.pi, pose=pose)
    slow = panda.copy()
    slow.model.velocityLimit[3] = 0.1
    with pytest.raises(ConfigurationError, match=r"panda_joint4.*velocity limits"):
        TaskSpaceReference.circle(slow, "panda_hand_tcp", 0.1, math.pi, pose=pose)


def test_singular_pose_unreachable_path_and_bad_input_are_refused(ur5, panda, scara):
    # the UR5's neutral pose (default_reference's centre) is stretched out:
    # half the circle about its tool lies beyond reach
    with pytest.raises(ConfigurationError, match=r"did not converge.*pose="):
        TaskSpaceReference.circle(ur5, "tool0", 0.1, math.pi)
    with pytest.raises(ConfigurationError, match=r"did not converge|singularity"):
        TaskSpaceReference.circle(ur5, "tool0", 1.5, math.pi, pose=UR5_POSE)
    with pytest.raises(ConfigurationError, match="frame 'nope' does not exist"):
        TaskSpaceReference.circle(ur5, "nope", 0.1, math.pi, pose=UR5_POSE)
    with pytest.raises(ConfigurationError, match="radius"):
        TaskSpaceReference.circle(ur5, "tool0", -0.1, math.pi, pose=UR5_POSE)
    with pytest.raises(ConfigurationError, match="exactly one of end and displacement"):
        TaskSpaceReference.line(ur5, "tool0", pose=UR5_POSE)
    with pytest.raises(
        ConfigurationError, match=r"6 rows.*4 joints.*orientation=False"
    ):
        TaskSpaceReference.circle(scara, "tool0", 0.05, 1.0, orientation=True)
    with pytest.raises(ConfigurationError, match="strictly increasing"):
        TaskSpaceReference.waypoints(
            panda, "panda_hand_tcp", np.zeros((2, 3)), [0.0, 0.0]
        )


@pytest.mark.parametrize(
    ("robot", "frame", "pose"),
    [("ur5", "tool0", UR5_POSE), ("panda", "panda_hand_tcp", None)],
)
def test_a_tool_circle_is_tracked_within_two_millimetres(robot, frame, pose, request):
    """Issue 20: 10 cm at pi rad/s, designed SMC (sat), 1 kHz, <= 2 mm after 1 s."""
    arm = request.getfixturevalue(robot)
    reference = TaskSpaceReference.circle(arm, frame, 0.1, math.pi, pose=pose)
    heavier = scale_links(arm, mass=np.full(len(arm.joint_names), 1.15))
    with warnings.catch_warnings():
        # the Panda's bandwidth notice on laws other than SMC is not the point
        warnings.simplefilter("ignore", DesignWarning)
        problem = TrackingProblem.for_robot(
            arm, heavier, reference=reference, control_period=1e-3, duration=2.0
        )
    log = problem.run("smc_sat")
    after = log.t >= 1.0
    center = placement(arm, frame, reference.task.pose).translation
    target = circle_points(center, 0.1, math.pi, log.t)
    error = np.linalg.norm(positions(arm, frame, log.q) - target, axis=1)
    assert 0.0 < error[after].max() < 2e-3
    # the module's own measures agree with forward kinematics here
    np.testing.assert_allclose(reference.task_error(log.t, log.q), error, atol=1e-9)
    np.testing.assert_allclose(task_space_error(log, arm, frame), error, atol=1e-9)
    # settled: the second half of the 2 s run
    assert settled_task_error(reference, log) == pytest.approx(error[after].max())


def test_a_prismatic_joint_past_its_limit_is_reported_in_metres():
    # a Cartesian gantry (x, y, z slides, +-0.05 m): a 0.2 m line along x
    # leaves the x slide's range, a length, not an angle
    model = pin.Model()
    parent = 0
    for axis in "XYZ":
        joint = getattr(pin, f"JointModelP{axis}")()
        parent = model.addJoint(parent, joint, pin.SE3.Identity(), f"slide_{axis}")
        body = pin.Inertia.FromSphere(1.0, 0.05)
        model.appendBodyToJoint(parent, body, pin.SE3.Identity())
    model.addFrame(
        pin.Frame("tip", parent, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME)
    )
    model.lowerPositionLimit[:] = -0.05
    model.upperPositionLimit[:] = 0.05
    model.velocityLimit[:] = 10.0
    model.effortLimit[:] = 100.0
    gantry = RobotModel.from_pinocchio(model, name="gantry")
    with pytest.raises(ConfigurationError, match=r"slide_X.*position limits.* m at t"):
        TaskSpaceReference.line(
            gantry, "tip", displacement=(0.2, 0.0, 0.0), pose=np.zeros(3)
        )
