"""Conventional sliding-mode control, model based (paper eq. 13-25)."""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import Literal, cast, get_args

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
from robust_ctrl.controllers.section6 import PAPER_GAMMA
from robust_ctrl.controllers.switching import (
    PAPER_BOUNDARY_LAYER,
    Switching,
    check_switching,
    layer_slope,
    switch,
)
from robust_ctrl.design.basis import DesignBasis
from robust_ctrl.design.rules import layer_width, robust_gain
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.nominal import NominalModel, as_nominal

FrictionCompensation = Literal["nominal", "none"]

#: SMC switching gain, in N m. The paper gives none ([open]: "it must exceed
#: the upper bound of the uncertainty"). 10 N m per joint exceeds the bound of
#: the Section 6 mismatch along the reference (1.6, 1.6, 6.0, 0 N m), which
#: ``robust-ctrl benchmark`` prints.
DEFAULT_SMC_GAIN = 10.0
#: What u_eq compensates of friction: eq. (23) as printed includes the
#: nominal F_o(dq).
DEFAULT_FRICTION_COMPENSATION: FrictionCompensation = "nominal"


class _Sliding:
    """What SMC's arithmetic reads: one run's gains (nv,), or B runs' (B, nv).

    Declared once for the law and its batch, which both derive from it.
    """

    gamma: FloatArray
    k: FloatArray
    phi: FloatArray
    switching: Switching
    #: F_o (one run's or B runs'), or None when u_eq leaves it out.
    friction: Friction | None


class SlidingModeController(Controller, _Sliding):
    """``u = u_eq + k switch(S)`` with ``u_eq`` from the nominal model.

    S = gamma e + de                                            (eq. 13)
    u_eq = M_o (ddq_d + gamma de) + C_o dq + F_o + G_o           (eq. 23)
    u = u_eq + k sgn(S)                                         (eq. 24-25)

    ``u_eq`` is Pinocchio's RNEA on the nominal model at the acceleration
    ``ddq_d + gamma de``, plus the nominal friction unless
    ``friction_compensation="none"``.

    Args:
        nominal: The nominal model (never the plant's).
        gamma: Sliding-surface slope, shape (nv,) or scalar, in 1 / s; > 0.
        k: Switching gain, shape (nv,) or scalar, in N m; > 0.
        switching: ``"sign"`` (eq. 25, the default: the paper's SMC section
            writes sgn; whether Section 6 used sgn or sat is [open]),
            ``"sat"`` or ``"tanh"``.
        phi: Boundary-layer width for sat / tanh, in rad / s; > 0.
        friction_compensation: ``"nominal"`` (eq. 23 as printed: u_eq
            includes F_o(dq) at the measured velocity) or ``"none"``
            (u_eq = M_o (ddq_d + gamma de) + C_o dq + G_o, a common
            simplification that leaves friction to the switching term).

    Raises:
        TypeError: If ``nominal`` is not a :class:`NominalModel`.
        ConfigurationError: If ``friction_compensation`` or ``switching`` is
            not one of its choices, or a gain is out of range.
    """

    GAINS = gains("gamma", "k", "phi")

    def __init__(
        self,
        nominal: NominalModel,
        gamma: ArrayLike = PAPER_GAMMA,
        k: ArrayLike = DEFAULT_SMC_GAIN,
        switching: Switching = "sign",
        phi: ArrayLike = PAPER_BOUNDARY_LAYER,
        friction_compensation: FrictionCompensation = DEFAULT_FRICTION_COMPENSATION,
    ) -> None:
        check_switching(switching)
        choices = get_args(FrictionCompensation)
        if friction_compensation not in choices:
            raise ConfigurationError(
                f"friction_compensation must be one of {choices}, "
                f"got {friction_compensation!r}"
            )
        self.nominal = as_nominal(nominal)
        self.nv = nominal.nv
        self.gamma = as_gain("gamma", gamma, self.nv)
        self.k = as_gain("k", k, self.nv)
        self.phi = as_gain("phi", phi, self.nv)
        self.switching: Switching = switching
        self.friction_compensation: FrictionCompensation = friction_compensation
        #: The nominal friction F_o that u_eq compensates, or None.
        self.friction: Friction | None = (
            None if friction_compensation == "none" else self.nominal.friction
        )

    def equivalent_control(self, x: TrackingState) -> FloatArray:
        """u_eq of eq. (23), shape (nv,), in N m (without F_o if so chosen)."""
        return _equivalent_control(self, x, self.nominal.inverse_dynamics)

    def compute(self, x: TrackingState) -> FloatArray:
        """SMC torque, shape (nv,)."""
        return _torque(self, x, self.nominal.inverse_dynamics)

    def velocity_gain(self, x: TrackingState) -> FloatArray:
        """M_o(q) diag(gamma): u_eq's feedback on de."""
        return self.nominal.mass_matrix(x.q) * self.gamma

    def layer_gain(self, x: TrackingState) -> FloatArray:
        """The layer gain: k / phi for sat and tanh, 0 for sgn."""
        return layer_slope(self.switching, self.k, self.phi)

    def batch_key(self) -> Hashable:
        """Switching, friction compensation, and the nominal model."""
        return (self.switching, self.friction_compensation, nominal_key(self.nominal))

    @classmethod
    def batch(cls, controllers: Sequence[Controller]) -> LawBatch:
        """SMC for B runs at once (:class:`SlidingModeBatch`)."""
        return SlidingModeBatch(controllers)


