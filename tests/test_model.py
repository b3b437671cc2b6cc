"""RobotModel: loading, rotors (armature), locked joints, and what is refused."""

import xml.etree.ElementTree as ElementTree

import example_robot_data
import numpy as np
import pinocchio as pin
import pytest
from example_robot_data.robots_loader import load_full

from robust_ctrl.engine.physics import BatchLog, make_physics
from robust_ctrl.errors import InconsistentModelError, UnsupportedModelError
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.native.extension import native_available, native_body
from robust_ctrl.robots.scara import load_scara, scara_urdf_string

PANDA_FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]


def random_configuration(model, rng):
    """q uniform over the joint limits, clipped to [-pi, pi] (all bounded here)."""
    lower = np.maximum(model.lowerPositionLimit, -np.pi)
    upper = np.minimum(model.upperPositionLimit, np.pi)
    return rng.uniform(lower, upper)


# --- small URDFs, primitive shapes only ----------------------------------

BOX = '<visual><geometry><box size="0.05 0.05 0.2"/></geometry></visual>'


def inertial(mass=1.0, ixx=0.01, iyy=0.01, izz=0.01):
    return (
        f'<inertial><origin xyz="0.1 0 0"/><mass value="{mass}"/>'
        f'<inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="0" ixz="0" iyz="0"/>'
        "</inertial>"
    )


def two_link_urdf(link1=None, link2=None, joint2="", effort2="5", root=None):
    """A planar two-link arm: j1 and j2 revolute about z; ``root`` makes it float."""
    link1 = inertial() if link1 is None else link1
    link2 = inertial() if link2 is None else link2
    world = (
        ""
        if root is None
        else f'<link name="world"/><joint name="base_joint" type="{root}">'
        '<parent link="world"/><child link="base"/></joint>'
    )
    return f"""<robot name="two_link">{world}
      <link name="base">{inertial(2.0)}{BOX}</link>
      <link name="link1">{link1}{BOX}</link>
      <link name="link2">{link2}{BOX}</link>
      <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/>
        <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
        <limit effort="10" lower="-3" upper="3" velocity="2"/></joint>
      <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/>
        <origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>
        <limit effort="{effort2}" lower="-3" upper="3" velocity="2"/>{joint2}</joint>
    </robot>"""


def load_paths(xml, tmp_path):
    """Every way to load ``xml``: string, file, and the constructor."""
    path = tmp_path / "two_link.urdf"
    path.write_text(xml)
    return {
        "from_urdf_string": lambda: RobotModel.from_urdf_string(xml),
        "from_urdf": lambda: RobotModel.from_urdf(path),
        "constructor": lambda: RobotModel(pin.buildModelFromXML(xml)),
    }


# --- loading ---------------------------------------------------------------


def test_missing_urdf_names_the_path(tmp_path):
    missing = tmp_path / "nope.urdf"
    with pytest.raises(FileNotFoundError, match=r"nope\.urdf"):
        load_scara(urdf_path=missing)


