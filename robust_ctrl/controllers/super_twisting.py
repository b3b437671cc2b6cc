"""Super-twisting sliding-mode control (a second-order sliding mode), two readings.

With this code's convention (e = q_d - q, de = dq_d - dq, u = u_0 + k sgn(S)),
the super-twisting algorithm (Levant 1993) is, per joint:

    S = gamma e + de                                        (eq. 13)
    tau = u_0 + k1 |S|^(1/2) sgn(S) + v                     (ST)
    dv/dt = k2 sgn(S)                                       (ST)

``super_twisting`` takes SMC's equivalent control for u_0 (eq. 23, RNEA on the
nominal model); ``pd_super_twisting`` takes PD-SMC's linear part kp e + kd de
(eq. 26) and knows no model. The switching is continuous: sgn enters only
through the integral v and through the root, which vanishes at S = 0.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Hashable, Sequence
from typing import Protocol, cast, get_args

import numpy as np
from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, as_count, as_gain
from robust_ctrl.controllers.base import (
    BatchState,
    Controller,
    LawBatch,
    NominalFriction,
    TrackingState,
    TwinInputs,
    check_ratio_condition,
    gains,
    nominal_key,
)
from robust_ctrl.controllers.registry import DesignedLaw, Parameters, register
from robust_ctrl.controllers.section6 import (
    PAPER_DURATION,
    PAPER_GAMMA,
    PAPER_KD,
    PAPER_KP,
    paper_reference,
)
from robust_ctrl.controllers.smc import (
    DEFAULT_FRICTION_COMPENSATION,
    FrictionCompensation,
)
from robust_ctrl.design.basis import BOUND_MARGIN, LINEAR_SHARE, DesignBasis
from robust_ctrl.design.rules import pd_part, robust_gain
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.friction import JointFriction
from robust_ctrl.model.nominal import NominalModel, as_nominal
from robust_ctrl.model.sign import sgn
from robust_ctrl.model.uncertainty import (
    UncertaintyDistribution,
    add_payload,
    scale_links,
)
from robust_ctrl.robots.scara import load_scara

#: Share of the robust gain k_r (margin times the torque bound) that the
#: sampled loop's torque may swing by from one control period to the next:
#: the design's chattering budget, T k1^2 / M_eff <= CHATTER_SHARE k_r. A
#: relay k_r sgn(S) swings by 2 k_r; a boundary layer inside its zero-order
#: hold budget does not chatter at all.
CHATTER_SHARE = 0.1
#: Control period the paper's benchmark runs at, s (``RunOptions``' default).
PAPER_PERIOD = 1e-4
#: The paper's declared uncertainty: links' masses and friction +-15 %, as
#: the benchmark's own checks declare it (``PaperScenario.problem``).
PAPER_DECLARED = UncertaintyDistribution(
    mass=0.15, friction=0.15, inertia_scaling="none"
)


class _TwistingLaw(Controller):
    """The state both readings share: v, shape (nv,), in N m, from v = 0."""

    STATE = "v"

    k1: FloatArray
    k2: FloatArray
    v: FloatArray

    def reset(self) -> None:
        """Set v = 0."""
        self.v[...] = 0.0

    def advance(self, x: TrackingState, dt: float) -> None:
        """One forward-Euler step of v, in place."""
        _twist(self, x, dt)

    @property
    def state(self) -> FloatArray:
        """v, shape (nv,), in N m."""
        return self.v.copy()

    def _restore(self, state: FloatArray) -> None:
        self.v[...] = state


class _TwistingBatch(LawBatch):
    """B runs' v in the batch's own (B, nv) array."""

    gamma: FloatArray
    k1: FloatArray
    k2: FloatArray
    v: FloatArray

    def advance(self, x: BatchState, dt: float) -> None:
        """One forward-Euler step of every run's v, in place."""
        _twist(self, x, dt)


