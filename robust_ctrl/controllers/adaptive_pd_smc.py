"""The paper's adaptive PD-SMC (eq. 42-45, Theorem 2), in both readings."""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import Literal, cast

import numpy as np
from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, as_count, as_gain, as_vector
from robust_ctrl.controllers.base import (
    BatchState,
    Controller,
    Gain,
    LawBatch,
    TrackingState,
    TwinInputs,
    check_ratio_condition,
    gains,
)
from robust_ctrl.controllers.registry import DesignedLaw, Parameters, register
from robust_ctrl.controllers.section6 import (
    PAPER_ADAPTATION_RATE,
    PAPER_GAMMA,
    PAPER_KD,
    PAPER_KP,
)
from robust_ctrl.controllers.switching import PAPER_BOUNDARY_LAYER, saturation
from robust_ctrl.design.basis import LINEAR_SHARE, DesignBasis
from robust_ctrl.design.rules import adaptation_rate, layer_width, pd_part, robust_gain
from robust_ctrl.errors import ConfigurationError

Adaptation = Literal["additive", "switching_gain"]
#: Initial estimate of Section 6, rho_hat(0) = [0.01, 0.01, 0.06, 0.02].
PAPER_RHO0 = (0.01, 0.01, 0.06, 0.02)
#: Default reading of eq. (44): the additive law, the one eq. (42) writes and
#: the only one Theorem 2's cancellation closes for (docs/paper.md).
DEFAULT_ADAPTATION: Adaptation = "additive"


class _Estimating:
    """What the adaptive law's arithmetic reads: one run's (nv,) or B runs' (B, nv).

    Declared once for the law and its batch, which both derive from it.
    """

    kp: FloatArray
    kd: FloatArray
    L: FloatArray
    phi: FloatArray
    gamma: FloatArray
    rho_hat: FloatArray
    rho_max: FloatArray | None