def test_malformed_urdf_file_is_a_value_error(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text(
        "<robot name='x'><link name='a'/><joint name='j' type='revolute'>"
        "<parent link='a'/><child link='b'/></joint></robot>"
    )
    with pytest.raises(ValueError, match="not a valid URDF"):
        RobotModel.from_urdf(bad)


def test_malformed_urdf_string_is_a_value_error():
    with pytest.raises(ValueError, match="not a valid URDF"):
        RobotModel.from_urdf_string(scara_urdf_string()[:200])


def test_copy_is_deep_for_dynamics(scara):
    clone = scara.copy()
    clone.model.inertias[1] = pin.Inertia.Random()
    assert scara.model.inertias[1] != clone.model.inertias[1]
    assert clone.visual_model is scara.visual_model


def test_joint_names(scara):
    assert scara.joint_names == ["joint1", "joint2", "joint3", "joint4"]


def test_a_valid_small_urdf_passes_every_load_path(tmp_path):
    # link 1 has no inertial (massless) but moves link 2; link 2 is a thin
    # disk, exactly on the triangle inequality (I_z = I_x + I_y)
    xml = two_link_urdf(link1="", link2=inertial(1.0, 0.25, 0.25, 0.5))
    for load in load_paths(xml, tmp_path).values():
        robot = load()
        assert robot.joint_names == ["j1", "j2"]
        np.testing.assert_array_equal(robot.effort_limit, [10.0, 5.0])


# --- actuators: armature ---------------------------------------------------


@pytest.fixture(scope="module")
def ur5():
    return RobotModel.from_example_robot_data("ur5")


@pytest.fixture(scope="module", params=["ur5", "scara"])
def arm(request, ur5, scara):
    return {"ur5": ur5, "scara": scara}[request.param]


def test_with_armature_takes_a_scalar_a_vector_or_names(scara):
    np.testing.assert_array_equal(scara.with_armature(0.3).armature, [0.3] * 4)
    values = [0.1, 0.2, 0.3, 0.4]
    assert scara.with_armature(values).armature.tolist() == values
    first = scara.with_armature(values)
    named = first.with_armature({"joint3": 2.0})
    assert named.armature.tolist() == [0.1, 0.2, 2.0, 0.4]  # others keep theirs
    assert scara.armature.tolist() == [0.0] * 4  # the original is untouched
    assert named.model is not first.model
    assert named.visual_model is scara.visual_model


def test_with_armature_refuses_bad_values(scara):
    with pytest.raises(ValueError, match=r"armature must be a scalar, shape \(4,\)"):
        scara.with_armature([0.1, 0.2])
    with pytest.raises(
        ValueError, match=r"armature: joint 'elbow' does not exist.*'joint1', 'joint2'"
    ):
        scara.with_armature({"elbow": 0.1})
    with pytest.raises(ValueError, match=r"armature must be finite and >= 0.*joint2"):
        scara.with_armature([0.0, -0.1, 0.0, 0.0])
    with pytest.raises(ValueError, match="armature must be finite"):
        scara.with_armature(np.nan)


def test_crba_adds_the_armature_to_the_diagonal_of_the_mass_matrix(arm, rng):
    armature = rng.uniform(0.05, 0.5, arm.nv)
    geared = arm.with_armature(armature)
    for _ in range(20):
        q = random_configuration(arm.model, rng)
        M = pin.crba(arm.model, arm.model.createData(), q)
        M_geared = pin.crba(geared.model, geared.model.createData(), q)
        np.testing.assert_allclose(
            np.triu(M_geared), np.triu(M + np.diag(armature)), atol=1e-12
        )


def solve_with_armature(robot, armature, q, v, tau):
    """ddq from (M + diag(a)) ddq = tau - nle on the model *without* armature."""
    data = robot.model.createData()
    M = pin.crba(robot.model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    nle = pin.nonLinearEffects(robot.model, data, q, v)
    return np.linalg.solve(M + np.diag(armature), tau - nle)


def test_aba_solves_with_the_mass_matrix_plus_armature(arm, rng):
    armature = rng.uniform(0.05, 0.5, arm.nv)
    geared = arm.with_armature(armature)
    data = geared.model.createData()
    for _ in range(20):
        q = random_configuration(arm.model, rng)
        v, tau = rng.uniform(-2.0, 2.0, (2, arm.nv))
        np.testing.assert_allclose(
            pin.aba(geared.model, data, q, v, tau),
            solve_with_armature(arm, armature, q, v, tau),
            rtol=1e-9,
            atol=1e-9,
        )


def one_step(robot, q, v, tau, engine):
    log = BatchLog.empty(2, 1, robot.nq, robot.nv)
    log.q[0, 0], log.dq[0, 0], log.tau[0, 0] = q, v, tau
    physics = make_physics(
        Plant.from_model(robot), log, 1e-3, 1, "rk4", "per_step", engine=engine
    )
    physics.advance(0, 0.0)
    return log.q[1, 0], log.dq[1, 0]


@pytest.mark.skipif(
    not native_available(),
    reason="robust_ctrl.native._stepper was not built (no C++17 compiler at install)",
)
def test_native_engine_honours_the_armature(arm, rng):
    armature = rng.uniform(0.05, 0.5, arm.nv)
    geared = arm.with_armature(armature)
    q = random_configuration(arm.model, rng)
    v, tau = rng.uniform(-2.0, 2.0, (2, arm.nv))
    np.testing.assert_allclose(
        native_body(geared.model).aba(q, v, tau),
        solve_with_armature(arm, armature, q, v, tau),
        rtol=1e-9,
        atol=1e-9,
    )
    q_native, v_native = one_step(geared, q, v, tau, "native")
    q_python, v_python = one_step(geared, q, v, tau, "python")
    np.testing.assert_allclose(q_native, q_python, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v_native, v_python, rtol=0, atol=1e-12)
    _, v_bare = one_step(arm, q, v, tau, "native")
    assert np.max(np.abs(v_bare - v_native)) > 1e-6  # the armature mattered


# --- floating bases and locked joints --------------------------------------


def test_floating_base_is_refused_with_the_ways_out():
    model = pin.buildModelFromXML(scara_urdf_string(), pin.JointModelFreeFlyer())
    with pytest.raises(UnsupportedModelError, match="floating-base") as error:
        RobotModel(model)
    message = str(error.value)
    assert "'root_joint'" in message
    assert "fixed_base=True" in message
    assert "locked_joints=['root_joint']" in message
    assert "from_example_robot_data" in message and "from_urdf" in message


@pytest.mark.parametrize("root", ["floating", "planar"])
def test_fixed_base_locks_a_floating_urdf_root(root, tmp_path):
    xml = two_link_urdf(root=root)
    for load in load_paths(xml, tmp_path).values():
        with pytest.raises(UnsupportedModelError, match="'base_joint'"):
            load()
    fixed = RobotModel.from_urdf_string(xml, fixed_base=True)
    bare = RobotModel.from_urdf_string(two_link_urdf())
    assert fixed.joint_names == bare.joint_names == ["j1", "j2"]
    q = np.array([0.3, -1.1])
    np.testing.assert_allclose(
        pin.crba(fixed.model, fixed.model.createData(), q),
        pin.crba(bare.model, bare.model.createData(), q),
        atol=1e-12,
    )


@pytest.fixture(scope="module")
def solo12():
    return load_full("solo12")


def test_fixed_base_solo12_is_its_urdf_without_the_free_flyer(solo12, rng):
    wrapper, _, urdf, _ = solo12
    floating = wrapper.model
    fixed = RobotModel.from_example_robot_data("solo12", fixed_base=True)
    assert (fixed.nq, fixed.nv) == (12, 12)
    assert "root_joint" not in fixed.joint_names
    bare = pin.buildModelFromUrdf(urdf)  # no root joint: the base is the world
    base = pin.neutral(floating)[:7]  # at the origin, upright
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 12)
        data, bare_data = fixed.model.createData(), bare.createData()
        M = pin.crba(fixed.model, data, q)
        np.testing.assert_allclose(M, pin.crba(bare, bare_data, q), atol=1e-12)
        M_float = pin.crba(floating, floating.createData(), np.r_[base, q])
        np.testing.assert_allclose(np.triu(M), np.triu(M_float[6:, 6:]), atol=1e-12)
        g = pin.computeGeneralizedGravity(fixed.model, data, q)
        np.testing.assert_allclose(
            g, pin.computeGeneralizedGravity(bare, bare_data, q), atol=1e-12
        )


def test_fixed_base_puts_the_base_at_the_reference_configuration(solo12, rng):
    floating = solo12[0].model
    reference = pin.neutral(floating)
    reference[:3] = [0.5, -0.2, 0.8]
    reference[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.3, -0.2, 1.0)).coeffs()
    fixed = RobotModel.from_example_robot_data(
        "solo12", fixed_base=True, reference_configuration=reference
    )
    q = rng.uniform(-np.pi, np.pi, 12)
    foot = floating.getFrameId("FL_FOOT")
    data = floating.createData()
    pin.framesForwardKinematics(floating, data, np.r_[reference[:7], q])
    fixed_data = fixed.model.createData()
    pin.framesForwardKinematics(fixed.model, fixed_data, q)
    expected = data.oMf[foot]
    placed = fixed_data.oMf[fixed.model.getFrameId("FL_FOOT")]
    np.testing.assert_allclose(placed.homogeneous, expected.homogeneous, atol=1e-12)