class SuperTwistingSMC(_TwistingLaw):
    """Super-twisting SMC on the nominal model's equivalent control.

    S = gamma e + de                                          (eq. 13)
    u_eq = M_o (ddq_d + gamma de) + C_o dq + F_o + G_o         (eq. 23)
    tau = u_eq + k1 |S|^(1/2) sgn(S) + v,  dv/dt = k2 sgn(S)   (ST)

    v advances once per control period by forward Euler,
    v(t + T) = v(t) + T k2 sgn(S(t)), from v = 0. The root term has no
    boundary layer (its slope k1 / (2 |S|^(1/2)) is unbounded at S = 0), so
    :meth:`layer_gain` is 0 as for a relay; held over a period the loop
    chatters in a band |S| ~ (T k1 / (2 M))^2, whose torque swing
    T k1^2 / M the design bounds (:func:`design`).

    Args:
        nominal: The nominal model (never the plant's).
        gamma: Sliding-surface slope, shape (nv,) or scalar, in 1 / s; > 0.
        k1: Root gain, shape (nv,) or scalar, in N m s^(1/2) / rad^(1/2)
            (N m per (rad / s)^(1/2)); > 0.
        k2: Integral gain, shape (nv,) or scalar, in N m / s; > 0.
        friction_compensation: ``"nominal"`` (u_eq includes F_o(dq), eq. 23
            as printed) or ``"none"`` (friction left to the twisting terms).

    Raises:
        TypeError: If ``nominal`` is not a :class:`NominalModel`.
        ConfigurationError: If ``friction_compensation`` is not one of its
            choices, or a gain is out of range.
    """

    GAINS = gains("gamma", "k1", "k2")

    def __init__(
        self,
        nominal: NominalModel,
        gamma: ArrayLike = PAPER_GAMMA,
        k1: ArrayLike = 1.0,
        k2: ArrayLike = 1.0,
        friction_compensation: FrictionCompensation = DEFAULT_FRICTION_COMPENSATION,
    ) -> None:
        choices = get_args(FrictionCompensation)
        if friction_compensation not in choices:
            raise ConfigurationError(
                f"friction_compensation must be one of {choices}, "
                f"got {friction_compensation!r}"
            )
        self.nominal = as_nominal(nominal)
        self.nv = nv = nominal.nv
        self.gamma = as_gain("gamma", gamma, nv)
        self.k1 = as_gain("k1", k1, nv)
        self.k2 = as_gain("k2", k2, nv)
        self.friction_compensation: FrictionCompensation = friction_compensation
        self.friction: JointFriction | None = (
            nominal.friction if friction_compensation == "nominal" else None
        )
        self.v = np.zeros(nv)

    def compute(self, x: TrackingState) -> FloatArray:
        """Super-twisting SMC torque, shape (nv,), in N m."""
        return _torque(self, x, _equivalent_control(self, x))

    def velocity_gain(self, x: TrackingState) -> FloatArray:
        """M_o(q) diag(gamma): u_eq's feedback on de (the root term has no slope)."""
        return self.nominal.mass_matrix(x.q) * self.gamma

    def batch_key(self) -> Hashable:
        """Friction compensation and the nominal model."""
        return (self.friction_compensation, nominal_key(self.nominal))

    @classmethod
    def batch(cls, controllers: Sequence[Controller]) -> LawBatch:
        """Super-twisting SMC for B runs at once (:class:`SuperTwistingBatch`)."""
        return SuperTwistingBatch(controllers)


class SuperTwistingBatch(_TwistingBatch):
    """B super-twisting SMCs on one nominal model; v in one (B, nv) array."""

    TWIN = "super_twisting"

    def __init__(self, controllers: Sequence[Controller]) -> None:
        super().__init__(controllers)
        first = cast(SuperTwistingSMC, controllers[0])
        self.nominal = first.nominal
        nominals = [cast(SuperTwistingSMC, c).nominal for c in controllers]
        self.friction = (
            NominalFriction(nominals) if first.friction is not None else None
        )

    def compute(self, x: BatchState) -> FloatArray:
        """Super-twisting SMC torques, shape (B, nv), in N m."""
        return _torque(self, x, _equivalent_control(self, x))

    def twin_inputs(self) -> TwinInputs | None:
        """The nominal model and, compensated, its friction (sgn Coulomb only)."""
        body = self.nominal.native_body()
        friction = self.friction
        if body is None or not (friction is None or friction.sign):
            return None
        return TwinInputs(
            {} if friction is None else friction.arrays(smoothing=False),
            body,
            {"compensate": friction is not None},
        )