class SlidingModeBatch(_Sliding, LawBatch):
    """B SMC controllers on one nominal model: one batched RNEA per period."""

    TWIN = "smc"

    def __init__(self, controllers: Sequence[Controller]) -> None:
        super().__init__(controllers)
        first = cast(SlidingModeController, controllers[0])
        self.nominal = first.nominal
        self.switching = first.switching
        compensated = first.friction_compensation == "nominal"
        nominals = [cast(SlidingModeController, c).nominal for c in controllers]
        self.friction = NominalFriction(nominals) if compensated else None

    def compute(self, x: BatchState) -> FloatArray:
        """SMC torques, shape (B, nv)."""
        return _torque(self, x, self.nominal.inverse_dynamics_batch)

    def twin_inputs(self) -> TwinInputs | None:
        """The nominal model, its friction when compensated, the switching function."""
        body = self.nominal.native_body()
        if body is None:
            return None
        friction = cast(NominalFriction | None, self.friction)
        return TwinInputs(
            {} if friction is None else friction.arrays(),
            body,
            {"compensate": friction is not None},
            self.switching,
        )


def _equivalent_control(
    law: _Sliding, x: TrackingState | BatchState, inverse_dynamics: InverseDynamics
) -> FloatArray:
    """u_eq of one run or of a batch (the same operations for both)."""
    ddq = x.reference.ddq + law.gamma * x.de
    u_eq = inverse_dynamics(x.q, x.dq, ddq)
    friction = law.friction
    if friction is None:
        return u_eq
    return u_eq + friction.torque(x.dq)  # eq. (23)


def _torque(
    law: _Sliding, x: TrackingState | BatchState, inverse_dynamics: InverseDynamics
) -> FloatArray:
    """The torque of one run or of a batch (the same operations for both)."""
    S = law.gamma * x.e + x.de  # eq. (13)
    u_eq = _equivalent_control(law, x, inverse_dynamics)
    return u_eq + law.k * switch(law.switching, S, law.phi)  # eq. (24-25)


def design(basis: DesignBasis) -> DesignedLaw:
    """SMC from the mismatch bound over the declared set and the rate.

    gamma = w (the surface's error decays at the bandwidth); k = margin times
    the worst |true - nominal| along the reference (eq. 24-25 need k above
    it); phi such that the layer gain k / phi fills what the zero-order-hold
    budget leaves after u_eq's own feedback gamma M_o. Inside the layer the
    mismatch then holds |S| <= phi bound / k, so |e| <= phi bound / (k gamma).
    """
    gamma = np.full(basis.nv, basis.bandwidth)
    k = robust_gain(basis.mismatch)
    room = basis.gain_budget(full_mode=basis.bandwidth * basis.full_coupling)
    phi = layer_width(k, room)
    binding = tuple("zoh" if r <= 0.0 else "layer" for r in room)
    predicted = predicted_error(basis, {"gamma": gamma, "k": k, "phi": phi})
    return DesignedLaw(
        {"gamma": gamma, "k": k, "phi": phi},
        binding,
        np.where(room > 0.0, gamma, 0.0),
        (
            "predicted |e| inside the layer: "
            + " ".join(f"{v:.3g}" for v in predicted)
            + " (rad or m)",
        ),
    )


def predicted_error(basis: DesignBasis, parameters: Parameters) -> FloatArray:
    """Largest |e| per joint inside the boundary layer, (nv,), in rad (m).

    Inside the layer the switching term is k S / phi, which holds the
    mismatch (at most ``basis.mismatch``) at |S| <= phi mismatch / k; on the
    surface S = de + gamma e that leaves |e| <= phi mismatch / (k gamma) once
    settled (eq. 24-25 with sat in place of sgn).

    Args:
        basis: What the design saw.
        parameters: The law's gamma, k, phi, each (nv,).
    """
    gamma, k, phi = (
        np.asarray(parameters[key], dtype=float) for key in ("gamma", "k", "phi")
    )
    return phi * basis.mismatch / (k * gamma)


def envelope(basis: DesignBasis, parameters: Parameters) -> FloatArray:
    """u_eq (at most the torque the reference needs) plus the switching gain k."""
    return basis.required_torque + np.abs(np.asarray(parameters["k"], dtype=float))


def paper(nv: int) -> Parameters:
    """Section 6: gamma = 5, phi = 0.02, k = :data:`DEFAULT_SMC_GAIN`."""
    return {
        "gamma": np.full(nv, PAPER_GAMMA),
        "k": np.full(nv, DEFAULT_SMC_GAIN),
        "phi": np.full(nv, PAPER_BOUNDARY_LAYER),
    }


register(
    "smc_sgn",
    SlidingModeController,
    label="SMC (sgn)",
    model_based=True,
    design=design,
    paper=paper,
    bound="mismatch",
    envelope=envelope,
    options={"switching": "sign"},
)
register(
    "smc_sat",
    SlidingModeController,
    label="SMC (sat)",
    model_based=True,
    design=design,
    paper=paper,
    bound="mismatch",
    envelope=envelope,
    options={"switching": "sat"},
)
