"""Model-free baselines: PD and PID joint control."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, as_count, as_gain
from robust_ctrl.controllers.base import (
    BatchState,
    Controller,
    LawBatch,
    TrackingState,
    shared_state,
    stacked,
)
from robust_ctrl.controllers.registry import DesignedLaw, Parameters, register
from robust_ctrl.controllers.section6 import (
    PAPER_ADAPTATION_RATE,
    PAPER_GAMMA,
    PAPER_KD,
    PAPER_KP,
)
from robust_ctrl.design.basis import DesignBasis
from robust_ctrl.design.rules import adaptation_rate, pd_part
from robust_ctrl.native import NativeLaw

#: PID integral gain of the benchmark, gamma L = 5 x 100, in N m / (rad s):
#: the integral action of the additive adaptive law with Section 6's gains.
PAPER_KI = PAPER_GAMMA * PAPER_ADAPTATION_RATE


class PDController(Controller):
    """``tau = kp e + kd de``.

    Args:
        nv: Degrees of freedom; a whole number >= 1.
        kp: Proportional gain, shape (nv,) or scalar, in N m / rad; > 0.
        kd: Derivative gain, shape (nv,) or scalar, in N m s / rad; > 0.
    """

    def __init__(
        self,
        nv: int,
        kp: ArrayLike = PAPER_KP,
        kd: ArrayLike = PAPER_KD,
    ) -> None:
        self.nv = nv = as_count("nv", nv)
        self.kp = as_gain("kp", kp, nv)
        self.kd = as_gain("kd", kd, nv)
        self.gamma = self.kp / self.kd

    def compute(self, x: TrackingState) -> FloatArray:
        """PD torque, shape (nv,)."""
        return self.kp * x.e + self.kd * x.de

    def velocity_gain(self, x: TrackingState) -> FloatArray:
        """diag(kd)."""
        return np.diag(self.kd)

    @classmethod
    def batch(cls, controllers: Sequence[Controller]) -> LawBatch:
        """PD for B runs at once (:class:`PDBatch`)."""
        return PDBatch(controllers)


class PDBatch(LawBatch):
    """B PD controllers; gains stacked, shape (B, nv)."""

    def __init__(self, controllers: Sequence[Controller]) -> None:
        super().__init__(controllers)
        self.kp, self.kd = stacked(controllers, "kp"), stacked(controllers, "kd")

    def compute(self, x: BatchState) -> FloatArray:
        """PD torques, shape (B, nv)."""
        return self.kp * x.e + self.kd * x.de

    def native(self) -> NativeLaw:
        """The compiled PD."""
        return NativeLaw("pd", {"kp": self.kp, "kd": self.kd})


class PIDController(PDController):
    """``tau = kp e + ki ∫e dt + kd de``, the integral advanced by forward Euler.

    Args:
        nv: Degrees of freedom; a whole number >= 1.
        kp: Proportional gain, in N m / rad; > 0.
        ki: Integral gain, in N m / (rad s); >= 0. The default ``gamma L =
            500`` matches the integral action of the additive adaptive law
            (docs/paper.md: with kp = gamma kd it is this PID with kp + L).
        kd: Derivative gain, in N m s / rad; > 0.
    """

    def __init__(
        self,
        nv: int,
        kp: ArrayLike = PAPER_KP,
        ki: ArrayLike = PAPER_KI,
        kd: ArrayLike = PAPER_KD,
    ) -> None:
        super().__init__(nv, kp, kd)
        self.ki = as_gain("ki", ki, nv, allow_zero=True)
        self.reset()

    def reset(self) -> None:
        """Zero the error integral."""
        self.integral: FloatArray = np.zeros(self.nv)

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

    def _restore(self, state: FloatArray) -> None:
        self.integral = state

    @classmethod
    def batch(cls, controllers: Sequence[Controller]) -> LawBatch:
        """PID for B runs at once (:class:`PIDBatch`)."""
        return PIDBatch(controllers)


class PIDBatch(PDBatch):
    """B PID controllers; the integrals in one (B, nv) array, in rad s."""

    def __init__(self, controllers: Sequence[Controller]) -> None:
        super().__init__(controllers)
        self.ki = stacked(controllers, "ki")
        self.integral = shared_state(controllers, "integral")

    def compute(self, x: BatchState) -> FloatArray:
        """PID torques, shape (B, nv)."""
        return self.kp * x.e + self.ki * self.integral + self.kd * x.de

    def advance(self, x: BatchState, dt: float) -> None:
        """Accumulate ``e dt`` for every run."""
        self.integral += x.e * dt

    @property
    def state(self) -> FloatArray:
        """The integrals, shape (B, nv) (the batch's own array)."""
        return self.integral

    def native(self) -> NativeLaw:
        """The compiled PID, on this batch's integrals."""
        gains = {"kp": self.kp, "kd": self.kd, "ki": self.ki}
        return NativeLaw("pid", gains, state=self.integral)


def design_pd(basis: DesignBasis) -> DesignedLaw:
    """PD with a double pole at -w on every joint, capped by the rate."""
    pd = pd_part(basis)
    return DesignedLaw({"kp": pd.kp, "kd": pd.kd}, pd.binding, pd.reached)


def design_pid(basis: DesignBasis) -> DesignedLaw:
    """The PD of :func:`design_pd` with the additive adaptive law's integral.

    ki = gamma L, L = kp / 3 (:func:`robust_ctrl.design.rules.adaptation_rate`):
    the same integral action as the additive adaptive law, so the two differ
    only by its extra proportional term L.
    """
    pd = pd_part(basis)
    return DesignedLaw(
        {"kp": pd.kp, "ki": pd.gamma * adaptation_rate(pd.kp), "kd": pd.kd},
        pd.binding,
        pd.reached,
    )


def paper_pd(nv: int) -> Parameters:
    """Section 6's kp = 300, kd = 60."""
    return {"kp": np.full(nv, PAPER_KP), "kd": np.full(nv, PAPER_KD)}


def paper_pid(nv: int) -> Parameters:
    """Section 6's kp, kd and ki = :data:`PAPER_KI`."""
    return {**paper_pd(nv), "ki": np.full(nv, PAPER_KI)}


register(
    "pd",
    PDController,
    label="PD",
    model_based=False,
    design=design_pd,
    paper=paper_pd,
    compiled="pd",
)
register(
    "pid",
    PIDController,
    label="PID",
    model_based=False,
    design=design_pid,
    paper=paper_pid,
    compiled="pid",
)