class PDSuperTwisting(_TwistingLaw):
    """Model-free super-twisting: PD-SMC's linear part in place of u_eq.

    S = gamma e + de                                          (eq. 13)
    tau = kp e + kd de + k1 |S|^(1/2) sgn(S) + v               (eq. 26, ST)
    dv/dt = k2 sgn(S)                                         (ST)

    v as in :class:`SuperTwistingSMC`; the stability argument of PD-SMC
    asks kd^-1 kp = gamma (eq. 36), with the twisting terms in place of
    k sat(S).

    Args:
        nv: Degrees of freedom; a whole number >= 1.
        kp: Proportional gain, shape (nv,) or scalar, in N m / rad; > 0.
        kd: Derivative gain, shape (nv,) or scalar, in N m s / rad; > 0.
        k1: Root gain, shape (nv,) or scalar, in N m per (rad / s)^(1/2); > 0.
        k2: Integral gain, shape (nv,) or scalar, in N m / s; > 0.
        gamma: Sliding-surface slope in 1 / s; kp / kd when None.

    Raises:
        TypeError: If ``nv`` is not a whole number.
        ConfigurationError: If a gain is out of range.

    Warns:
        GainConditionWarning: If ``kp / kd != gamma``.
    """

    GAINS = gains("kp", "kd", "gamma", "k1", "k2")

    def __init__(
        self,
        nv: int,
        kp: ArrayLike = PAPER_KP,
        kd: ArrayLike = PAPER_KD,
        k1: ArrayLike = 1.0,
        k2: ArrayLike = 1.0,
        gamma: ArrayLike | None = None,
    ) -> None:
        self.nv = nv = as_count("nv", nv)
        self.kp = as_gain("kp", kp, nv)
        self.kd = as_gain("kd", kd, nv)
        self.k1 = as_gain("k1", k1, nv)
        self.k2 = as_gain("k2", k2, nv)
        self.gamma = self.kp / self.kd if gamma is None else as_gain("gamma", gamma, nv)
        check_ratio_condition(self.kp, self.kd, self.gamma)
        self.v = np.zeros(nv)

    def compute(self, x: TrackingState) -> FloatArray:
        """PD super-twisting torque, shape (nv,), in N m."""
        return _torque(self, x, _pd(self, x))

    def velocity_gain(self, x: TrackingState) -> FloatArray:
        """diag(kd) (the root term has no slope to add)."""
        return np.diag(self.kd)

    @classmethod
    def batch(cls, controllers: Sequence[Controller]) -> LawBatch:
        """PD super-twisting for B runs at once (:class:`PDSuperTwistingBatch`)."""
        return PDSuperTwistingBatch(controllers)


class PDSuperTwistingBatch(_TwistingBatch):
    """B PD super-twisting laws; gains (B, nv), v in one (B, nv) array."""

    TWIN = "super_twisting"

    kp: FloatArray
    kd: FloatArray

    def compute(self, x: BatchState) -> FloatArray:
        """PD super-twisting torques, shape (B, nv), in N m."""
        return _torque(self, x, _pd(self, x))

    def twin_inputs(self) -> TwinInputs:
        """The twin's model-free reading."""
        return TwinInputs(flags={"pd": True})


class _Twisting(Protocol):
    """What the twisting terms read: one run's gains (nv,), or B runs' (B, nv)."""

    gamma: FloatArray
    k1: FloatArray
    k2: FloatArray
    v: FloatArray


class _Equivalent(_Twisting, Protocol):
    """What u_eq reads: the nominal model and its friction, or None."""

    nominal: NominalModel

    @property
    def friction(self) -> JointFriction | NominalFriction | None:
        """F_o (one run's or B runs'), or None when u_eq leaves it out."""


class _Linear(_Twisting, Protocol):
    """What the PD part reads."""

    kp: FloatArray
    kd: FloatArray


def _torque(
    law: _Twisting, x: TrackingState | BatchState, u0: FloatArray
) -> FloatArray:
    """u_0 + k1 |S|^(1/2) sgn(S) + v, one run (nv,) or a batch (B, nv)."""
    S = law.gamma * x.e + x.de  # eq. (13)
    return u0 + law.k1 * np.sqrt(np.abs(S)) * sgn(S) + law.v


