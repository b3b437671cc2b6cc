"""The automatic physics step: Dormand-Prince 5(4) within each control period.

With ``RunOptions(physics_step="auto")`` every run integrates each control
period [t_k, t_k + T] under its held torques in as many substeps as its own
state needs, chosen by the embedded Dormand-Prince 5(4) pair (Dormand and
Prince 1980; Hairer, Norsett and Wanner, *Solving ODEs I*, Sec. II.5, Table
5.2): seven stages, the last one the first of the next substep (FSAL), the
fifth-order solution propagated and the difference to the fourth-order one
taken as the local error. For the plant x = (q, dq), dx/dt = (dq, ddq(q, dq)),
so a stage's configuration is q moved along h sum(a_ij dq_j) (``pin.integrate``
on non-Euclidean joints, like the fixed RK4) and its velocity dq + h sum(a_ij
ddq_j).

Error per control period. A substep of length h is accepted when its error
estimate, max over joints of |e_q| / q_tol and |e_dq| / dq_tol, is at most
h / T: the errors of the substeps of one period then add up to at most the
tolerance (error per unit step). The next trial is h (h / T / err)^(1/4)
times a safety factor, between 1/5 and 5 times h (never growing right after
a rejection), and it is carried from period to period: the run's own state
decides, not its batch.

Landing. A substep that would pass the control instant is shortened to end on
it (never stepped over); at most ``max_substeps`` substeps are taken per
period: once the error control asks for a step below remaining time /
substeps left, that step is taken regardless and the period counts as a
hit of the limit.

Coulomb friction is held over each substep (sgn(dq) of its start; the
smooth tanh model likewise), so the right-hand side is smooth inside a
substep and the error estimate sees the held model. A joint whose velocity
changes sign inside a substep (sgn model; or a joint held at rest, sgn(0) = 0,
that moves off) has its held sign wrong from the crossing on. The substep is
taken only if the crossing lies in its last T / :data:`CROSSING_DIVISIONS`
(the floor, 1e-5 s at 1 kHz); else it is retried ending half a floor past
the crossing estimated on the velocity's straight line between the
substep's ends (but never shorter than the floor), which the shorter
substep estimates again. The crossing is so located to within the floor,
and the new sign is held from the next substep on. The substep after a
crossing is tried at the floor: a joint held at rest by friction, whose held
sign flips every substep, then chatters as under a fixed step of the floor's
length, at most T / floor substeps per period and no retries, never refined
without end nor up to ``max_substeps``.

A motor (:mod:`robust_ctrl.engine.motor_step`) splits the period into
pieces where a delayed command takes over: a substep lands on each piece's
end as on the control instant (each piece takes at least one substep, so
``max_substeps`` binds per period plus one per further piece). Its lag is
solved exactly: each stage takes the applied torque at its own time, and
the lag's state carries no error of its own.

:class:`AutoStep` is the reference arithmetic, numpy around ``pin.aba``; the
compiled ``Stepper`` repeats it operation for operation.
"""

from __future__ import annotations

import math

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.engine.fixed_step import PlantStep
from robust_ctrl.engine.log import SubstepCounts
from robust_ctrl.engine.motor_step import MotorState, MotorTiming
from robust_ctrl.model.plant import Plant

# Dormand-Prince 5(4) (Hairer, Norsett, Wanner, Table 5.2): nodes c, stage
# weights a_ij, fifth-order weights b (= a_7j, FSAL) and error weights
# e = b - b* (e_2 = b_2 = 0).
C2, C3, C4, C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
A21 = 1.0 / 5.0
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = (
    19372.0 / 6561.0,
    -25360.0 / 2187.0,
    64448.0 / 6561.0,
    -212.0 / 729.0,
)
A61, A62, A63, A64, A65 = (
    9017.0 / 3168.0,
    -355.0 / 33.0,
    46732.0 / 5247.0,
    49.0 / 176.0,
    -5103.0 / 18656.0,
)
B1, B3, B4, B5, B6 = (
    35.0 / 384.0,
    500.0 / 1113.0,
    125.0 / 192.0,
    -2187.0 / 6784.0,
    11.0 / 84.0,
)
E1, E3, E4, E5, E6, E7 = (
    71.0 / 57600.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
)