class AdaptivePDSMC(Controller, _Estimating):
    """Adaptive PD sliding-mode control, model free and bound free.

    ``adaptation="additive"`` (default, eq. 42-44 with the sign the proof needs):

        tau = kp e + kd de + rho_hat                       (eq. 42)
        d rho_hat / dt = + L S                             (eq. 44 [open] sign)

    The paper prints ``-L^T S``, which is the law for rho_tilde = rho - rho_hat
    (eq. 43), not for rho_hat: with ``-`` the estimate moves away from rho.

    ``adaptation="switching_gain"`` (the reading of proof line (54) and of the
    boundary layer listed for this method in Section 6):

        tau = kp e + kd de + rho_hat ⊙ sat(S, phi)
        d rho_hat / dt = L |S|

    Either way rho_hat advances once per control period by forward Euler,
    ``rho_hat(t) = rho_hat(t - T) + T d rho_hat / dt`` (the discrete eq. 45).

    ``rho_max`` bounds the estimate, |rho_hat_i| <= rho_max_i (projection,
    the usual guard of adaptive laws; not in the paper, off by default): in
    the switching-gain reading rho_hat only grows, and so does the layer gain
    rho_hat / phi, until the sampled loop chatters.

    Args:
        nv: Degrees of freedom; a whole number >= 1.
        kp: Proportional gain, shape (nv,) or scalar, in N m / rad; > 0.
        kd: Derivative gain, shape (nv,) or scalar, in N m s / rad; > 0.
        adaptation_rate: L (diagonal), shape (nv,) or scalar; > 0; in
            N m / rad (L S, S in rad / s, is a rate in N m / s).
        rho0: rho_hat(0), shape (nv,) or scalar, in N m; zeros when None.
            Section 6 uses :data:`PAPER_RHO0`. In the additive reading
            rho_hat estimates a torque and may be negative; in the
            switching-gain reading it is a gain and must be >= 0. With
            ``rho_max``, |rho0| <= rho_max in every entry.
        adaptation: ``"additive"`` or ``"switching_gain"``.
        phi: Boundary-layer width of the switching-gain reading, in rad / s.
        gamma: Sliding-surface slope in 1 / s; kp / kd when None (eq. 36).
        rho_max: Bound of |rho_hat|, shape (nv,) or scalar, in N m; > 0;
            unbounded (the paper's law) when None.

    Raises:
        TypeError: If ``nv`` is not a whole number.
        ConfigurationError: On an unknown ``adaptation``, a gain of the wrong
            shape or sign, a negative ``rho0`` in the switching-gain reading,
            or a ``rho0`` outside +-``rho_max``.

    Warns:
        GainConditionWarning: If ``kp / kd != gamma``.
    """

    GAINS = (*gains("kp", "kd", "L", "phi", "gamma"), Gain("rho_max", optional=True))
    STATE = "rho_hat"

    def __init__(
        self,
        nv: int,
        kp: ArrayLike = PAPER_KP,
        kd: ArrayLike = PAPER_KD,
        adaptation_rate: ArrayLike = PAPER_ADAPTATION_RATE,
        rho0: ArrayLike | None = None,
        adaptation: Adaptation = DEFAULT_ADAPTATION,
        phi: ArrayLike = PAPER_BOUNDARY_LAYER,
        gamma: ArrayLike | None = None,
        rho_max: ArrayLike | None = None,
    ) -> None:
        if adaptation not in ("additive", "switching_gain"):
            raise ConfigurationError(
                f"adaptation must be 'additive' or 'switching_gain', got {adaptation!r}"
            )
        self.nv = nv = as_count("nv", nv)
        self.kp = as_gain("kp", kp, nv)
        self.kd = as_gain("kd", kd, nv)
        self.L = as_gain("adaptation_rate", adaptation_rate, nv)
        self.rho0 = np.zeros(nv) if rho0 is None else _initial_estimate(rho0, nv)
        self.phi = as_gain("phi", phi, nv)
        self.gamma = self.kp / self.kd if gamma is None else as_gain("gamma", gamma, nv)
        check_ratio_condition(self.kp, self.kd, self.gamma)
        self.rho_max = None if rho_max is None else as_gain("rho_max", rho_max, nv)
        _check_initial_estimate(self.rho0, adaptation, self.rho_max)
        self.adaptation: Adaptation = adaptation
        self.rho_hat: FloatArray = self.rho0.copy()

    def reset(self) -> None:
        """Return rho_hat to rho0."""
        self.rho_hat[...] = self.rho0

    def compute(self, x: TrackingState) -> FloatArray:
        """Adaptive PD-SMC torque, shape (nv,)."""
        return _torque(self, x, self.adaptation == "additive")

    def advance(self, x: TrackingState, dt: float) -> None:
        """One forward-Euler step of the adaptation law (eq. 44-45)."""
        _adapt(self, x, dt, self.adaptation == "additive")

    @property
    def state(self) -> FloatArray:
        """rho_hat, shape (nv,), in N m."""
        return self.rho_hat.copy()

    def _restore(self, state: FloatArray) -> None:
        _check_initial_estimate(state, self.adaptation, self.rho_max, "state")
        self.rho_hat[...] = state

    def velocity_gain(self, x: TrackingState) -> FloatArray:
        """diag(kd)."""
        return np.diag(self.kd)

    def layer_gain(self, x: TrackingState) -> FloatArray:
        """The layer gain: rho_hat / phi in the switching-gain reading.

        rho_max / phi when the estimate is bounded (the gain it can reach);
        0 in the additive reading, which has no switching term.
        """
        if self.adaptation == "additive":
            return np.zeros(self.nv)
        reach = np.abs(self.rho_hat) if self.rho_max is None else self.rho_max
        return reach / self.phi

    @property
    def layer_bounded(self) -> bool:
        """False in the switching-gain reading with an unbounded estimate."""
        return self.adaptation == "additive" or self.rho_max is not None

    def batch_key(self) -> Hashable:
        """The reading, and whether the estimate is bounded."""
        return (self.adaptation, self.rho_max is None)

    @classmethod
    def batch(cls, controllers: Sequence[Controller]) -> LawBatch:
        """Adaptive PD-SMC for B runs at once (:class:`AdaptivePDSMCBatch`)."""
        return AdaptivePDSMCBatch(controllers)


class AdaptivePDSMCBatch(LawBatch, _Estimating):
    """B adaptive PD-SMC controllers of one reading; rho_hat in one (B, nv) array."""

    TWIN = "adaptive"

    def __init__(self, controllers: Sequence[Controller]) -> None:
        super().__init__(controllers)
        first = cast(AdaptivePDSMC, controllers[0])
        self.additive = first.adaptation == "additive"

    def compute(self, x: BatchState) -> FloatArray:
        """Adaptive PD-SMC torques, shape (B, nv)."""
        return _torque(self, x, self.additive)

    def advance(self, x: BatchState, dt: float) -> None:
        """One forward-Euler step of every run's adaptation law (eq. 44-45)."""
        _adapt(self, x, dt, self.additive)

    def twin_inputs(self) -> TwinInputs:
        """The reading: additive or switching gain."""
        return TwinInputs(flags={"additive": self.additive})


def _torque(
    law: _Estimating, x: TrackingState | BatchState, additive: bool
) -> FloatArray:
    """The torque of one run or of a batch (the same operations for both)."""
    pd = law.kp * x.e + law.kd * x.de
    if additive:
        return pd + law.rho_hat  # eq. (42)
    return pd + law.rho_hat * saturation(law.gamma * x.e + x.de, law.phi)


