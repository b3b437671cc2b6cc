"""Model-free PD sliding-mode control (paper eq. 26-27, after Ouyang 2014)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, as_gain
from robust_ctrl.controllers.base import (
    Controller,
    TrackingState,
    check_ratio_condition,
)
from robust_ctrl.controllers.pd import PAPER_KD, PAPER_KP
from robust_ctrl.controllers.switching import (
    PAPER_BOUNDARY_LAYER,
    Switching,
    check_switching,
    switch,
)

#: PD-SMC robust gain, in N m. The paper gives none (Theorem 1 asks k > |rho|,
#: rho = M ddq_r + C dq_r + G + F). 100 exceeds the Section 6 bound of |rho|
#: on every joint (joint 3 carries P4 g = 59 N of gravity).
DEFAULT_PD_SMC_GAIN = 100.0


class PDSlidingModeController(Controller):
    """Model-free PD sliding-mode control (paper eq. 26-27).

    tau = kp e + kd de + k sat(S, phi),   S = gamma e + de   (eq. 13, 26)

    Stable when kd^-1 kp = gamma (eq. 36) and k exceeds |rho(t)| (Theorem 1).

    Args:
        nv: Degrees of freedom.
        kp: Proportional gain, shape (nv,) or scalar, in N m / rad; > 0.
        kd: Derivative gain, shape (nv,) or scalar, in N m s / rad; > 0.
        k: Switching gain, shape (nv,) or scalar, in N m; > 0.
        phi: Boundary-layer width, shape (nv,) or scalar, in rad / s; > 0.
        gamma: Sliding-surface slope, in 1 / s; kp / kd when None. A value
            that breaks eq. (36) is used but warned about.
        switching: ``"sat"`` (eq. 27, default), ``"sign"`` or ``"tanh"``.

    Warns:
        GainConditionWarning: If ``kp / kd != gamma``.
    """

    def __init__(
        self,
        nv: int,
        kp: ArrayLike = PAPER_KP,
        kd: ArrayLike = PAPER_KD,
        k: ArrayLike = DEFAULT_PD_SMC_GAIN,
        phi: ArrayLike = PAPER_BOUNDARY_LAYER,
        gamma: ArrayLike | None = None,
        switching: Switching = "sat",
    ) -> None:
        check_switching(switching)
        self.nv = nv
        self.kp = as_gain("kp", kp, nv)
        self.kd = as_gain("kd", kd, nv)
        self.k = as_gain("k", k, nv)
        self.phi = as_gain("phi", phi, nv)
        self.gamma = self.kp / self.kd if gamma is None else as_gain("gamma", gamma, nv)
        check_ratio_condition(self.kp, self.kd, self.gamma)
        self.switching: Switching = switching

    def compute(self, x: TrackingState) -> FloatArray:
        """PD-SMC torque, shape (nv,)."""
        S = self.sliding_variable(x)
        return (
            self.kp * x.e
            + self.kd * x.de
            + self.k * switch(self.switching, S, self.phi)
        )  # eq. (26)

    def velocity_gain(self, x: TrackingState) -> FloatArray:
        """diag(kd)."""
        return np.diag(self.kd)
