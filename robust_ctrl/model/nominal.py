"""The nominal model: what a model-based controller is allowed to know."""

from __future__ import annotations

import dataclasses
from typing import cast

import numpy as np

from robust_ctrl._validation import FloatArray, check_type
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.friction import JointFriction
from robust_ctrl.model.robot_model import RobotModel


class NominalModel(RigidBodyDynamics):
    """Nominal dynamics M_o, C_o, G_o plus nominal friction F_o (eq. 2-4).

    Controllers get this object, never the plant's.

    Stiction: the laws' friction compensation is v_o dq + h_o sgn(dq) of
    this model (``friction.viscous`` and ``friction.coulomb``, in both
    engines), never its static friction or Stribeck curve: :attr:`friction`
    is the friction given (or the model's) with Fs = h and no Stribeck
    velocity, so that a single run's law (which adds ``friction.torque``)
    and a batch's (which adds v dq + h sgn(dq)) agree. The static band
    is no torque a law can add (a joint at rest holds any torque within
    +-Fs: the friction there is whatever balances it), and the Stribeck
    excess (Fs - h) exp(-(dq / vs)^2) while sliding is left to the robust
    part, whose design bounds it as model mismatch (Fs enters
    :class:`~robust_ctrl.design.basis.DesignBasis`'s mismatch). A nominal
    robot that declares stiction
    (:meth:`~robust_ctrl.model.RobotModel.with_stiction`) therefore
    commands the same torques as one that does not: with none declared,
    every law is the paper's to the bit.

    Args:
        robot: The nominal robot (e.g. Table 2, unperturbed).
        friction: Nominal friction F_o; the model's own when None. Pass
            ``JointFriction.none(nv)`` for a controller that ignores friction.
            Its static friction and Stribeck velocity are not kept (see
            above); the robot's stay on ``robot``.
    """

    def __init__(self, robot: RobotModel, friction: JointFriction | None = None):
        check_type("robot", robot, RobotModel, "robust_ctrl.RobotModel")
        check_type(
            "friction", friction, JointFriction, "JointFriction or None", optional=True
        )
        super().__init__(robot)
        given = friction if friction is not None else JointFriction.from_model(robot)
        # the laws add the sliding model v dq + h sgn(dq) only (see above)
        self.friction = (
            dataclasses.replace(given, static=None, stribeck_velocity=None)
            if given.has_stiction or np.any(given.stribeck_velocity)
            else given
        )
        if self.friction.nv != self.nv:
            raise ConfigurationError(
                f"friction must have nv = {self.nv} entries, got {self.friction.nv}"
            )
        # built now, so that the copies of a law made for each run share it
        self.native_body()

    def inverse_dynamics_with_friction(
        self, q: FloatArray, dq: FloatArray, ddq: FloatArray
    ) -> FloatArray:
        """``M_o ddq + C_o dq + G_o + F_o(dq)`` by RNEA, shape (nv,), in N m."""
        return self.inverse_dynamics(q, dq, ddq) + self.friction.torque(dq)


def as_nominal(nominal: object) -> NominalModel:
    """``nominal``, checked to be what a model-based law may know.

    Raises:
        TypeError: If it is not a :class:`NominalModel` (e.g. the plant, or
            a bare :class:`~robust_ctrl.model.RobotModel`).
    """
    check_type(
        "nominal",
        nominal,
        NominalModel,
        "robust_ctrl.NominalModel (e.g. NominalModel(robot))",
    )
    return cast(NominalModel, nominal)
