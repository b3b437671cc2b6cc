"""The model data beyond rigid bodies and friction: stiction, motors, armature.

Per degree of freedom: static friction Fs and the Stribeck velocity vs
(:meth:`RobotModel.with_stiction`), the motor's lag time constant, its
sub-period delay and its torque resolution (:class:`JointMotor`), and the
armature (Pinocchio's ``model.armature``). :data:`MODEL_DATA` names them as
the declared uncertainty, a campaign table and the worst-case search name
them; :func:`model_values` reads them off a robot and
:func:`with_model_data` writes them onto a copy.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from robust_ctrl._validation import FloatArray, as_gain
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.motor import JointMotor
from robust_ctrl.model.robot_model import RobotModel

#: The quantities, by their name in the uncertainty, the table and the box,
#: with their SI unit (revolute joints; N, kg for prismatic ones).
MODEL_DATA = {
    "stiction": "N m",
    "stribeck_velocity": "rad/s",
    "motor_lag": "s",
    "motor_delay": "s",
    "torque_resolution": "N m",
    "armature": "kg m^2",
}
#: The motor's part of :data:`MODEL_DATA`, by :class:`JointMotor` field.
MOTOR_FIELDS = {
    "motor_lag": "time_constant",
    "motor_delay": "delay",
    "torque_resolution": "resolution",
}


def model_values(robot: RobotModel, name: str) -> FloatArray:
    """``robot``'s value of one of :data:`MODEL_DATA`, shape (nv,).

    Stiction is the Coulomb level where the robot declares none (Fs = h),
    a motor part 0 where it has no motor (the paper's ideal one).

    Raises:
        ConfigurationError: If ``name`` is not one of :data:`MODEL_DATA`.
    """
    if name == "stiction":
        static = robot.static_friction
        return robot.coulomb if static is None else np.array(static)
    if name == "stribeck_velocity":
        velocity = robot.stribeck_velocity
        return np.zeros(robot.nv) if velocity is None else np.array(velocity)
    if name == "armature":
        return robot.armature
    if name in MOTOR_FIELDS:
        motor = robot.motor
        if motor is None:
            return np.zeros(robot.nv)
        return np.array(getattr(motor, MOTOR_FIELDS[name]))
    raise ConfigurationError(
        f"model data must be one of {', '.join(MODEL_DATA)}, got {name!r}"
    )


def static_following(nominal: RobotModel, coulomb: FloatArray) -> FloatArray | None:
    """The static friction of a copy of ``nominal`` whose Coulomb level changed.

    Stiction that is not drawn itself keeps the model's band above the
    Coulomb level in proportion where the model has Coulomb friction
    (Fs = h Fs_o / h_o: a factor on h scales Fs alike) and in N m where it
    has none (Fs = h + Fs_o - h_o), so Fs >= h holds in every member.

    Args:
        nominal: The robot the Coulomb level was changed from.
        coulomb: The new Coulomb levels h, shape (nv,), in N m.

    Returns:
        Fs, shape (nv,), in N m; None when ``nominal`` declares no stiction.
    """
    if nominal.static_friction is None:
        return None
    static, level = np.array(nominal.static_friction), nominal.coulomb
    excess = static - level
    ratio = np.divide(static, level, out=np.ones_like(level), where=level > 0.0)
    # rounding can leave h Fs_o / h_o a hair below h: never below the level
    return np.where(level > 0.0, np.maximum(coulomb * ratio, coulomb), coulomb + excess)


def with_model_data(robot: RobotModel, values: Mapping[str, FloatArray]) -> RobotModel:
    """A copy of ``robot`` with these :data:`MODEL_DATA` values (others kept).

    Args:
        robot: The robot; left unchanged.
        values: By name of :data:`MODEL_DATA`, each shape (nv,), in its unit.

    Returns:
        The robot with them (a deep copy of the dynamics); ``robot`` itself
        when ``values`` is empty.

    Raises:
        ConfigurationError: On an unknown name, a wrong shape, a negative
            value, or static friction below the robot's Coulomb level.
    """
    unknown = sorted(set(values) - set(MODEL_DATA))
    if unknown:
        raise ConfigurationError(
            f"model data must be among {', '.join(MODEL_DATA)}, got {unknown[0]!r}"
        )
    if not values:
        return robot
    changed = robot
    if "armature" in values:
        changed = changed.with_armature(values["armature"])
    if "stiction" in values or "stribeck_velocity" in values:
        changed = changed.with_stiction(
            values.get("stiction", model_values(robot, "stiction")),
            values.get("stribeck_velocity", model_values(robot, "stribeck_velocity")),
        )
    if any(name in values for name in MOTOR_FIELDS):
        parts = {
            field: as_gain(
                name,
                values.get(name, model_values(robot, name)),
                robot.nv,
                allow_zero=True,
            )
            for name, field in MOTOR_FIELDS.items()
        }
        changed = changed.with_motor(JointMotor(robot.nv, **parts))
    return changed
