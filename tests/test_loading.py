"""Loading that says what to do: meshes, shared link/joint names, wrong robots.

The URDFs are written here, in tmp_path, small enough to check by hand.
"""

import subprocess
import sys
import warnings

import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.errors import ConfigurationError, ModelNameWarning
from robust_ctrl.model.robot_model import RobotModel

INERTIAL = (
    '<inertial><origin xyz="0.1 0 0"/><mass value="{mass}"/>'
    '<inertia ixx="0.01" iyy="0.02" izz="0.025" ixy="0" ixz="0" iyz="0"/>'
    "</inertial>"
)


def arm_urdf(floating: bool, mesh: str = "") -> str:
    """Two revolute joints; the links share the joints' names ("j1", "j2").

    With ``floating`` the base hangs from the world on a floating joint
    named as its link ("base"), as a mobile manipulator's URDF may.
    """
    visual = f'<visual><geometry><mesh filename="{mesh}"/></geometry></visual>'
    root = (
        '<link name="world"/><joint name="base" type="floating">'
        '<parent link="world"/><child link="base"/></joint>'
        if floating
        else ""
    )
    joints = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="{parent}"/>'
        f'<child link="j{i}"/><origin xyz="{0.3 * (i - 1)} 0 0"/>'
        '<axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="50" velocity="3"/>'
        f'</joint><link name="j{i}">{INERTIAL.format(mass=i)}'
        f"{visual if mesh and i == 2 else ''}</link>"
        for i, parent in ((1, "base"), (2, "j1"))
    )
    return (
        f'<robot name="shared">{root}<link name="base">'
        f"{INERTIAL.format(mass=5)}</link>{joints}</robot>"
    )


STL = "solid a\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
STL += "vertex 0 1 0\nendloop\nendfacet\nendsolid a\n"


def test_a_missing_package_mesh_names_package_dirs(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(arm_urdf(False, "package://arm_meshes/link.stl"))
    with pytest.raises(ConfigurationError) as caught:
        RobotModel.from_urdf(urdf)
    message = str(caught.value)
    assert "package_dirs" in message and "--package-dir" in message
    assert "'arm_meshes'" in message and str(tmp_path) in message
    # the way out it names works
    (tmp_path / "pkgs" / "arm_meshes").mkdir(parents=True)
    (tmp_path / "pkgs" / "arm_meshes" / "link.stl").write_text(STL)
    robot = RobotModel.from_urdf(urdf, package_dirs=[str(tmp_path / "pkgs")])
    assert robot.visual_model.ngeoms == 1


def test_the_cli_shows_the_mesh_hint_as_its_option(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(arm_urdf(False, "package://arm_meshes/link.stl"))
    result = subprocess.run(
        [sys.executable, "-m", "robust_ctrl.cli", "design", "--robot", str(urdf)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    (line,) = result.stderr.splitlines()
    assert line.startswith("robust-ctrl: error: --robot: ")
    assert "as --package-dir DIR" in line and "package_dirs=" not in line


def test_fixed_base_on_a_floating_arm_whose_links_share_joint_names(tmp_path):
    # Pinocchio 4.1's buildReducedModel refuses this model ("Several frames
    # match the filter"); the loader works around it
    urdf = tmp_path / "floating.urdf"
    urdf.write_text(arm_urdf(True))
    floating = pin.buildModelFromUrdf(str(urdf))
    assert floating.joints[1].shortname() == "JointModelFreeFlyer"
    with pytest.raises((ValueError, RuntimeError), match="Several frames"):
        pin.buildReducedModel(floating, [1], pin.neutral(floating))
    robot = RobotModel.from_urdf(urdf, fixed_base=True)
    assert robot.joint_names == ["j1", "j2"]
    # the same arm written without the floating joint is the reference
    fixed = tmp_path / "fixed.urdf"
    fixed.write_text(arm_urdf(False))
    expected = pin.buildModelFromUrdf(str(fixed))
    q, dq = np.array([0.3, -0.7]), np.array([0.5, 1.1])
    got = pin.crba(robot.model, robot.model.createData(), q)
    want = pin.crba(expected, expected.createData(), q)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
    bias = pin.rnea(robot.model, robot.model.createData(), q, dq, np.zeros(2))
    np.testing.assert_allclose(
        bias, pin.rnea(expected, expected.createData(), q, dq, np.zeros(2)), 1e-12
    )
    # the link frames keep their names (no mark of the work-around is left)
    names = [f.name for f in robot.model.frames]
    assert "base" in names and "j2" in names
    assert not any("shared-name" in name for name in names)


def test_example_robot_datas_ur3_key_loading_the_ur5_is_a_warning():
    with pytest.warns(ModelNameWarning, match="'ur3' loaded a model named 'ur5'"):
        robot = RobotModel.from_example_robot_data("ur3")
    assert robot.model.name == "ur5"


@pytest.mark.parametrize("name", ["ur5", "ur5_gripper", "z1"])
def test_keys_whose_model_names_differ_harmlessly_do_not_warn(name):
    # "ur5_gripper" loads "ur5", "z1" loads "z1_description": the same robot
    with warnings.catch_warnings():
        warnings.simplefilter("error", ModelNameWarning)
        RobotModel.from_example_robot_data(name)