@pytest.fixture(scope="module")
def panda_full():
    return example_robot_data.load("panda")


@pytest.fixture(scope="module")
def panda(panda_full):
    return RobotModel.from_example_robot_data("panda", locked_joints=PANDA_FINGERS)


def test_panda_with_its_mimic_finger_is_refused_naming_it():
    with pytest.raises(UnsupportedModelError, match="'panda_finger_joint2'") as error:
        RobotModel.from_example_robot_data("panda")
    assert f"locked_joints={PANDA_FINGERS}" in str(error.value)


def test_locked_panda_fingers_keep_the_hand_mass(panda, panda_full):
    full = panda_full.model
    assert (full.nv, panda.nv) == (9, 7)
    assert panda.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    total = sum(body.mass for body in full.inertias)
    assert sum(body.mass for body in panda.model.inertias) == pytest.approx(total)
    fingers = sum(full.inertias[full.getJointId(n)].mass for n in PANDA_FINGERS)
    assert panda.model.inertias[7].mass == pytest.approx(
        full.inertias[7].mass + fingers
    )


def test_locked_panda_is_the_full_one_with_fingers_held(panda, panda_full, rng):
    full = panda_full.model
    for _ in range(10):
        q = random_configuration(panda.model, rng)
        q_full = np.r_[q, 0.0, 0.0]  # the fingers at neutral, where they are locked
        data, full_data = panda.model.createData(), full.createData()
        M = pin.crba(panda.model, data, q)
        M_full = pin.crba(full, full_data, q_full)
        np.testing.assert_allclose(np.triu(M), np.triu(M_full[:7, :7]), atol=1e-12)
        np.testing.assert_allclose(
            pin.computeGeneralizedGravity(panda.model, data, q),
            pin.computeGeneralizedGravity(full, full_data, q_full)[:7],
            atol=1e-12,
        )
        for mine, theirs in [
            (panda.visual_model, panda_full.visual_model),
            (panda.collision_model, panda_full.collision_model),
        ]:
            names = [g.name for g in theirs.geometryObjects]
            assert [g.name for g in mine.geometryObjects] == names
            placed, expected = mine.createData(), theirs.createData()
            pin.updateGeometryPlacements(panda.model, data, mine, placed, q)
            pin.updateGeometryPlacements(full, full_data, theirs, expected, q_full)
            for a, b in zip(placed.oMg, expected.oMg, strict=True):
                np.testing.assert_allclose(a.homogeneous, b.homogeneous, atol=1e-12)


