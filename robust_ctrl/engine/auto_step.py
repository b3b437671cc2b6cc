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
hit of the limit (a trial ending on a located friction event keeps its
length, unless it is the last substep the period has left).

Friction. Under the smooth tanh model the Coulomb term, h tanh(dq / eps)
(times the Stribeck magnitude h + (Fs - h) exp(-(dq / vs)^2) over h when a
joint declares one), is held over each substep at its start's velocity: the
right-hand side is smooth inside a substep and the error estimate sees the
held model; nothing sticks. Under the sign model with friction, velocity
reversals, sticking and breaking free are events located to the tolerance,
each substep ending exactly on one and the next starting in the new
friction state (:mod:`robust_ctrl.engine.friction_events`): a joint at rest
is held exactly (dq = 0, ddq = 0) while the torque it needs stays within
its static band Fs (h without stiction), several stuck joints solved
together. Without any friction the substeps are those of the same arm
frictionless, at the same cost.

A motor (:mod:`robust_ctrl.engine.motor_step`) splits the period into
pieces where a delayed command takes over: a substep lands on each piece's
end as on the control instant (each piece takes at least one substep, so
``max_substeps`` binds per period plus one per further piece). Its lag is
solved exactly: each stage takes the applied torque at its own time, and
the lag's state carries no error of its own. With friction events the same
holds: each trial's stages take the lag's torque at their times, an
event's needed torque on the dense output is taken under the applied
torque at its instant (the dense output interpolates the state under the
varying torque to the step's order), and a piece's end, where a delayed
command changes the applied torque at once, is a known event instant: the
friction state is settled again there (a stuck joint pushed past its band
breaks free on it).

:class:`AutoStep` is the reference arithmetic, numpy around ``pin.aba``; the
compiled ``Stepper`` repeats it operation for operation.
"""

from __future__ import annotations

import math

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.engine.fixed_step import PlantStep
from robust_ctrl.engine.friction_events import (
    BREAKAWAY,
    EVENT_SHARE,
    REVERSAL,
    StickSlip,
    dense_coefficients,
    dense_entry,
    dense_offset,
    illinois,
)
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
        friction = plant.friction
        self.coulomb = friction.coulomb
        self.direction = friction.coulomb_direction
        assert friction.static is not None
        #: Reversals and sticking are events (the sign model with friction).
        self.slip = (
            StickSlip(plant, self.stage)
            if friction.coulomb_model == "sign" and bool(np.any(friction.static > 0.0))
            else None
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
        if self.slip is not None:
            return self.event_period(t, q, v, tau)
        stage = self.stage
        T = self.period
        done = 0.0
        taken = rejected = 0
        hit = False
        motor = self.motor
        ends, inputs = self.pieces(tau)
        later = len(ends) - 1
        lagsum: FloatArray = np.zeros(tau.shape)
        if motor is not None:
            tau = motor.applied
        torque = stage.held_torque(tau, v)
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
            torques = (torque,) * 6
            lag = self.lag(inputs[piece], h)
            if lag is not None:
                t2, t3, t4, t5, t6 = (stage.held_torque(x, v) for x in lag[0])
                torques = (t2, t3, t4, t5, t6, t6)
            q_new, v_new, e_q, e_v, stages = dormand_prince(
                stage.acceleration, stage.integrate, s, q, v, a1, h, torques
            )
            ratio = error_ratio(e_q, e_v, self.q_tol, self.dq_tol, T, h)
            factor = step_factor(ratio)
            if not forced and ratio > 1.0:
                rejected += 1
                h = h * min(1.0, factor)
                continue
            taken += 1
            hit = hit or forced
            proposal = min(T, h * factor)
            q, v = q_new, v_new
            if lag is not None:
                lagsum = self.lag_taken(lag, lagsum)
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
            if motor is not None:
                tau = motor.applied
            new_torque = stage.held_torque(tau, v)
            if np.array_equal(new_torque, torques[-1]):
                a1 = stages[1][-1]  # FSAL: the last stage is the next substep's first
            else:
                torque = new_torque
                a1 = stage.acceleration(t + done, q, v, torque)
        self.count(taken, hit, rejected)
        self.motor_done(inputs, lagsum)
        return q, v

    def pieces(self, tau: FloatArray) -> tuple[tuple[float, ...], list[FloatArray]]:
        """The period's piece ends (s) and each piece's motor input u (nv,).

        Without a motor one piece, the period, under ``tau``; with one, the
        command is queued (:meth:`MotorState.take`) and the first piece
        entered.
        """
        motor = self.motor
        if motor is None:
            return (self.period,), [tau]
        inputs = motor.take(tau)
        motor.enter(inputs[0])
        return tuple(float(end) for end in motor.timing.ends), inputs

    def lag(
        self, u: FloatArray, h: float
    ) -> tuple[list[FloatArray], FloatArray, FloatArray] | None:
        """A trial's applied torques under a lag; None without one.

        Args:
            u: The piece's motor input, shape (nv,).
            h: The trial substep, in s.

        Returns:
            (tau_a at the stage nodes c2, c3, c4, c5 and at the end, each
            (nv,); the gap tau_a - u at the start; the factors of
            :meth:`MotorTiming.stage_factors`).
        """
        motor = self.motor
        if motor is None or not motor.timing.lagged.size:
            return None
        factors = motor.timing.stage_factors(h, (C2, C3, C4, C5, 1.0))
        gap = motor.applied - u
        return [u + gap * factors[n] for n in range(5)], gap, factors

    def lag_taken(self, lag, lagsum: FloatArray) -> FloatArray:
        """An accepted trial's lag: tau_a moves to its end; the lag's integral."""
        assert self.motor is not None
        applied, gap, factors = lag
        self.motor.applied = applied[4]
        return lagsum + gap * factors[5]

    def motor_done(self, inputs: list[FloatArray], lagsum: FloatArray) -> None:
        """The period's mean applied torque into :attr:`motor_mean`."""
        if self.motor is not None:
            self.motor_mean = self.motor.piece_mean(inputs) + lagsum / self.period

    def event_period(
        self, t: float, q: FloatArray, v: FloatArray, tau: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """:meth:`advance` under the sign model with friction: friction events.

        Each substep holds one friction state (signs, stuck joints); an
        event found at a substep's end is located on its dense output and
        the substep taken again to end on it (one more rejection); see
        :mod:`robust_ctrl.engine.friction_events`. Under a motor the
        trials' stages take the lag's applied torque, and a piece's end
        (where a delayed command takes over) settles the friction state
        again when the applied torque jumps there.
        """
        slip = self.slip
        assert slip is not None
        stage = self.stage
        static = slip.static
        nv = slip.nv
        T = self.period
        done = 0.0
        taken = rejected = 0
        hit = False
        motor = self.motor
        ends_of, inputs = self.pieces(tau)
        later = len(ends_of) - 1
        lagsum: FloatArray = np.zeros(tau.shape)
        if motor is not None:
            tau = motor.applied
        at_rest = [j for j in range(nv) if slip.rubs[j] and v[j] == 0.0]
        held, stuck, torque, a1, need1 = slip.settle(
            t, q, v, tau, self.direction(v), at_rest, []
        )
        h = self.h
        pinned: tuple[int, int] | None = None  # (joint, kind) a trial ends on
        found = 0.0  # the substep that found it, in s
        piece = 0
        while True:
            remaining = ends_of[piece] - done
            # every piece after this one needs a substep of its own
            left = self.max_substeps - taken - later + piece
            least = (T - done) / max(1, left)
            # a trial ending on a located event keeps its length, unless it
            # is the last substep the period has left
            forced = h < least and (pinned is None or left <= 1)
            if forced:
                h = least
            wanted = h
            last = h >= LAND * remaining
            if last:
                h = remaining
            s = t + done
            ends: list[float] = []

            def acceleration(time, Q, V, torque, held=held, stuck=stuck, ends=ends):
                a, needed = slip.acceleration(time, Q, V, torque, held, stuck)
                ends[:] = needed  # the last call is the last stage's
                return a

            torques = (torque,) * 6
            lag = self.lag(inputs[piece], h)
            if lag is not None:
                held_term = self.coulomb * held
                t2, t3, t4, t5, t6 = (x - held_term for x in lag[0])
                torques = (t2, t3, t4, t5, t6, t6)
            q_new, v_new, e_q, e_v, stages = dormand_prince(
                acceleration, stage.integrate, s, q, v, a1, h, torques
            )
            need7 = list(ends)
            ratio = error_ratio(e_q, e_v, self.q_tol, self.dq_tol, T, h)
            factor = step_factor(ratio)
            if not forced and ratio > 1.0:
                rejected += 1
                h = h * min(1.0, factor)
                pinned = None
                continue
            if pinned is not None and pinned[1] == REVERSAL:
                j = pinned[0]
                rate = self.event_rate(v, v_new, stages[1][0], stages[1][-1])
                if abs(v_new[j]) * rate > EVENT_SHARE * abs(stages[1][-1][j]):
                    # the long substep's dense output missed: located again
                    # on this shorter one's (or at the next one's start)
                    pinned = None
            reversing = [
                j
                for j in range(nv)
                if slip.rubs[j] and held[j] != 0.0 and held[j] * v_new[j] <= 0.0
            ]
            breaking = [
                j for c, j in enumerate(stuck) if abs(need7[c]) > float(static[j])
            ]
            if pinned is None and not forced and (reversing or breaking):
                theta, joint, kind = self.first_event(
                    s,
                    q,
                    v,
                    q_new,
                    v_new,
                    stages,
                    h,
                    self.torque_at(torque, held, inputs[piece], lag, h),
                    held,
                    stuck,
                    (reversing, breaking, need1),
                )
                pinned = (joint, kind)
                if theta < 1.0:
                    rejected += 1
                    found = h
                    h = h * theta
                    continue
            taken += 1
            hit = hit or forced
            proposal = min(T, h * factor)
            q, v = q_new, v_new.copy()
            changed = bool(reversing or breaking) or pinned is not None
            released: list[int] = []
            if changed:
                if pinned is not None:
                    proposal = min(T, max(proposal, found - h))
                    joint, kind = pinned
                    if kind == REVERSAL and joint not in reversing:
                        reversing.append(joint)
                    if kind == BREAKAWAY and joint not in breaking:
                        breaking.append(joint)
                for j in breaking:
                    c = stuck.index(j)
                    held[j] = 1.0 if need7[c] > 0.0 else -1.0
                    released.append(j)
                stuck = [j for j in stuck if j not in released]
                for j in reversing:
                    if forced and pinned is None:
                        # taken whole: it slides on past the crossing
                        held[j] = float(np.sign(v[j]))
                        if held[j] != 0.0:
                            continue
                    v[j] = 0.0
                    held[j] = 0.0
                    stuck.append(j)
                stuck.sort()
            pinned = None
            if lag is not None:
                lagsum = self.lag_taken(lag, lagsum)
            if last and piece == later:
                self.h = max(wanted, proposal) if wanted > h else proposal
                break
            if last:
                done = ends_of[piece]
                piece += 1
                assert motor is not None
                motor.enter(inputs[piece])
                h = max(wanted, proposal) if wanted > h else proposal
            else:
                done = done + h
                h = proposal
            if motor is not None:
                tau = motor.applied
                # a delayed command taking over at a piece's end moves the
                # applied torque at once: the friction state is settled there
                changed = changed or not np.array_equal(
                    tau - self.coulomb * held, torques[-1]
                )
            if changed:
                held, stuck, torque, a1, need1 = slip.settle(
                    t + done, q, v, tau, held, stuck, released
                )
            else:
                a1 = stages[1][-1]  # FSAL
                need1 = need7
        self.count(taken, hit, rejected)
        self.motor_done(inputs, lagsum)
        return q, v

    def torque_at(self, torque, held, u, lag, h):
        """A trial's torque less the held Coulomb levels, as a function of theta.

        At s + theta h: ``torque`` (its start's) without a lag; under one,
        the lag's exact applied torque there, u + gap exp(-theta h / tau_m),
        less ``coulomb * held``.

        Args:
            torque: The trial's start torque less the held levels, (nv,).
            held: The sliding signs, (nv,).
            u: The piece's motor input, (nv,).
            lag: :meth:`lag` of the trial, or None.
            h: The trial substep, in s.
        """
        if lag is None:
            return lambda theta: torque
        gap, held_term = lag[1], self.coulomb * held
        assert self.motor is not None
        timing = self.motor.timing

        def at(theta: float) -> FloatArray:
            return u + gap * timing.stage_factors(h, (theta,))[0] - held_term

        return at

    def first_event(self, s, q, v, q_new, v_new, stages, h, torque, held, stuck, found):
        """(theta, joint, kind) of a substep's first event, theta in (0, 1].

        Args:
            s: The substep's start, in s.
            q: Configuration at its start, shape (nq,).
            v: Velocity at its start, shape (nv,).
            q_new: Configuration at its end, shape (nq,).
            v_new: Velocity at its end, shape (nv,).
            stages: (velocity stages, acceleration stages) of
                :func:`dormand_prince`.
            h: The substep, in s.
            torque: theta -> tau less the held Coulomb levels at s + theta h,
                shape (nv,), in N m (:meth:`torque_at`).
            held: The sliding signs, shape (nv,).
            stuck: The stuck joints, ascending.
            found: (reversing joints, breaking joints, the stuck joints'
                needed torques at its start).
        """
        slip = self.slip
        assert slip is not None
        reversing, breaking, need1 = found
        (v1, v3, v4, v5, v6, v7), (a1, a3, a4, a5, a6, a7) = stages
        span = h * self.event_rate(v, v_new, a1, a7) / EVENT_SHARE
        dense_v = dense_coefficients(v, v_new, a1, a3, a4, a5, a6, a7, h)
        best, joint, kind = math.inf, -1, REVERSAL
        for j in reversing:
            g0, g1 = float(held[j] * v[j]), float(held[j] * v_new[j])
            if g0 <= 0.0:
                theta = 1.0  # released from rest this substep: taken whole
            else:

                def reversal(theta, j=j):
                    return float(held[j] * (v[j] + dense_entry(dense_v, j, theta)))

                theta = illinois(reversal, g0, g1, span)
            if theta < best:
                best, joint, kind = theta, j, REVERSAL
        if breaking:
            tangent = h * (B1 * v1 + B3 * v3 + B4 * v4 + B5 * v5 + B6 * v6)
            dense_q = dense_coefficients(
                np.zeros_like(v), tangent, v1, v3, v4, v5, v6, v7, h
            )
            stage = self.stage
            for j in breaking:
                c = stuck.index(j)
                band = float(slip.static[j])

                def breakaway(theta, c=c, band=band):
                    Q = stage.integrate(q, dense_offset(dense_q, theta))
                    V = v + dense_offset(dense_v, theta)
                    needed = slip.acceleration(
                        s + theta * h, Q, V, torque(theta), held, stuck
                    )[1]
                    return band - abs(needed[c])

                g0 = band - abs(need1[c])
                theta = 1.0 if g0 <= 0.0 else illinois(breakaway, g0, -1.0, span)
                if theta < best:
                    best, joint, kind = theta, j, BREAKAWAY
        return best, joint, kind

    def event_rate(self, v, v_new, a1, a7) -> float:
        """How fast a substep moves the state, in tolerances per s.

        max(|ddq| / dq_tol, |dq| / q_tol) over the substep's two ends: an
        event located to within dt moves the state by about dt times this.
        """
        return max(
            max(float(np.max(np.abs(a1))), float(np.max(np.abs(a7)))) / self.dq_tol,
            max(float(np.max(np.abs(v))), float(np.max(np.abs(v_new)))) / self.q_tol,
        )

    def count(self, taken: int, hit: bool, rejected: int) -> None:
        """Adds one period's substeps to :attr:`totals`."""
        totals = self.totals
        totals[1] = taken if totals[0] == 0 else min(totals[1], taken)
        totals[2] = max(totals[2], taken)
        totals[0] += 1
        totals[3] += taken
        totals[4] += hit
        totals[5] += rejected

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


def dormand_prince(acceleration, integrate, s, q, v, a1, h, torques):
    """One Dormand-Prince 5(4) substep of length h from (q, v) at time s.

    Args:
        acceleration: (time, q, v, torque) -> ddq, the substep's held model.
        integrate: (q, tangent) -> q moved along it.
        s: The substep's start, in s.
        q: Configuration, shape (nq,).
        v: Velocity, shape (nv,).
        a1: ddq at (s, q, v) (FSAL: the last substep's last stage).
        h: The substep, in s.
        torques: The torques of stages 2 to 7, each (nv,) (one held torque
            six times; under a motor's lag each stage's own, the last two
            both at s + h).

    Returns:
        (q_new, v_new, e_q, e_v, stages): the fifth-order solution, the error
        estimates of q (tangent) and dq, and the stages
        ((v, v3, v4, v5, v6, v_new), (a1, a3, a4, a5, a6, a7)) the dense
        output is made of (a7 at the end: the next substep's first).
    """
    Q, V, A = integrate, acceleration, a1
    t2, t3, t4, t5, t6, t7 = torques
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
    a7 = V(s + h, q_new, v_new, t7)
    e_q = h * (E1 * v + E3 * v3 + E4 * v4 + E5 * v5 + E6 * v6 + E7 * v_new)
    e_v = h * (E1 * A + E3 * a3 + E4 * a4 + E5 * a5 + E6 * a6 + E7 * a7)
    return q_new, v_new, e_q, e_v, ((v, v3, v4, v5, v6, v_new), (A, a3, a4, a5, a6, a7))
