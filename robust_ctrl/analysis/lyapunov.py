"""Lyapunov functions of the paper's proofs, evaluated along a log.

V = 1/2 S^T M S                                   (eq. 28, Theorem 1)
V = 1/2 [S^T M S + rho_tilde^T L^-1 rho_tilde]    (eq. 46, Theorem 2)

M is the *true* plant's inertia and rho the true
``M ddq_r + C dq_r + G + F`` with ``dq_r = dq_d + gamma e`` (eq. 17) and C the
Christoffel matrix (the proofs use dM - 2C skew, Property 1).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, as_gain
from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.friction import JointFriction


def sliding_lyapunov(log: SimulationLog, dynamics: RigidBodyDynamics) -> FloatArray:
    """V(t) = 1/2 S^T M(q) S of eq. (28) at every log row, shape (T,), in J."""
    return np.array(
        [
            0.5 * S @ dynamics.mass_matrix(q) @ S
            for q, S in zip(log.q, log.S, strict=True)
        ]
    )


def rho_along_log(
    log: SimulationLog, dynamics: RigidBodyDynamics, friction: JointFriction
) -> FloatArray:
    """Rho = M ddq_r + C dq_r + G + F(dq) (eq. 20-21) at every row, (T, nv), N m."""
    rows = []
    for k in range(log.t.shape[0]):
        q, dq = log.q[k], log.dq[k]
        dq_r = log.dq_ref[k] + log.gamma * log.e[k]  # eq. (17)
        ddq_r = log.ddq_ref[k] + log.gamma * log.de[k]
        rows.append(
            dynamics.mass_matrix(q) @ ddq_r
            + dynamics.coriolis_matrix(q, dq) @ dq_r
            + dynamics.gravity(q)
            + friction.torque(dq)
        )
    return np.array(rows)


def adaptive_lyapunov(
    log: SimulationLog,
    dynamics: RigidBodyDynamics,
    friction: JointFriction,
    adaptation_rate: ArrayLike,
) -> FloatArray:
    """V(t) of eq. (46) for the additive adaptive law, shape (T,), in J.

    Args:
        log: A run of :class:`~robust_ctrl.AdaptivePDSMC` whose
            ``controller_state`` is rho_hat.
        dynamics: The true plant's rigid-body dynamics.
        friction: The true plant's friction.
        adaptation_rate: L (diagonal), shape (nv,) or scalar.
    """
    nv = log.S.shape[1]
    L = as_gain("adaptation_rate", adaptation_rate, nv)
    if log.controller_state.shape[1] != nv:
        raise ConfigurationError(
            f"log.controller_state must be rho_hat of shape (T, {nv}), "
            f"got {log.controller_state.shape}"
        )
    rho_tilde = (
        rho_along_log(log, dynamics, friction) - log.controller_state
    )  # eq. (43)
    return sliding_lyapunov(log, dynamics) + 0.5 * np.sum(rho_tilde**2 / L, axis=1)