def urdf_efforts(path):
    """Effort limits of the moving joints, read from the URDF text."""
    return {
        joint.get("name"): float(joint.find("limit").get("effort"))
        for joint in ElementTree.parse(path).getroot().iter("joint")
        if joint.get("type") not in ("fixed", None) and joint.find("limit") is not None
    }


def test_talos_arm_without_its_gripper():
    wrapper, _, urdf, _ = load_full("talos_arm")
    assert wrapper.model.existJointName("gripper_left_joint")
    arm = RobotModel.from_example_robot_data(
        "talos_arm", locked_joints=["gripper_left_joint"]
    )
    assert (wrapper.model.nv, arm.nv) == (7, 6)
    assert arm.joint_names == [f"arm_left_{i}_joint" for i in range(2, 8)]
    efforts = urdf_efforts(urdf)
    np.testing.assert_array_equal(
        arm.effort_limit, [efforts[n] for n in arm.joint_names]
    )
    # the SRDF's rotors are kept: armature = rotor inertia * gear ratio^2
    full = wrapper.model
    expected = (full.rotorInertia * full.rotorGearRatio**2)[:6]
    np.testing.assert_allclose(arm.armature, expected)


def test_locked_freezes_a_joint_at_the_given_configuration(scara, rng):
    held = scara.locked(["joint3"], configuration=[0.0, 0.0, -0.2, 0.0])
    assert held.joint_names == ["joint1", "joint2", "joint4"]
    tool = scara.model.getFrameId("tool0")
    for _ in range(5):
        q1, q2, q4 = rng.uniform(-2.0, 2.0, 3)
        data = scara.model.createData()
        pin.framesForwardKinematics(scara.model, data, np.array([q1, q2, -0.2, q4]))
        held_data = held.model.createData()
        pin.framesForwardKinematics(held.model, held_data, np.array([q1, q2, q4]))
        np.testing.assert_allclose(
            held_data.oMf[held.model.getFrameId("tool0")].homogeneous,
            data.oMf[tool].homogeneous,
            atol=1e-12,
        )


