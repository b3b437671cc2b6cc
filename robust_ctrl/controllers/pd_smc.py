"""Model-free PD sliding-mode control (paper eq. 26-27, after Ouyang 2014)."""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, as_count, as_gain
from robust_ctrl.controllers.base import (
    BatchState,
    Controller,
    LawBatch,
    TrackingState,
    TwinInputs,
    check_ratio_condition,
    gains,
)
from robust_ctrl.controllers.registry import DesignedLaw, Parameters, register
from robust_ctrl.controllers.section6 import PAPER_GAMMA, PAPER_KD, PAPER_KP
from robust_ctrl.controllers.switching import (
    PAPER_BOUNDARY_LAYER,
    Switching,
    check_switching,
    layer_slope,
    switch,
)
from robust_ctrl.design.basis import LINEAR_SHARE, DesignBasis
from robust_ctrl.design.rules import layer_width, pd_part, robust_gain

#: PD-SMC robust gain, in N m. The paper gives none (Theorem 1 asks k > |rho|,
#: rho = M ddq_r + C dq_r + G + F). 100 exceeds the Section 6 bound of |rho|
#: on every joint (joint 3 carries P4 g = 59 N of gravity).
DEFAULT_PD_SMC_GAIN = 100.0


class _Switching:
    """What PD-SMC's arithmetic reads: one run's gains (nv,), or B runs' (B, nv).

    Declared once for the law and its batch, which both derive from it.
    """

    kp: FloatArray
    kd: FloatArray
    k: FloatArray
    phi: FloatArray
    gamma: FloatArray
    switching: Switching


class PDSlidingModeController(Controller, _Switching):
    """Model-free PD sliding-mode control (paper eq. 26-27).

    tau = kp e + kd de + k sat(S, phi),   S = gamma e + de   (eq. 13, 26)

    Stable when kd^-1 kp = gamma (eq. 36) and k exceeds |rho(t)| (Theorem 1).

    Args:
        nv: Degrees of freedom; a whole number >= 1.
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

    GAINS = gains("kp", "kd", "k", "phi", "gamma")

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
        self.nv = nv = as_count("nv", nv)
        self.kp = as_gain("kp", kp, nv)
        self.kd = as_gain("kd", kd, nv)
        self.k = as_gain("k", k, nv)
        self.phi = as_gain("phi", phi, nv)
        self.gamma = self.kp / self.kd if gamma is None else as_gain("gamma", gamma, nv)
        check_ratio_condition(self.kp, self.kd, self.gamma)
        self.switching: Switching = switching

    def compute(self, x: TrackingState) -> FloatArray:
        """PD-SMC torque, shape (nv,)."""
        return _torque(self, x)

    def velocity_gain(self, x: TrackingState) -> FloatArray:
        """diag(kd)."""
        return np.diag(self.kd)

    def layer_gain(self, x: TrackingState) -> FloatArray:
        """The layer gain: k / phi for sat and tanh, 0 for sgn."""
        return layer_slope(self.switching, self.k, self.phi)

    def batch_key(self) -> Hashable:
        """The switching function."""
        return self.switching

    @classmethod
    def batch(cls, controllers: Sequence[Controller]) -> LawBatch:
        """PD-SMC for B runs at once (:class:`PDSlidingModeBatch`)."""
        return PDSlidingModeBatch(controllers)


class PDSlidingModeBatch(_Switching, LawBatch):
    """B PD-SMC controllers of one switching function; gains (B, nv)."""

    TWIN = "pd_smc"

    def __init__(self, controllers: Sequence[Controller]) -> None:
        super().__init__(controllers)
        self.switching = cast(PDSlidingModeController, controllers[0]).switching

    def compute(self, x: BatchState) -> FloatArray:
        """PD-SMC torques, shape (B, nv)."""
        return _torque(self, x)

    def twin_inputs(self) -> TwinInputs:
        """The switching function (sgn, sat or tanh)."""
        return TwinInputs(switching=self.switching)


def _torque(law: _Switching, x: TrackingState | BatchState) -> FloatArray:
    """The torque of one run or of a batch (the same operations for both)."""
    S = law.gamma * x.e + x.de  # eq. (13)
    return (
        law.kp * x.e + law.kd * x.de + law.k * switch(law.switching, S, law.phi)
    )  # eq. (26)


def design(basis: DesignBasis) -> DesignedLaw:
    """PD-SMC from the |rho| bound over the declared set and the rate.

    The PD part at the bandwidth within :data:`LINEAR_SHARE` of the gain
    budget; k = margin times the worst |rho| along the reference (Theorem 1
    needs k > |rho|); phi such that k / phi fills the rest of the budget.
    """
    pd = pd_part(basis, LINEAR_SHARE)
    k = robust_gain(basis.required_torque)
    room = basis.gain_budget() - pd.kd
    phi = layer_width(k, room)
    binding = tuple(
        "zoh" if r <= 0.0 else b for r, b in zip(room, pd.binding, strict=True)
    )
    return DesignedLaw(
        {"kp": pd.kp, "kd": pd.kd, "k": k, "phi": phi, "gamma": pd.gamma},
        binding,
        np.where(room > 0.0, pd.reached, 0.0),
    )


def envelope(basis: DesignBasis, parameters: Parameters) -> FloatArray:
    """Near the reference the PD part vanishes and k sw(S) carries rho: |tau| <= k.

    Never below the torque the reference needs (a k under |rho| is the
    bound's problem, reported by it).
    """
    k = np.abs(np.asarray(parameters["k"], dtype=float))
    return np.maximum(basis.required_torque, k)


def paper(nv: int) -> Parameters:
    """Section 6's PD gains, phi = 0.02, k = :data:`DEFAULT_PD_SMC_GAIN`."""
    return {
        "kp": np.full(nv, PAPER_KP),
        "kd": np.full(nv, PAPER_KD),
        "k": np.full(nv, DEFAULT_PD_SMC_GAIN),
        "phi": np.full(nv, PAPER_BOUNDARY_LAYER),
        "gamma": np.full(nv, PAPER_GAMMA),
    }


register(
    "pd_smc",
    PDSlidingModeController,
    label="PD-SMC",
    model_based=False,
    design=design,
    paper=paper,
    bound="required_torque",
    envelope=envelope,
)
