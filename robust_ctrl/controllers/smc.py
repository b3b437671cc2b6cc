"""Conventional sliding-mode control, model based (paper eq. 13-25)."""

from __future__ import annotations

from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, as_gain
from robust_ctrl.controllers.base import Controller, TrackingState
from robust_ctrl.controllers.pd import PAPER_GAMMA
from robust_ctrl.controllers.switching import (
    PAPER_BOUNDARY_LAYER,
    Switching,
    check_switching,
    switch,
)
from robust_ctrl.nominal import NominalModel

#: SMC switching gain, in N m. The paper gives none ([open]: "it must exceed
#: the upper bound of the uncertainty"). 10 N m per joint exceeds the bound of
#: the Section 6 mismatch along the reference except on joint 1's early
#: transient; see ``robust_ctrl.scenarios.paper`` for the estimate.
DEFAULT_SMC_GAIN = 10.0


class SlidingModeController(Controller):
    """``u = u_eq + k switch(S)`` with ``u_eq`` from the nominal model.

    S = gamma e + de                                            (eq. 13)
    u_eq = M_o (ddq_d + gamma de) + C_o dq + F_o + G_o           (eq. 23)
    u = u_eq + k sgn(S)                                         (eq. 24-25)

    ``u_eq`` is Pinocchio's RNEA on the nominal model at the acceleration
    ``ddq_d + gamma de`` plus nominal friction.

    Args:
        nominal: The nominal model (never the plant's).
        gamma: Sliding-surface slope, shape (nv,) or scalar, in 1 / s; > 0.
        k: Switching gain, shape (nv,) or scalar, in N m; > 0.
        switching: ``"sign"`` (eq. 25, the default: the paper's SMC section
            writes sgn; whether Section 6 used sgn or sat is [open]),
            ``"sat"`` or ``"tanh"``.
        phi: Boundary-layer width for sat / tanh, in rad / s; > 0.
    """

    def __init__(
        self,
        nominal: NominalModel,
        gamma: ArrayLike = PAPER_GAMMA,
        k: ArrayLike = DEFAULT_SMC_GAIN,
        switching: Switching = "sign",
        phi: ArrayLike = PAPER_BOUNDARY_LAYER,
    ) -> None:
        check_switching(switching)
        self.nominal = nominal
        self.nv = nominal.nv
        self.gamma = as_gain("gamma", gamma, self.nv)
        self.k = as_gain("k", k, self.nv)
        self.phi = as_gain("phi", phi, self.nv)
        self.switching: Switching = switching

    def equivalent_control(self, x: TrackingState) -> FloatArray:
        """u_eq of eq. (23), shape (nv,), in N m."""
        ddq = x.reference.ddq + self.gamma * x.de
        return self.nominal.inverse_dynamics_with_friction(x.q, x.dq, ddq)

    def compute(self, x: TrackingState) -> FloatArray:
        """SMC torque, shape (nv,)."""
        S = self.sliding_variable(x)
        return self.equivalent_control(x) + self.k * switch(self.switching, S, self.phi)

    def velocity_gain(self, x: TrackingState) -> FloatArray:
        """M_o(q) diag(gamma): u_eq's feedback on de."""
        return self.nominal.mass_matrix(x.q) * self.gamma