def test_locking_an_unknown_joint_lists_the_valid_names(scara):
    with pytest.raises(
        ValueError, match=r"joint_names: joint 'elbow' does not exist; joints are"
    ):
        scara.locked(["elbow"])
    with pytest.raises(ValueError, match=r"'shoulder_pan_joint'"):
        RobotModel.from_example_robot_data("ur5", locked_joints=["elbow"])
    with pytest.raises(ValueError, match="must be a list of joint names"):
        scara.locked("joint3")
    with pytest.raises(ValueError, match=r"configuration must have shape \(4,\)"):
        scara.locked(["joint3"], configuration=[0.0, 0.0])
    with pytest.raises(ValueError, match="reference_configuration is not normalized"):
        RobotModel.from_example_robot_data(
            "solo12", fixed_base=True, reference_configuration=np.ones(19)
        )


# --- models that are what they say ------------------------------------------


MIMIC = '<mimic joint="j1" multiplier="-1"/>'


def test_a_mimic_joint_is_refused_naming_it(tmp_path):
    xml = two_link_urdf(joint2=MIMIC)
    path = tmp_path / "mimic.urdf"
    path.write_text(xml)
    for load in (
        lambda: RobotModel.from_urdf_string(xml),
        lambda: RobotModel.from_urdf(path),
    ):
        with pytest.raises(UnsupportedModelError, match="'j2' mimics 'j1'"):
            load()
    # parsed as a mimic (Pinocchio's option), the joint type says it
    with pytest.raises(UnsupportedModelError, match=r"joint 'j2' is a .*Mimic"):
        RobotModel(pin.buildModelFromXML(xml, mimic=True))
    # locked, the mimic is gone
    locked = RobotModel.from_urdf_string(xml, locked_joints=["j2"])
    assert locked.joint_names == ["j1"]


def test_a_mimic_on_a_fixed_joint_moves_nothing_and_passes():
    xml = two_link_urdf(joint2=MIMIC).replace(
        '<joint name="j2" type="revolute">', '<joint name="j2" type="fixed">'
    )
    assert RobotModel.from_urdf_string(xml).joint_names == ["j1"]