#: Safety factor on the step the error model proposes.
SAFETY = 0.9
#: Least and most a step may change from one substep to the next.
SHRINK, GROW = 0.2, 5.0
#: A velocity sign change is located to within T / this (1e-5 s at 1 kHz:
#: the resolution of a fixed step of that length), or T / max_substeps if
#: that is longer.
CROSSING_DIVISIONS = 100
#: A substep this close to the remaining time (relative) ends on the instant.
LAND = 1.0 - 1e-6


class AutoStep:
    """One run's automatic step on its plant (numpy around ``pin.aba``).

    Args:
        plant: The run's true robot.
        period: Control period T, in s.
        q_tol: Absolute error per period on q, in rad (m); > 0.
        dq_tol: Absolute error per period on dq, in rad / s (m / s); > 0.
        max_substeps: Most substeps per period, >= 1.
    """

    def __init__(
        self,
        plant: Plant,
        period: float,
        q_tol: float,
        dq_tol: float,
        max_substeps: int,
    ) -> None:
        self.stage = PlantStep(plant, period, "rk4", "per_step", single=True)
        self.period = period
        self.q_tol, self.dq_tol = q_tol, dq_tol
        self.max_substeps = max_substeps
        #: Shortest substep a velocity sign change is refined to, in s.
        self.floor = period / min(max_substeps, CROSSING_DIVISIONS)
        friction = plant.friction
        self.coulomb = friction.coulomb
        self.direction = friction.coulomb_direction
        self.locates = friction.coulomb_model == "sign" and bool(
            np.any(friction.coulomb != 0.0)
        )
        #: The next trial step, in s: carried from period to period.
        self.h = period
        motor = plant.motor
        #: The run's motor state, None for an ideal motor; the mean torque
        #: it applied over the last period, (nv,).
        self.motor = (
            None
            if motor is None or motor.is_ideal
            else MotorState(MotorTiming(motor, period), (plant.nv,))
        )
        self.motor_mean = np.zeros(plant.nv)
        #: (periods, min, max, total, limit hits, rejected) so far.
        self.totals = [0, 0, 0, 0, 0, 0]

    def advance(
        self, t: float, q: FloatArray, v: FloatArray, tau: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """(q, dq) one control period after t under the held torques ``tau``.

        Args:
            t: Start of the period, in s.
            q: Configuration, shape (nq,).
            v: Velocity, shape (nv,).
            tau: Torques held over the period, shape (nv,), in N m: the
                command, which the plant's motor (if any) delays, rounds and
                lags; its mean applied torque is then :attr:`motor_mean`.

        Returns:
            Configuration (nq,) and velocity (nv,) at t + T.
        """
        stage = self.stage
        T = self.period
        done = 0.0
        taken = rejected = 0
        hit = False
        held = self.direction(v)
        motor = self.motor
        ends: tuple[float, ...] = (T,)
        later, inputs = 0, [tau]
        if motor is not None:
            inputs = motor.take(tau)
            motor.enter(inputs[0])
            ends = tuple(float(end) for end in motor.timing.ends)
            later = len(ends) - 1
            lagsum = np.zeros(tau.shape)
            tau = motor.applied
        torque = t6 = tau - self.coulomb * held
        a1 = stage.acceleration(t, q, v, torque)
        h = self.h
        piece = 0
        while True:
            remaining = ends[piece] - done
            # every piece after this one needs a substep of its own
            least = (T - done) / max(1, self.max_substeps - taken - later + piece)
            forced = h < least
            if forced:
                h = least
            wanted = h
            # a step within 1e-6 of the instant lands on it, rather than
            # leaving a sliver of a substep after it
            last = h >= LAND * remaining
            if last:
                h = remaining
            s = t + done
            t2 = t3 = t4 = t5 = t6 = torque
            if motor is not None:
                u, gap, factors = inputs[piece], motor.applied - inputs[piece], None
                if motor.timing.lagged.size:
                    factors = motor.timing.stage_factors(h, (C2, C3, C4, C5, 1.0))
                    held_term = self.coulomb * held
                    t2, t3, t4, t5, t6 = (
                        u + gap * factors[n] - held_term for n in range(5)
                    )
            Q, V, A = stage.integrate, stage.acceleration, a1
            v2 = v + h * (A21 * A)
            a2 = V(s + C2 * h, Q(q, h * (A21 * v)), v2, t2)
            v3 = v + h * (A31 * A + A32 * a2)
            a3 = V(s + C3 * h, Q(q, h * (A31 * v + A32 * v2)), v3, t3)
            v4 = v + h * (A41 * A + A42 * a2 + A43 * a3)
            a4 = V(s + C4 * h, Q(q, h * (A41 * v + A42 * v2 + A43 * v3)), v4, t4)
            v5 = v + h * (A51 * A + A52 * a2 + A53 * a3 + A54 * a4)
            q5 = Q(q, h * (A51 * v + A52 * v2 + A53 * v3 + A54 * v4))
            a5 = V(s + C5 * h, q5, v5, t5)
            v6 = v + h * (A61 * A + A62 * a2 + A63 * a3 + A64 * a4 + A65 * a5)
            q6 = Q(q, h * (A61 * v + A62 * v2 + A63 * v3 + A64 * v4 + A65 * v5))
            a6 = V(s + h, q6, v6, t6)
            v_new = v + h * (B1 * A + B3 * a3 + B4 * a4 + B5 * a5 + B6 * a6)
            q_new = Q(q, h * (B1 * v + B3 * v3 + B4 * v4 + B5 * v5 + B6 * v6))
            a7 = V(s + h, q_new, v_new, t6)
            e_q = h * (E1 * v + E3 * v3 + E4 * v4 + E5 * v5 + E6 * v6 + E7 * v_new)
            e_v = h * (E1 * A + E3 * a3 + E4 * a4 + E5 * a5 + E6 * a6 + E7 * a7)
            ratio = error_ratio(e_q, e_v, self.q_tol, self.dq_tol, T, h)
            factor = step_factor(ratio)
            if not forced and ratio > 1.0:
                rejected += 1
                h = h * min(1.0, factor)
                continue
            if self.locates and not forced and h > self.floor:
                crossing = crossing_time(v, v_new, held, self.coulomb, h)
                if crossing < h - self.floor:
                    rejected += 1
                    aim = crossing + 0.5 * self.floor
                    h = max(self.floor, min(h * min(1.0, factor), aim))
                    continue
            taken += 1
            hit = hit or forced
            proposal = min(T, h * factor)
            if self.locates and changed_sign(v_new, held, self.coulomb).any():
                # a sign taken at the floor: a joint held by friction flips
                # back within the next one, which then needs no retry
                proposal = min(proposal, self.floor)
            q, v = q_new, v_new
            if motor is not None:
                if factors is not None:
                    lagsum = lagsum + gap * factors[5]
                    motor.applied = u + gap * factors[4]
            if last and piece == later:
                # a shortened last substep says little about the next period's
                self.h = max(wanted, proposal) if wanted > h else proposal
                break
            if last:
                done = ends[piece]
                piece += 1
                assert motor is not None
                motor.enter(inputs[piece])
                h = max(wanted, proposal) if wanted > h else proposal
            else:
                done = done + h
                h = proposal
            held = self.direction(v)
            if motor is not None:
                tau = motor.applied
            new_torque = tau - self.coulomb * held
            if np.array_equal(new_torque, t6):
                a1 = a7  # FSAL: the last stage is the next substep's first
            else:
                torque = new_torque
                a1 = stage.acceleration(t + done, q, v, torque)
        totals = self.totals
        totals[1] = taken if totals[0] == 0 else min(totals[1], taken)
        totals[2] = max(totals[2], taken)
        totals[0] += 1
        totals[3] += taken
        totals[4] += hit
        totals[5] += rejected
        if motor is not None:
            self.motor_mean = motor.piece_mean(inputs) + lagsum / T
        return q, v

    def counts(self) -> SubstepCounts | None:
        """The substeps taken so far, or None before the first period."""
        return SubstepCounts.from_totals(self.totals)


def error_ratio(
    e_q: FloatArray,
    e_v: FloatArray,
    q_tol: float,
    dq_tol: float,
    period: float,
    h: float,
) -> float:
    """A substep's error estimate over its share h / T of the tolerance.

    Args:
        e_q: Error estimate of q (tangent), shape (nv,), in rad (m).
        e_v: Error estimate of dq, shape (nv,), in rad / s (m / s).
        q_tol: Tolerance per period on q.
        dq_tol: Tolerance per period on dq.
        period: Control period T, in s.
        h: The substep, in s.

    Returns:
        max(|e_q| / q_tol, |e_v| / dq_tol) T / h: accepted when <= 1; NaN
        when an estimate is not finite (a diverging state, which the loop's
        divergence check stops, is then not refined).
    """
    worst_q = float(np.max(np.abs(e_q))) / q_tol
    worst_v = float(np.max(np.abs(e_v))) / dq_tol
    if not (math.isfinite(worst_q) and math.isfinite(worst_v)):
        return math.nan
    worst = worst_q if worst_q >= worst_v else worst_v
    return worst * period / h


def step_factor(ratio: float) -> float:
    """How much the next substep is longer than this one: SAFETY ratio^(-1/4).

    The error of a fifth-order step grows as h^5, its share of the tolerance
    as h, so the ratio as h^4; the factor is clipped to [SHRINK, GROW], and
    is 1 for a NaN ratio.
    """
    if math.isnan(ratio):
        return 1.0
    if ratio <= 0.0:
        return GROW
    factor = SAFETY * ratio**-0.25
    return GROW if factor > GROW else (SHRINK if factor < SHRINK else factor)


def changed_sign(v1: FloatArray, held: FloatArray, coulomb: FloatArray) -> FloatArray:
    """Joints with Coulomb friction whose sign at v1 is not the held one, (nv,)."""
    return (coulomb != 0.0) & ((held * v1 < 0.0) | ((held == 0.0) & (v1 != 0.0)))


def crossing_time(
    v0: FloatArray,
    v1: FloatArray,
    held: FloatArray,
    coulomb: FloatArray,
    h: float,
) -> float:
    """When the first velocity that changes sign in a substep reaches 0.

    Only joints with Coulomb friction count; one held at 0 that moves off
    crosses at 0.

    Args:
        v0: Velocity at the substep's start, shape (nv,).
        v1: Velocity at its end, shape (nv,).
        held: The sign held over it, shape (nv,), entries -1, 0 or 1.
        coulomb: Coulomb torques, shape (nv,), in N m.
        h: The substep, in s.

    Returns:
        The time after the substep's start, in s, on the straight line
        between v0 and v1; infinity when no counted joint changes sign.
    """
    # a joint held at 0 (at rest at the substep's start) that moves off has
    # its sign wrong from the start: its crossing is at 0
    counted = changed_sign(v1, held, coulomb)
    if not counted.any():
        return math.inf
    first = math.inf
    for i in np.flatnonzero(counted):
        start, end = held[i] * v0[i], held[i] * v1[i]
        at = 0.0 if held[i] == 0.0 else h * (start / (start - end))
        first = at if at < first else first
    return float(first)
