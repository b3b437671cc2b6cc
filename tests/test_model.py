import pinocchio as pin
import pytest

from robust_ctrl.model import RobotModel, UnsupportedModelError
from robust_ctrl.robots.scara import load_scara, scara_urdf_string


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


def test_floating_base_is_refused():
    model = pin.buildModelFromXML(scara_urdf_string(), pin.JointModelFreeFlyer())
    with pytest.raises(UnsupportedModelError, match="floating-base"):
        RobotModel(model)


def test_copy_is_deep_for_dynamics(scara):
    clone = scara.copy()
    clone.model.inertias[1] = pin.Inertia.Random()
    assert scara.model.inertias[1] != clone.model.inertias[1]
    assert clone.visual_model is scara.visual_model


def test_joint_names(scara):
    assert scara.joint_names == ["joint1", "joint2", "joint3", "joint4"]