def _adapt(
    law: _Estimating, x: TrackingState | BatchState, dt: float, additive: bool
) -> None:
    """One forward-Euler step of rho_hat in place (eq. 44-45), one run or a batch."""
    S = law.gamma * x.e + x.de
    if additive:
        law.rho_hat += dt * law.L * S
    else:
        law.rho_hat += dt * law.L * np.abs(S)
    if law.rho_max is not None:
        np.clip(law.rho_hat, -law.rho_max, law.rho_max, out=law.rho_hat)


def _initial_estimate(rho0: ArrayLike, nv: int) -> FloatArray:
    """rho0 as shape (nv,); a scalar stands for the same value on every joint."""
    return as_vector("rho0", np.full(nv, rho0) if np.ndim(rho0) == 0 else rho0, nv)


def _check_initial_estimate(
    rho0: FloatArray,
    adaptation: Adaptation,
    rho_max: FloatArray | None,
    name: str = "rho0",
) -> None:
    """Refuse an estimate the law would clip, or a negative switching gain."""
    # in the switching-gain reading rho_hat multiplies sat(S, phi): a gain
    if adaptation == "switching_gain" and np.any(rho0 < 0.0):
        j = int(np.flatnonzero(rho0 < 0.0)[0])
        raise ConfigurationError(
            f"{name} must be >= 0 in every entry with adaptation='switching_gain' "
            f"(rho_hat is a gain there), got {rho0[j]} at index {j}"
        )
    # the projection would clip it silently after the first period
    if rho_max is not None and np.any(np.abs(rho0) > rho_max):
        j = int(np.flatnonzero(np.abs(rho0) > rho_max)[0])
        raise ConfigurationError(
            f"{name} must lie within +-rho_max in every entry, got {rho0[j]} "
            f"at index {j}, where rho_max = {rho_max[j]}"
        )


def _design(basis: DesignBasis, adaptation: Adaptation) -> DesignedLaw:
    """Both readings: the PD part, L = kp / 3, rho_hat(0) = 0, a bounded estimate.

    The estimate is bounded by margin times the worst |rho| over the set
    (what it must learn); in the switching-gain reading phi gives the layer
    gain rho_max / phi the part of the budget the PD part leaves.
    """
    share = 1.0 if adaptation == "additive" else LINEAR_SHARE
    pd = pd_part(basis, share)
    rho_max = robust_gain(basis.required_torque)
    parameters: dict[str, object] = {
        "kp": pd.kp,
        "kd": pd.kd,
        "adaptation_rate": adaptation_rate(pd.kp),
        "rho0": np.zeros(basis.nv),
        "gamma": pd.gamma,
        "rho_max": rho_max,
    }
    binding, reached = pd.binding, pd.reached
    if adaptation == "switching_gain":
        room = basis.gain_budget() - pd.kd
        parameters["phi"] = layer_width(rho_max, room)
        binding = tuple(
            "zoh" if r <= 0.0 else b for r, b in zip(room, pd.binding, strict=True)
        )
        reached = np.where(room > 0.0, reached, 0.0)
    return DesignedLaw(parameters, binding, reached)


def design_additive(basis: DesignBasis) -> DesignedLaw:
    """The additive reading's design (see :func:`_design`)."""
    return _design(basis, "additive")


def design_switching(basis: DesignBasis) -> DesignedLaw:
    """The switching-gain reading's design (see :func:`_design`)."""
    return _design(basis, "switching_gain")


def envelope(basis: DesignBasis, parameters: Parameters) -> FloatArray:
    """Near the reference tau is rho_hat (times sw(S)): at most rho_max.

    Without a bound the estimate tends to the torque the reference needs.
    """
    rho_max = parameters.get("rho_max")
    if rho_max is None:
        return basis.required_torque
    return np.maximum(basis.required_torque, np.asarray(rho_max, dtype=float))


def paper(nv: int) -> Parameters:
    """Section 6: kp 300, kd 60, L 100, phi 0.02, rho_hat(0) on 4 joints.

    On another number of joints rho_hat(0) is zero.
    """
    return {
        "kp": np.full(nv, PAPER_KP),
        "kd": np.full(nv, PAPER_KD),
        "adaptation_rate": np.full(nv, PAPER_ADAPTATION_RATE),
        "rho0": np.array(PAPER_RHO0) if nv == len(PAPER_RHO0) else np.zeros(nv),
        "phi": np.full(nv, PAPER_BOUNDARY_LAYER),
        "gamma": np.full(nv, PAPER_GAMMA),
    }


register(
    "adaptive_additive",
    AdaptivePDSMC,
    label="adaptive PD-SMC (additive)",
    model_based=False,
    design=design_additive,
    paper=paper,
    options={"adaptation": "additive"},
    envelope=envelope,
)
register(
    "adaptive_switching",
    AdaptivePDSMC,
    label="adaptive PD-SMC (switching gain)",
    model_based=False,
    design=design_switching,
    paper=paper,
    options={"adaptation": "switching_gain"},
    envelope=envelope,
)
