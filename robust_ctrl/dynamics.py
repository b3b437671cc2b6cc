"""Rigid-body dynamics of one model through Pinocchio (ABA, RNEA, CRBA)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robust_ctrl._validation import FloatArray
from robust_ctrl.model import RobotModel


class RigidBodyDynamics:
    """Frictionless dynamics ``M(q) ddq + C(q, dq) dq + G(q) = tau`` of a model.

    Owns one ``pin.Data``; not thread-safe. Inputs are not checked here (this
    sits in the simulation's inner loop): callers check them once.

    Args:
        robot: The robot whose dynamics to evaluate.
    """

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.nq = robot.nq
        self.nv = robot.nv
        self.dof_names = robot.dof_names

    def acceleration(self, q: FloatArray, dq: FloatArray, tau: FloatArray):
        """Forward dynamics by ABA, shape (nv,), in rad / s^2."""
        return pin.aba(self.model, self.data, q, dq, tau)

    def inverse_dynamics(self, q: FloatArray, dq: FloatArray, ddq: FloatArray):
        """Inverse dynamics by RNEA, shape (nv,), in N m."""
        return pin.rnea(self.model, self.data, q, dq, ddq)

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """Joint-space inertia M(q) by CRBA, symmetric, shape (nv, nv)."""
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def nonlinear_effects(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """``C(q, dq) dq + G(q)``, shape (nv,), in N m."""
        return pin.nonLinearEffects(self.model, self.data, q, dq)

    def coriolis_matrix(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """Christoffel-consistent C(q, dq) (``dM - 2C`` skew), shape (nv, nv)."""
        return pin.computeCoriolisMatrix(self.model, self.data, q, dq).copy()

    def gravity(self, q: FloatArray) -> FloatArray:
        """Generalized gravity G(q), shape (nv,), in N m."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def integrate(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """Configuration reached from q along tangent v, shape (nq,)."""
        return pin.integrate(self.model, q, v)

    def difference(self, q0: FloatArray, q1: FloatArray) -> FloatArray:
        """Tangent vector from q0 to q1 (``q1 - q0`` on Euclidean joints)."""
        return pin.difference(self.model, q0, q1)