@pytest.mark.parametrize(
    ("link2", "message"),
    [
        (inertial(1.0, 0.01, 0.01, 0.05), "triangle inequality"),
        (inertial(1.0, 0.0, 0.0, 0.0), "not positive definite"),
        (inertial(1.0, -0.01, 0.01, 0.01), "not positive definite"),
        (inertial(-1.0), "negative mass"),
        (inertial(0.0, 0.01, 0.01, 0.01), "no mass but rotational inertia"),
    ],
    ids=["triangle", "point-mass", "negative-moment", "negative-mass", "massless"],
)
def test_an_impossible_body_is_refused_naming_it(link2, message, tmp_path):
    for path, load in load_paths(two_link_urdf(link2=link2), tmp_path).items():
        with pytest.raises(InconsistentModelError, match=message) as error:
            load()
        assert "body of joint 'j2' (link 'link2')" in str(error.value), path


def test_a_joint_that_moves_nothing_is_refused_unless_its_rotor_moves(tmp_path):
    xml = two_link_urdf(link2="")  # link 2: no inertial, no mass
    for load in load_paths(xml, tmp_path).values():
        with pytest.raises(InconsistentModelError, match="joint 'j2' moves no inertia"):
            load()
    geared = RobotModel.from_urdf_string(xml, armature={"j2": 0.01})
    q = np.array([0.4, -0.7])
    M = pin.crba(geared.model, geared.model.createData(), q)
    assert M[1, 1] == pytest.approx(0.01)  # the rotor is all j2 moves
    model = pin.buildModelFromXML(xml)
    model.armature = np.array([0.0, 0.02])
    assert RobotModel(model).armature.tolist() == [0.0, 0.02]
    with pytest.raises(InconsistentModelError, match="joint 'j2' moves no inertia"):
        RobotModel.from_urdf_string(xml, armature={"j1": 0.01})
    with pytest.raises(InconsistentModelError, match="joint 'j2' moves no inertia"):
        geared.with_armature({"j2": 0.0})


def test_example_robot_data_fingers_that_move_nothing_are_refused():
    # Bravo 7's finger links have no <inertial> in its URDF
    _, _, urdf, _ = load_full("bravo7_gripper")
    links = {link.get("name"): link for link in ElementTree.parse(urdf).getroot()}
    assert links["bravo_finger1_link"].find("inertial") is None
    with pytest.raises(
        InconsistentModelError, match="joint 'bravo_finger1_joint' moves no inertia"
    ):
        RobotModel.from_example_robot_data("bravo7_gripper")
    fingers = ["bravo_finger1_joint", "bravo_finger2_joint"]
    arm = RobotModel.from_example_robot_data("bravo7_gripper", locked_joints=fingers)
    assert arm.nv == 6
    geared = RobotModel.from_example_robot_data(
        "bravo7_gripper", armature=dict.fromkeys(fingers, 1e-4)
    )
    assert geared.nv == 8


def test_a_negative_armature_in_the_model_is_refused(scara):
    model = scara.model.copy()
    model.armature = np.array([0.0, -1.0, 0.0, 0.0])
    with pytest.raises(InconsistentModelError, match="joint 'joint2' has armature"):
        RobotModel(model)


def test_a_negative_effort_limit_is_refused_naming_the_joint(tmp_path):
    xml = two_link_urdf(effort2="-5")
    path = tmp_path / "negative.urdf"
    path.write_text(xml)
    for load in (
        lambda: RobotModel.from_urdf_string(xml),
        lambda: RobotModel.from_urdf(path),
    ):
        with pytest.raises(InconsistentModelError, match=r"joint 'j2'.*effort limit"):
            load()
    model = pin.buildModelFromXML(two_link_urdf())
    model.effortLimit = np.array([10.0, -5.0])
    with pytest.raises(InconsistentModelError, match="joint 'j2' has effort limit"):
        RobotModel(model)
    unknown = RobotModel.from_urdf_string(two_link_urdf(effort2="0"))
    assert unknown.effort_limit.tolist() == [10.0, 0.0]  # 0: unknown, allowed