def _twist(law: _Twisting, x: TrackingState | BatchState, dt: float) -> None:
    """One forward-Euler step of dv/dt = k2 sgn(S) in place: v += T k2 sgn(S)."""
    S = law.gamma * x.e + x.de  # eq. (13)
    law.v += dt * law.k2 * sgn(S)


def _equivalent_control(law: _Equivalent, x: TrackingState | BatchState) -> FloatArray:
    """u_eq of eq. (23): RNEA on the nominal model (batched for (B, nv) states)."""
    ddq = x.reference.ddq + law.gamma * x.de
    if x.q.ndim == 1:
        u_eq = law.nominal.inverse_dynamics(x.q, x.dq, ddq)
    else:
        u_eq = law.nominal.inverse_dynamics_batch(x.q, x.dq, ddq)
    if law.friction is None:
        return u_eq
    return u_eq + law.friction.torque(x.dq)  # eq. (23)


def _pd(law: _Linear, x: TrackingState | BatchState) -> FloatArray:
    """PD-SMC's linear part kp e + kd de (eq. 26)."""
    return law.kp * x.e + law.kd * x.de


def rate_bounds(basis: DesignBasis) -> tuple[FloatArray, FloatArray]:
    """Worst |d/dt| over the declared set of the mismatch and of rho, along q_d.

    Inverse dynamics is affine in each link's mass (centre of mass kept), in
    its rotational inertia and in the payload mass (the premise of
    :class:`DesignBasis`), so the mismatch is sum_p theta_p s_p(t) with
    |theta_p| <= the declared half-width, and its rate is at most
    sum_p |theta_p| |ds_p / dt|. A reference has no jerk, so ds_p / dt comes
    from central finite differences (one-sided at the ends) of s_p over the
    basis's reference samples; viscous friction's rate v ddq_d is exact
    (v's spread: ``friction`` times the model's, or the farthest end of its
    absolute bounds from the model's).
    Coulomb friction's jumps (where dq changes sign) and a declared
    disturbance (the set bounds its amplitude, not its rate) have no bounded
    rate and are not counted.

    Args:
        basis: The design basis (its nominal model, set and samples).

    Returns:
        The mismatch's rate bound (what SMC-type laws see) and rho's (what
        PD-type laws see), each shape (nv,), in N m / s.
    """
    nominal, u = basis.nominal, basis.uncertainty
    q_d, dq_d, ddq_d = basis.states
    times = basis.times

    def along(dynamics: RigidBodyDynamics) -> FloatArray:
        rows = zip(q_d, dq_d, ddq_d, strict=True)
        return np.array([dynamics.inverse_dynamics(*row) for row in rows])

    def rate(torque: FloatArray) -> FloatArray:
        return np.abs(np.gradient(torque, times, axis=0))

    base = along(RigidBodyDynamics(nominal))
    mismatch = np.zeros_like(base)
    for name in nominal.joint_names:
        # a doubled mass (com and rotational inertia kept), and a doubled
        # mass and inertia: their difference is the rotational part alone
        mass = along(RigidBodyDynamics(scale_links(nominal, mass={name: 2.0})))
        both = along(
            RigidBodyDynamics(
                scale_links(nominal, mass={name: 2.0}, inertia_scaling="with_mass")
            )
        )
        mismatch += u.mass * (rate(mass - base) + rate(both - mass))
    frame = u.payload_frame
    if frame is not None and u.payload_mass > 0.0:
        loaded = along(RigidBodyDynamics(add_payload(nominal, frame, 1.0)))
        mismatch += u.payload_mass * rate(loaded - base)
    if u.viscous is None:
        mismatch += u.friction * np.abs(nominal.viscous * ddq_d)
    else:
        # absolute bounds: the true coefficient's farthest end from the model's
        (lo, hi), _ = u.friction_bounds(nominal)
        spread = np.maximum(np.abs(lo - nominal.viscous), np.abs(hi - nominal.viscous))
        mismatch += spread * np.abs(ddq_d)
    required = rate(base) + nominal.viscous * np.abs(ddq_d) + mismatch
    return mismatch.max(axis=0), required.max(axis=0)


