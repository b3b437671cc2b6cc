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
    gains,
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

#: PID integral gain of the benchmark, gamma L = 5 x 100, in N m / (rad s):
#: the integral action of the additive adaptive law with Section 6's gains.
PAPER_KI = PAPER_GAMMA * PAPER_ADAPTATION_RATE


class _Gains:
    """What PD's arithmetic reads: one run's gains (nv,), or B runs' (B, nv).

    Declared once for the law and its batch, which both derive from it.
    """

    kp: FloatArray
    kd: FloatArray


class _Integrating(_Gains):
    """PID's gains and error integral, one run's (nv,) or B runs' (B, nv)."""

    ki: FloatArray
    integral: FloatArray


class PDController(Controller, _Gains):
    """``tau = kp e + kd de``.

    Args:
        nv: Degrees of freedom; a whole number >= 1.
        kp: Proportional gain, shape (nv,) or scalar, in N m / rad; > 0.
        kd: Derivative gain, shape (nv,) or scalar, in N m s / rad; > 0.
    """

    GAINS = gains("kp", "kd")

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
        return _pd_torque(self, x)

    def velocity_gain(self, x: TrackingState) -> FloatArray:
        """diag(kd)."""
        return np.diag(self.kd)

    @classmethod
    def batch(cls, controllers: Sequence[Controller]) -> LawBatch:
        """PD for B runs at once (:class:`PDBatch`)."""
        return PDBatch(controllers)


class PDBatch(LawBatch, _Gains):
    """B PD controllers; gains stacked, shape (B, nv)."""

    TWIN = "pd"

    def compute(self, x: BatchState) -> FloatArray:
        """PD torques, shape (B, nv)."""
        return _pd_torque(self, x)


class PIDController(PDController, _Integrating):
    """``tau = kp e + ki ∫e dt + kd de``, the integral advanced by forward Euler.

    Args:
        nv: Degrees of freedom; a whole number >= 1.
        kp: Proportional gain, in N m / rad; > 0.
        ki: Integral gain, in N m / (rad s); >= 0. The default ``gamma L =
            500`` matches the integral action of the additive adaptive law
            (docs/paper.md: with kp = gamma kd it is this PID with kp + L).
        kd: Derivative gain, in N m s / rad; > 0.
    """

    GAINS = (*PDController.GAINS, *gains("ki"))
    STATE = "integral"

    def __init__(
        self,
        nv: int,
        kp: ArrayLike = PAPER_KP,
        ki: ArrayLike = PAPER_KI,
        kd: ArrayLike = PAPER_KD,
    ) -> None:
        super().__init__(nv, kp, kd)
        self.ki = as_gain("ki", ki, nv, allow_zero=True)
        self.integral: FloatArray = np.zeros(nv)

    def reset(self) -> None:
        """Zero the error integral."""
        self.integral[...] = 0.0

    def compute(self, x: TrackingState) -> FloatArray:
        """PID torque, shape (nv,)."""
        return _pid_torque(self, x)

    def advance(self, x: TrackingState, dt: float) -> None:
        """Accumulate ``e dt``."""
        _integrate(self, x, dt)

    @property
    def state(self) -> FloatArray:
        """The error integral ∫e dt, shape (nv,), in rad s."""
        return self.integral.copy()

    def _restore(self, state: FloatArray) -> None:
        self.integral[...] = state

    @classmethod
    def batch(cls, controllers: Sequence[Controller]) -> LawBatch:
        """PID for B runs at once (:class:`PIDBatch`)."""
        return PIDBatch(controllers)


class PIDBatch(PDBatch, _Integrating):
    """B PID controllers; the integrals in the batch's own (B, nv) array, in rad s."""

    TWIN = "pid"

    def compute(self, x: BatchState) -> FloatArray:
        """PID torques, shape (B, nv)."""
        return _pid_torque(self, x)

    def advance(self, x: BatchState, dt: float) -> None:
        """Accumulate ``e dt`` for every run."""
        _integrate(self, x, dt)


def _pd_torque(law: _Gains, x: TrackingState | BatchState) -> FloatArray:
    """``kp e + kd de`` of one run or of a batch (the same operations for both)."""
    return law.kp * x.e + law.kd * x.de


def _pid_torque(law: _Integrating, x: TrackingState | BatchState) -> FloatArray:
    """``kp e + ki ∫e dt + kd de`` of one run or of a batch."""
    return law.kp * x.e + law.ki * law.integral + law.kd * x.de


def _integrate(law: _Integrating, x: TrackingState | BatchState, dt: float) -> None:
    """One forward-Euler step of the error integral in place, one run or a batch."""
    law.integral += x.e * dt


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
)
register(
    "pid",
    PIDController,
    label="PID",
    model_based=False,
    design=design_pid,
    paper=paper_pid,
)
