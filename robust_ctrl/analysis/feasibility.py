"""A centre pose where a refused reference fits: found, then checked.

When a design refuses a sinusoidal reference (its worst torque over the
declared set exceeds an effort limit, or it leaves a position limit), the
usual advice (slow it, shrink it, lighten the payload) often does not help:
on a 6-DOF arm the torque a pose needs is mostly gravity, and gravity is set
by where the arm holds itself. :func:`propose_center` searches for a centre
at which the same shape (amplitude, frequency, phase, waveforms) fits:

1. candidates: the model's named poses, the neutral and mid-range poses, and
   :data:`CANDIDATES` configurations drawn uniformly (seeded) inside the
   position limits shrunk by the amplitude, so that the motion stays inside
   them;
2. a cheap screen: the gravity torque of the heaviest member of the set at
   the candidate, plus its friction at the reference's peak speed, over each
   joint's effort limit; candidates whose worst ratio is below 1 come first,
   nearest to the refused centre first (a proposal near the user's pose is
   the useful one), then the others by ratio;
3. the check: for up to :data:`CHECKED` of them, the design's own
   feasibility check (:meth:`DesignReport.infeasibility_error` on a
   :class:`DesignBasis` rebuilt for the moved reference: the same set, rate,
   samples), the first that passes being the proposal.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robust_ctrl._validation import FloatArray
from robust_ctrl.analysis.report import DesignReport
from robust_ctrl.design.basis import DesignBasis
from robust_ctrl.errors import InfeasibleReferenceError
from robust_ctrl.model.uncertainty import add_payload, scale_links
from robust_ctrl.reference.base import Reference
from robust_ctrl.reference.joint_space import Sinusoid
from robust_ctrl.reference.poses import named_poses

#: Random centres drawn inside the limits.
CANDIDATES = 512
#: Candidates given the full feasibility check, at most.
CHECKED = 12
#: Seed of the candidates: a refusal proposes the same pose every time.
SEED = 0


def moved(reference: Sinusoid, center: FloatArray) -> Sinusoid:
    """``reference`` with its offset replaced by ``center`` (nq,), shape kept."""
    return Sinusoid(
        center,
        reference.amplitude,
        reference.frequency,
        reference.phase,
        reference.model,
        waveform=reference.waveform,
    )


def _candidates(
    model: pin.Model, reference: Sinusoid, rng: np.random.Generator
) -> list[FloatArray]:
    """Named, neutral and mid-range poses, then random ones inside the limits."""
    asked = reference.origin
    middle = pin.neutral(model)
    draws = np.repeat(asked[None, :], CANDIDATES, axis=0)
    for j in range(1, model.njoints):
        joint = model.joints[j]
        iq, iv = joint.idx_q, joint.idx_v
        if joint.nq == joint.nv == 1:
            lo = model.lowerPositionLimit[iq] + reference.amplitude[iv]
            up = model.upperPositionLimit[iq] - reference.amplitude[iv]
            if not (np.isfinite(lo) and np.isfinite(up)):
                lo, up = asked[iq] - np.pi, asked[iq] + np.pi
            elif up <= lo:
                lo = up = 0.5 * (lo + up)
            middle[iq] = 0.5 * (lo + up)
            draws[:, iq] = rng.uniform(lo, up, CANDIDATES)
        elif joint.nq == 2 and joint.nv == 1:
            # a continuous joint stores (cos, sin) of its angle
            angle = rng.uniform(-np.pi, np.pi, CANDIDATES)
            draws[:, iq], draws[:, iq + 1] = np.cos(angle), np.sin(angle)
    named = list(named_poses(model).values())
    return [*named, pin.neutral(model), middle, *draws]


def _gravity_ratio(
    basis: DesignBasis, reference: Sinusoid, centers: list[FloatArray]
) -> FloatArray:
    """Worst (gravity + friction) / effort limit per candidate, shape (n,)."""
    u = basis.uncertainty
    nominal = basis.nominal
    heavy = scale_links(
        nominal,
        mass=np.full(len(nominal.joint_names), 1.0 + u.mass),
        inertia_scaling="with_mass",
    )
    if u.payload_frame is not None and u.payload_mass > 0.0:
        heavy = add_payload(heavy, u.payload_frame, u.payload_mass)
    data = heavy.model.createData()
    speed = np.abs(reference.amplitude * reference.frequency)
    # the upper ends of the true coefficients: (1 + friction) times the
    # model's, or the absolute bounds' upper ends (the model's may be 0)
    (_, viscous), _ = u.friction_bounds(nominal)
    # a joint that sticks must break free: the static level Fs >= h
    _, static = u.static_bounds(nominal)
    friction = viscous * speed + static
    limit = np.asarray(nominal.effort_limit, dtype=float)
    limit = np.where(limit > 0.0, limit, np.inf)
    return np.array(
        [
            np.max(
                (np.abs(pin.computeGeneralizedGravity(heavy.model, data, q)) + friction)
                / limit
            )
            for q in centers
        ]
    )


def propose_center(
    basis: DesignBasis, reference: Reference, torque: bool = True
) -> FloatArray | None:
    """A centre (nq,) at which ``reference``'s shape passes the design's check.

    Args:
        basis: The basis of the design that refused ``reference`` (its set,
            rate, bandwidth and samples are kept).
        reference: The refused reference; only a :class:`Sinusoid` is moved.
        torque: Check effort limits too (as the refusal did), not only the
            position and velocity limits.

    Returns:
        The proposed centre, or None when ``reference`` is not a sinusoid or
        no candidate passes (the velocity limits do not depend on the centre,
        so a reference too fast for them has none).
    """
    if not isinstance(reference, Sinusoid):
        return None
    model = basis.nominal.model
    centers = _candidates(model, reference, np.random.default_rng(SEED))
    ratio = _gravity_ratio(basis, reference, centers)
    distance = np.array(
        [np.linalg.norm(pin.difference(model, reference.origin, q)) for q in centers]
    )
    fits = np.flatnonzero(ratio < 1.0)
    order = [
        *fits[np.argsort(distance[fits], kind="stable")],
        *np.flatnonzero(ratio >= 1.0)[np.argsort(ratio[ratio >= 1.0], kind="stable")],
    ]
    for index in order[:CHECKED]:
        center = centers[int(index)]
        candidate = basis.rebuilt(moved(reference, center), basis.uncertainty)
        check = DesignReport("feasibility check", candidate, {}, basis.physics_step())
        if check.infeasibility_error(torque=torque) is None:
            return center
    return None


def with_proposal(
    error: InfeasibleReferenceError,
    basis: DesignBasis,
    reference: Reference,
    torque: bool = True,
) -> InfeasibleReferenceError:
    """``error`` with a centre that fits in its message and ``proposed_center``.

    Args:
        error: The refusal (:meth:`DesignReport.infeasibility_error`).
        basis: The refusing design's basis.
        reference: The refused reference.
        torque: Whether the refusal checked effort limits.

    Returns:
        A new error of the same content, the proposal (or why there is none)
        appended to its message; ``error`` itself when ``reference`` is not a
        sinusoid.
    """
    if not isinstance(reference, Sinusoid):
        return error
    center = propose_center(basis, reference, torque)
    if center is None:
        tail = (
            "; no centre pose the toolkit tried fits this reference's amplitude "
            "and frequency (named, neutral, mid-range and "
            f"{CANDIDATES} random poses screened, {CHECKED} checked)"
        )
    else:
        # 12 digits: pasted back, the centre is the one checked (and normalized)
        shown = " ".join(f"{v:.12g}" for v in center)
        tail = (
            f"; this reference's shape fits centred at center=[{shown}] "
            "(on the command line --reference 'center=[...]', quoted), found "
            "by a search over poses and checked by the same feasibility check"
        )
    proposed = InfeasibleReferenceError(
        str(error) + tail,
        error.joints,
        error.required,
        error.limits,
        error.kinds,
        error.times,
    )
    proposed.proposed_center = center
    return proposed
