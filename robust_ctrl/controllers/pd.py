"""Model-free baselines: PD and PID joint control."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, as_gain
from robust_ctrl.controllers.base import Controller, TrackingState

#: Section 6 gains: kp = 300 I, kd = 60 I, gamma = kd^-1 kp = 5 I (eq. 36).
PAPER_KP = 300.0
PAPER_KD = 60.0
PAPER_GAMMA = 5.0


class PDController(Controller):
    """``tau = kp e + kd de``.

    Args:
        nv: Degrees of freedom.
        kp: Proportional gain, shape (nv,) or scalar, in N m / rad; > 0.
        kd: Derivative gain, shape (nv,) or scalar, in N m s / rad; > 0.
    """

    def __init__(
        self,
        nv: int,
        kp: ArrayLike = PAPER_KP,
        kd: ArrayLike = PAPER_KD,
    ) -> None:
        self.nv = nv
        self.kp = as_gain("kp", kp, nv)
        self.kd = as_gain("kd", kd, nv)
        self.gamma = self.kp / self.kd

    def compute(self, x: TrackingState) -> FloatArray:
        """PD torque, shape (nv,)."""
        return self.kp * x.e + self.kd * x.de

    def velocity_gain(self, x: TrackingState) -> FloatArray:
        """diag(kd)."""
        return np.diag(self.kd)


class PIDController(PDController):
    """``tau = kp e + ki ∫e dt + kd de``, the integral advanced by forward Euler.

    Args:
        nv: Degrees of freedom.
        kp: Proportional gain, in N m / rad; > 0.
        ki: Integral gain, in N m / (rad s); >= 0. The default ``gamma L =
            500`` matches the integral action of the additive adaptive law
            (NOTES.md: with kp = gamma kd it is this PID with kp + L).
        kd: Derivative gain, in N m s / rad; > 0.
    """

    def __init__(
        self,
        nv: int,
        kp: ArrayLike = PAPER_KP,
        ki: ArrayLike = 500.0,
        kd: ArrayLike = PAPER_KD,
    ) -> None:
        super().__init__(nv, kp, kd)
        self.ki = as_gain("ki", ki, nv, allow_zero=True)
        self.reset()

    def reset(self) -> None:
        """Zero the error integral."""
        self.integral = np.zeros(self.nv)

    def compute(self, x: TrackingState) -> FloatArray:
        """PID torque, shape (nv,)."""
        return self.kp * x.e + self.ki * self.integral + self.kd * x.de

    def advance(self, x: TrackingState, dt: float) -> None:
        """Accumulate ``e dt``."""
        self.integral += x.e * dt

    @property
    def state(self) -> FloatArray:
        """The error integral ∫e dt, shape (nv,), in rad s."""
        return self.integral.copy()
