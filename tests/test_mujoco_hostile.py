"""The MuJoCo twin refuses by type what is not a robot, and takes inertias
MuJoCo's compiler would refuse (split from test_hostile_models so that
the URDF checks there never skip where MuJoCo is missing)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.errors import (
    ArgumentTypeError,
)
from robust_ctrl.model.robot_model import RobotModel

SCARA = Path(__file__).resolve().parents[1] / "urdf" / "scara.urdf"

mujoco = pytest.importorskip("mujoco")


def test_the_twin_refuses_what_is_not_a_robot_model_by_type():
    from robust_ctrl.mujoco import TwinCoordinates, mujoco_model, run_in_mujoco

    robot = RobotModel.from_urdf(SCARA)
    with pytest.raises(
        ArgumentTypeError, match=r"robot must be a robust_ctrl\.RobotModel, got Model"
    ):
        mujoco_model(robot.model)
    with pytest.raises(TypeError, match="RobotModel"):
        mujoco_model("scara.urdf")
    with pytest.raises(ArgumentTypeError, match=r"model must be a mujoco\.MjModel"):
        TwinCoordinates.of(robot, robot.model)
    with pytest.raises(
        ArgumentTypeError, match=r"problem must be a robust_ctrl\.TrackingProblem"
    ):
        run_in_mujoco(robot, "pd")


def tiny(robot: RobotModel, joint_id: int, moments) -> RobotModel:
    """``robot`` with the body of ``joint_id`` given rotational ``moments``."""
    model = robot.model.copy()
    body = model.inertias[joint_id]
    model.inertias[joint_id] = pin.Inertia(body.mass, body.lever, np.diag(moments))
    return RobotModel(model)


def twin_mass_matrix(robot, twin, q) -> np.ndarray:
    """MuJoCo's M(q) of ``twin`` in ``robot``'s order, column by column."""
    from robust_ctrl.mujoco import TwinCoordinates

    coordinates = TwinCoordinates.of(robot, twin)
    data = mujoco.MjData(twin)
    data.qpos[:] = coordinates.qpos(q)
    mujoco.mj_forward(twin, data)
    columns = []
    for unit in np.eye(twin.nv):
        column = np.zeros(twin.nv)
        mujoco.mj_mulM(twin, data, column, unit)
        columns.append(column)
    dofs = coordinates.dofs
    return np.column_stack(columns)[np.ix_(dofs, dofs)]


def test_an_inertia_below_mujocos_minimum_is_raised_to_it(capfd):
    from robust_ctrl.mujoco import MINIMUM_INERTIA, mujoco_model

    robot = RobotModel.from_urdf(SCARA)
    # the last link (a 1 kg tool) with moments 1e-17 kg m^2: a valid rigid
    # body for the toolkit, refused by MuJoCo's compiler as it stands
    small = tiny(robot, 4, [1e-17, 1e-17, 1e-17])
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="b", mass=1.0)
    body.fullinertia = [1e-17, 1e-17, 1e-17, 0.0, 0.0, 0.0]
    body.add_joint(name="j", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
    with pytest.raises(ValueError, match="inertia"):
        spec.compile()
    twin = mujoco_model(small)
    # the twin's body holds MINIMUM_INERTIA, and its M(q) is the toolkit's
    # to within that change (the joint's rotor and the other links dominate)
    assert np.allclose(twin.body_inertia[-1], MINIMUM_INERTIA, rtol=1e-6, atol=0)
    q = np.array([0.3, -0.4, 0.1, 0.5])
    expected = pin.crba(small.model, small.model.createData(), q)
    expected = np.triu(expected) + np.triu(expected, 1).T
    assert np.allclose(twin_mass_matrix(small, twin, q), expected, rtol=0, atol=1e-12)
    assert capfd.readouterr().err == ""


def test_principal_moments_meeting_the_triangle_inequality_compile():
    from robust_ctrl.mujoco import mujoco_model

    robot = RobotModel.from_urdf(SCARA)
    # a thin disk (I_z = I_x + I_y) written with six digits: RobotModel's slack
    # takes it, MuJoCo wants A + B >= C on its own eigenvalues
    disk = tiny(robot, 2, [0.05, 0.05, 0.1 * (1 + 4e-6)])
    twin = mujoco_model(disk)
    assert twin.body_inertia[2].max() <= twin.body_inertia[2].sum() / 2
