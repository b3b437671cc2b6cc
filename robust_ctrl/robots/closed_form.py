"""The paper's closed-form SCARA dynamics (eq. 61-66): the test oracle.

Plain numpy, independent of Pinocchio, parameterised by the same
:class:`~robust_ctrl.robots.scara.ScaraParameters` as the URDF.
Joint order and signs follow the paper: ``q = (q1, q2, q3, q4)`` in
(rad, rad, m, rad).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robust_ctrl._validation import FloatArray, as_vector
from robust_ctrl.model.friction import friction_torque
from robust_ctrl.model.sign import sgn
from robust_ctrl.robots.scara import N_JOINTS, TABLE_2, ScaraParameters


@dataclass(frozen=True)
class InertiaCoefficients:
    """The lumped coefficients P1..P5 of eq. (62)-(66), SI units."""

    P1: float
    P2: float
    P3: float
    P4: float
    P5: float


def inertia_coefficients(params: ScaraParameters = TABLE_2) -> InertiaCoefficients:
    """Compute P1..P5 from Table 2-style parameters.

    Args:
        params: Physical parameters.

    Returns:
        P1, P2, P3 in kg m^2, P4 in kg, P5 in kg m^2.
    """
    m1, m2, m3, m4 = params.masses
    i1, i2, i3, i4 = params.inertias
    a1, a2 = params.link_lengths
    x1, x2 = params.com_distances
    return InertiaCoefficients(
        P1=i1
        + i2
        + i3
        + i4
        + m1 * x1**2
        + m2 * (x2**2 + a1**2)
        + (m3 + m4) * (a2**2 + a1**2),  # eq. (62)
        P2=2.0 * (a1 * x2 * m2 + a1 * a2 * (m3 + m4)),  # eq. (63)
        P3=i2 + i3 + i4 + m2 * x2**2 + a2**2 * (m3 + m4),  # eq. (64)
        P4=m3 + m4,  # eq. (65)
        P5=i4,  # eq. (66)
    )


class ClosedFormScara:
    """Closed-form M, C, G, F of the SCARA and its forward dynamics.

    Args:
        params: Physical parameters; Table 2 by default.
    """

    def __init__(self, params: ScaraParameters = TABLE_2) -> None:
        self.params = params
        self.coefficients = inertia_coefficients(params)
        self.nq = self.nv = N_JOINTS
        self.dof_names = [f"joint{i + 1}" for i in range(N_JOINTS)]
        self.euclidean = True
        self._viscous = np.asarray(params.viscous)
        self._coulomb = np.asarray(params.coulomb)

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """Inertia matrix M(q) of eq. (61), shape (4, 4)."""
        q = as_vector("q", q, N_JOINTS)
        P = self.coefficients
        c2 = np.cos(q[1])
        return np.array(
            [
                [P.P1 + P.P2 * c2, P.P3 + 0.5 * P.P2 * c2, 0.0, -P.P5],
                [P.P3 + 0.5 * P.P2 * c2, P.P3, 0.0, -P.P5],
                [0.0, 0.0, P.P4, 0.0],
                [-P.P5, -P.P5, 0.0, P.P5],
            ]
        )

    def coriolis_matrix(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """The C(q, dq) printed in eq. (61), shape (4, 4).

        Only the product ``C dq`` is physical: this C is not the Christoffel
        one, so ``dM - 2C`` is not skew for it (paper Property 1 fails).
        """
        q = as_vector("q", q, N_JOINTS)
        dq = as_vector("dq", dq, N_JOINTS)
        P2s2 = self.coefficients.P2 * np.sin(q[1])
        C = np.zeros((N_JOINTS, N_JOINTS))
        C[0, 0] = -P2s2 * dq[1]
        C[0, 1] = -0.5 * P2s2 * dq[1]
        C[1, 0] = 0.5 * P2s2 * dq[0]
        return C

    def gravity(self, q: FloatArray) -> FloatArray:
        """Gravity vector G = (0, 0, P4 g, 0) of eq. (61), shape (4,)."""
        as_vector("q", q, N_JOINTS)
        return np.array([0.0, 0.0, self.coefficients.P4 * self.params.gravity, 0.0])

    def friction(self, dq: FloatArray) -> FloatArray:
        """Friction F_i = v_i dq_i + h_i sgn(dq_i) of eq. (61), shape (4,)."""
        dq = as_vector("dq", dq, N_JOINTS)
        return friction_torque(self._viscous, self._coulomb, dq, sgn(dq))

    def inverse_dynamics(
        self, q: FloatArray, dq: FloatArray, ddq: FloatArray, *, friction: bool = False
    ) -> FloatArray:
        """Torque ``M ddq + C dq + G (+ F)`` of eq. (61), shape (4,)."""
        ddq = as_vector("ddq", ddq, N_JOINTS)
        tau = self.mass_matrix(q) @ ddq + self.coriolis_matrix(q, dq) @ dq
        tau += self.gravity(q)
        return tau + self.friction(dq) if friction else tau

    def acceleration(
        self, q: FloatArray, dq: FloatArray, tau: FloatArray
    ) -> FloatArray:
        """Frictionless forward dynamics ``M^-1 (tau - C dq - G)``, shape (4,).

        Same contract as
        :meth:`robust_ctrl.model.dynamics.RigidBodyDynamics.acceleration`, so a
        :class:`~robust_ctrl.model.plant.Plant` can run on this oracle.
        """
        tau = as_vector("tau", tau, N_JOINTS)
        rhs = tau - self.coriolis_matrix(q, dq) @ dq - self.gravity(q)
        return np.linalg.solve(self.mass_matrix(q), rhs)

    def acceleration_batch(self, Q: FloatArray, V: FloatArray, tau: FloatArray):
        """:meth:`acceleration` row by row, arrays (B, 4)."""
        return np.array(
            [self.acceleration(q, v, t) for q, v, t in zip(Q, V, tau, strict=True)]
        )

    def integrate(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """Configuration update q + v (every SCARA joint is Euclidean)."""
        return q + v

    def difference(self, q0: FloatArray, q1: FloatArray) -> FloatArray:
        """Tangent difference q1 - q0."""
        return q1 - q0
