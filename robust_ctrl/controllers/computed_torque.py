"""Computed-torque (inverse-dynamics) control on the nominal model."""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import Protocol, cast

import numpy as np
from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, as_gain
from robust_ctrl.controllers.base import (
    BatchState,
    Controller,
    Friction,
    InverseDynamics,
    LawBatch,
    NominalFriction,
    TrackingState,
    TwinInputs,
    gains,
    nominal_key,
)
from robust_ctrl.controllers.registry import DesignedLaw, Parameters, register
from robust_ctrl.design.basis import ZOH_TARGET, DesignBasis
from robust_ctrl.model.nominal import NominalModel, as_nominal

#: Outer-loop gains putting a double pole at -5 / s (the paper's gamma).
DEFAULT_CT_KP = 25.0
DEFAULT_CT_KD = 10.0


class ComputedTorqueController(Controller):
    """``tau = M_o (ddq_d + kd de + kp e) + C_o dq + G_o + F_o``.

    With exact model knowledge the error obeys ``ddot e + kd de + kp e = 0``.

    Args:
        nominal: The nominal model (never the plant's).
        kp: Outer-loop stiffness, shape (nv,) or scalar, in 1 / s^2; > 0.
        kd: Outer-loop damping, shape (nv,) or scalar, in 1 / s; > 0.

    Raises:
        TypeError: If ``nominal`` is not a :class:`NominalModel`.
        ConfigurationError: On a gain of the wrong shape or sign.
    """

    GAINS = gains("kp", "kd")

    def __init__(
        self,
        nominal: NominalModel,
        kp: ArrayLike = DEFAULT_CT_KP,
        kd: ArrayLike = DEFAULT_CT_KD,
    ) -> None:
        self.nominal = as_nominal(nominal)
        self.nv = nominal.nv
        self.kp = as_gain("kp", kp, self.nv)
        self.kd = as_gain("kd", kd, self.nv)
        self.gamma = self.kp / self.kd

    @property
    def friction(self) -> Friction:
        """The nominal friction F_o added to the inverse dynamics."""
        return self.nominal.friction

    def compute(self, x: TrackingState) -> FloatArray:
        """Computed torque, shape (nv,)."""
        return _torque(self, x, self.nominal.inverse_dynamics)

    def velocity_gain(self, x: TrackingState) -> FloatArray:
        """M_o(q) diag(kd)."""
        return self.nominal.mass_matrix(x.q) * self.kd

    def batch_key(self) -> Hashable:
        """The nominal model."""
        return nominal_key(self.nominal)

    @classmethod
    def batch(cls, controllers: Sequence[Controller]) -> LawBatch:
        """Computed torque for B runs at once (:class:`ComputedTorqueBatch`)."""
        return ComputedTorqueBatch(controllers)


class ComputedTorqueBatch(LawBatch):
    """B computed-torque controllers on one nominal model; one batched RNEA."""

    TWIN = "computed_torque"
    kp: FloatArray
    kd: FloatArray

    def __init__(self, controllers: Sequence[Controller]) -> None:
        super().__init__(controllers)
        self.nominal = cast(ComputedTorqueController, controllers[0]).nominal
        self.friction = NominalFriction(
            [cast(ComputedTorqueController, c).nominal for c in controllers]
        )

    def compute(self, x: BatchState) -> FloatArray:
        """Computed torques, shape (B, nv)."""
        return _torque(self, x, self.nominal.inverse_dynamics_batch)

    def twin_inputs(self) -> TwinInputs | None:
        """The nominal model and its friction (either Coulomb model)."""
        body = self.nominal.native_body()
        if body is None:
            return None
        return TwinInputs(self.friction.arrays(), body)


class _OuterLoop(Protocol):
    """What the law's arithmetic reads: one run's gains (nv,), or B runs' (B, nv)."""

    kp: FloatArray
    kd: FloatArray

    @property
    def friction(self) -> Friction:
        """F_o, one run's or B runs'."""


def _torque(
    law: _OuterLoop, x: TrackingState | BatchState, inverse_dynamics: InverseDynamics
) -> FloatArray:
    """The torque of one run or of a batch (the same operations for both)."""
    ddq = x.reference.ddq + law.kd * x.de + law.kp * x.e
    return inverse_dynamics(x.q, x.dq, ddq) + law.friction.torque(x.dq)


def design(basis: DesignBasis) -> DesignedLaw:
    """A double pole at -w on every joint, w capped by the rate.

    The loop's velocity gain is M_o diag(kd) (+ viscous friction), whose
    fastest mode over the set is at most max(kd) nu + the plant's own
    viscous mode; kd = 2 w must keep that within the zero-order-hold target.
    """
    limit = (ZOH_TARGET / basis.control_period - basis.plant_mode) / (
        2.0 * basis.full_coupling
    )
    w = min(basis.bandwidth, max(limit, 0.0))
    binding = ("bandwidth" if w == basis.bandwidth else "zoh",) * basis.nv
    return DesignedLaw(
        {"kp": np.full(basis.nv, w * w), "kd": np.full(basis.nv, 2.0 * w)},
        binding,
        np.full(basis.nv, w),
    )


def paper(nv: int) -> Parameters:
    """The benchmark's double pole at -5 / s (the paper's gamma)."""
    return {"kp": np.full(nv, DEFAULT_CT_KP), "kd": np.full(nv, DEFAULT_CT_KD)}


register(
    "computed_torque",
    ComputedTorqueController,
    label="computed torque",
    model_based=True,
    design=design,
    paper=paper,
)