def levant_gain(k2: FloatArray, rate: FloatArray, inertia: FloatArray) -> FloatArray:
    """The smallest k1 of Levant's sufficient condition, in N m per (rad/s)^(1/2).

    Levant (1998), Automatica 34(3), condition of eq. (4): s' = -l |s|^(1/2)
    sgn(s) + z, z' = -a sgn(s) + r(t), |r| <= C converges in finite time if
    a > C and l^2 >= 4 C (a + C) / (a - C). Per joint, M S' = rho - tau
    gives l = k1 / M, a = k2 / M and C = L / M; at the design inertia M this
    is k2 > L and k1^2 >= 4 M L (k2 + L) / (k2 - L).

    Args:
        k2: Integral gain, shape (nv,), in N m / s; > ``rate``.
        rate: L, shape (nv,), in N m / s.
        inertia: M, shape (nv,), in kg m^2 (kg).
    """
    return np.sqrt(4.0 * inertia * rate * (k2 + rate) / (k2 - rate))


def _twisting_gains(
    basis: DesignBasis, bound: FloatArray, rate: FloatArray, room: FloatArray
) -> tuple[FloatArray, FloatArray, tuple[str, ...], tuple[str, ...]]:
    """k1, k2, the binding constraint per joint and the report's notes.

    k2 = margin L + w k_r (Levant's a > C with the margin, and v takes up the
    whole robust gain k_r = margin times ``bound`` within about 1 / w); k1
    takes the chattering budget (:data:`CHATTER_SHARE`) of the sampled loop,
    T k1^2 / M_eff = CHATTER_SHARE k_r, and never less than Levant's bound.
    """
    k_r = robust_gain(bound)
    k2 = robust_gain(rate) + basis.bandwidth * k_r
    need = levant_gain(k2, rate, basis.inertia)
    budget = np.sqrt(
        CHATTER_SHARE * k_r * basis.inertia_effective / basis.control_period
    )
    k1 = np.maximum(need, budget)
    binding = tuple(
        "zoh" if r <= 0.0 else "levant" if n > b else "chatter"
        for r, n, b in zip(room, need, budget, strict=True)
    )
    swing = _swing(basis, k1)
    notes = [
        f"rate bound L (N m/s): {np.array2string(rate, precision=3)}; "
        f"Levant's k2 > L and k1 >= {np.array2string(need, precision=3)}",
        "held at T, the root term chatters with a torque swing T k1^2 / M_eff of "
        f"{np.array2string(swing, precision=3)} N m per period "
        f"(budget {CHATTER_SHARE:g} x {BOUND_MARGIN:g} x bound)",
    ]
    coulomb = basis.nominal.coulomb
    if np.any(coulomb > 0.0):
        notes.append(
            "Coulomb friction jumps where dq changes sign "
            f"(h = {np.array2string(coulomb, precision=3)} N m): a perturbation "
            "without a bounded rate, outside the super-twisting theory; L "
            "counts friction's smooth part only"
        )
    return k1, k2, binding, tuple(notes)


def design(basis: DesignBasis) -> DesignedLaw:
    """Super-twisting SMC from the mismatch, its rate and the control rate.

    gamma = w as for SMC; k1, k2 from the mismatch and its rate along the
    reference (:func:`rate_bounds`, :func:`levant_gain`,
    :data:`CHATTER_SHARE`). Joints where u_eq's own feedback gamma M_o leaves
    no zero-order-hold room are bound by the rate.
    """
    gamma = np.full(basis.nv, basis.bandwidth)
    room = basis.gain_budget(full_mode=basis.bandwidth * basis.full_coupling)
    rate, _ = rate_bounds(basis)
    k1, k2, binding, notes = _twisting_gains(basis, basis.mismatch, rate, room)
    return DesignedLaw(
        {"gamma": gamma, "k1": k1, "k2": k2},
        binding,
        np.where(room > 0.0, gamma, 0.0),
        notes,
    )


def design_pd(basis: DesignBasis) -> DesignedLaw:
    """PD super-twisting: PD-SMC's PD part, k1, k2 from |rho| and its rate."""
    pd = pd_part(basis, LINEAR_SHARE)
    designed = _pd_design(basis, pd.kp, pd.kd, pd.gamma, pd.reached)
    # a PD part capped by the rate binds before the twisting gains do
    binding = tuple(
        "zoh" if p == "zoh" else b
        for p, b in zip(pd.binding, designed.binding, strict=True)
    )
    return dataclasses.replace(designed, binding=binding)


def _pd_design(
    basis: DesignBasis,
    kp: FloatArray,
    kd: FloatArray,
    gamma: FloatArray,
    reached: FloatArray,
) -> DesignedLaw:
    """The twisting gains on a given PD part."""
    room = basis.gain_budget() - kd
    _, rate = rate_bounds(basis)
    k1, k2, binding, notes = _twisting_gains(basis, basis.required_torque, rate, room)
    return DesignedLaw(
        {"kp": kp, "kd": kd, "k1": k1, "k2": k2, "gamma": gamma},
        binding,
        np.where(room > 0.0, reached, 0.0),
        notes,
    )


def envelope(basis: DesignBasis, parameters: Parameters) -> FloatArray:
    """Near the reference u_0 + v carries the torque the reference needs.

    Plus the root term's swing over a held period, T k1^2 / M_eff (peak to
    peak, so an upper bound of its amplitude): |tau| <= |rho| + T k1^2 / M_eff.
    The same for both readings (u_eq + v and kp e + kd de + v both tend to
    the true inverse dynamics).
    """
    k1 = np.asarray(parameters["k1"], dtype=float)
    return basis.required_torque + _swing(basis, k1)


def _swing(basis: DesignBasis, k1: FloatArray) -> FloatArray:
    """T k1^2 / M_eff: the torque swing of the sampled root term, N m, (nv,).

    Held over T, S' = -(k1 / M) |S|^(1/2) sgn(S) alternates S between +-s
    with 2 s = T k1 s^(1/2) / M, s^(1/2) = T k1 / (2 M); the term then swings
    by 2 k1 s^(1/2) = T k1^2 / M, largest at the smallest inertia M_eff.
    """
    return basis.control_period * k1**2 / basis.inertia_effective


@functools.cache
def _paper_basis() -> DesignBasis:
    """The SCARA's basis at the paper's rate and declared +-15 %, built once."""
    return DesignBasis.build(
        load_scara(),
        paper_reference(),
        PAPER_DECLARED,
        PAPER_PERIOD,
        PAPER_GAMMA,
        PAPER_DURATION,
    )


def _paper_nv(nv: int) -> DesignBasis:
    """The paper's basis; the paper's arm has 4 joints, no other count."""
    basis = _paper_basis()
    if nv != basis.nv:
        raise ConfigurationError(
            f"nv must be {basis.nv} (the paper's SCARA) for super-twisting's "
            f"benchmark gains, got {nv}: the paper gives none, they are designed "
            "for its arm"
        )
    return basis


def paper(nv: int) -> Parameters:
    """No gains in the paper: designed for the SCARA's +-15 % at T = 1e-4 s.

    gamma = 5 (Section 6's surface, SMC's); k1, k2 by :func:`design` on the
    SCARA, the paper's reference, its declared +-15 % and rate.

    Raises:
        ConfigurationError: If ``nv`` is not the SCARA's 4.
    """
    return dict(design(_paper_nv(nv)).parameters)


def paper_pd(nv: int) -> Parameters:
    """Section 6's PD part; k1, k2 designed for the SCARA's +-15 % at 1e-4 s.

    Raises:
        ConfigurationError: If ``nv`` is not the SCARA's 4.
    """
    basis = _paper_nv(nv)
    kd, gamma = np.full(nv, PAPER_KD), np.full(nv, PAPER_GAMMA)
    designed = _pd_design(basis, np.full(nv, PAPER_KP), kd, gamma, gamma)
    return dict(designed.parameters)


#: What the benchmark says of the gains it runs the two readings with.
PAPER_NOTE = (
    "the paper gives no gains for super-twisting: k1, k2 designed for the "
    "SCARA's declared +-15 % at T = 1e-4 s (gamma, kp, kd of Section 6)"
)

register(
    "super_twisting",
    SuperTwistingSMC,
    label="ST-SMC",
    model_based=True,
    design=design,
    paper=paper,
    envelope=envelope,
    paper_note=PAPER_NOTE,
)
register(
    "pd_super_twisting",
    PDSuperTwisting,
    label="PD-ST-SMC",
    model_based=False,
    design=design_pd,
    paper=paper_pd,
    envelope=envelope,
    paper_note=PAPER_NOTE,
)
