"""Coulomb friction events of the automatic step: reversals, sticking, breaking free.

Under the sign model a joint with friction (static level Fs > 0) is, over
each substep of :mod:`robust_ctrl.engine.auto_step`, in one of three states:
sliding forward or backward (held sign s = +-1, friction s (h + (Fs - h)
exp(-(dq / vs)^2)), the Stribeck term evaluated at every stage), or stuck
(dq = 0 and ddq = 0 exactly). Inside a substep the state does not change, so
the right-hand side is smooth there and the error estimate is the ODE's.

Stuck joints. With S the stuck joints and a0 = ABA(q, dq, tau - F) the
acceleration with no friction on them, the friction torques f_S that hold
them solve Minv_SS f_S = a0_S, Minv's columns read off ABA (ABA(tau + e_j)
- a0, one call per stuck joint); the others then move at a0 - Minv_.S f_S
and the stuck ones at exactly 0. ``f_S`` is the torque each needs to stay at
rest; the linear solve is Gaussian elimination without pivoting (Minv_SS is
symmetric positive definite) in scalar loops, so that both engines round
alike.

Active set (:meth:`StickSlip.settle`), at a period's start (every joint
with friction at rest, dq == 0 exactly, is a candidate) and after each
event: at most nv + 1 passes of "release the stuck joint whose needed torque
exceeds its band Fs the most (it slides the way the torque pushes it:
s = sgn(f)); else stick the first joint released from rest whose
acceleration opposes its sign".

Events, checked at each accepted substep's end: a sliding joint whose s dq
reached 0 (a reversal), a stuck joint whose |f| exceeds Fs (breaking free).
The earliest is located on the substep's dense output (the 4th-order
continuous extension of Dormand-Prince, Hairer, Norsett and Wanner, *Solving
ODEs I*, Sec. II.6, the coefficients of their DOPRI5) by the Illinois
variant of regula falsi, for a needed torque at the dense output's states.
The bracket is refined until its width moves the state by less than
:data:`EVENT_SHARE` of the tolerance (max |ddq| / dq_tol and max |dq| /
q_tol over the substep's ends as rates), or :data:`ROOT_ITERATIONS` times.
The substep is then taken again ending at the bracket's far side. If a
reversing joint's velocity there is still above that share (the long
substep's dense output was not close enough), the event is located again
on the shorter substep's own dense output, or at the start of the next
one. At the end a reversing joint is set to dq = 0 and the active set
decides whether it sticks or slides on the other way; a joint breaking free
slides in its needed torque's direction.
"""

from __future__ import annotations

from robust_ctrl._validation import FloatArray
from robust_ctrl.engine.fixed_step import PlantStep
from robust_ctrl.model.plant import Plant

# Dense output of Dormand-Prince 5(4) (Hairer, Norsett, Wanner, DOPRI5's d_i).
D1 = -12715105075.0 / 11282082432.0
D3 = 87487479700.0 / 32700410799.0
D4 = -10690763975.0 / 1880347072.0
D5 = 701980252875.0 / 199316789632.0
D6 = -1453857185.0 / 822651844.0
D7 = 69997945.0 / 29380423.0

#: A located event's bracket moves the state by at most this share of the
#: per-period tolerance.
EVENT_SHARE = 1e-3
#: Most refinements of one event's bracket.
ROOT_ITERATIONS = 60

#: Kinds of event.
REVERSAL, BREAKAWAY = 0, 1


def dense_coefficients(
    y0: FloatArray,
    y1: FloatArray,
    k1: FloatArray,
    k3: FloatArray,
    k4: FloatArray,
    k5: FloatArray,
    k6: FloatArray,
    k7: FloatArray,
    h: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(y1 - y0, bspl, r4, r5) of the continuous extension over one substep."""
    ydiff = y1 - y0
    bspl = h * k1 - ydiff
    r4 = ydiff - h * k7 - bspl
    r5 = h * (D1 * k1 + D3 * k3 + D4 * k4 + D5 * k5 + D6 * k6 + D7 * k7)
    return ydiff, bspl, r4, r5


def dense_offset(coefficients, theta: float) -> FloatArray:
    """y(t0 + theta h) - y0 on the continuous extension, theta in [0, 1]."""
    ydiff, bspl, r4, r5 = coefficients
    rest = 1.0 - theta
    return theta * (ydiff + rest * (bspl + theta * (r4 + rest * r5)))


def dense_entry(coefficients, i: int, theta: float) -> float:
    """Entry i of :func:`dense_offset`, alone (the same arithmetic)."""
    ydiff, bspl, r4, r5 = coefficients
    rest = 1.0 - theta
    return float(theta * (ydiff[i] + rest * (bspl[i] + theta * (r4[i] + rest * r5[i]))))


def illinois(function, g0: float, g1: float, span: float) -> float:
    """A root of ``function`` on [0, 1], where g0 > 0 >= g1: the far side.

    Args:
        function: theta -> g(theta).
        g0: g(0) (> 0).
        g1: g(1) (<= 0).
        span: How much one unit of theta moves the state, in shares of
            :data:`EVENT_SHARE` of the tolerance: refined while the
            bracket's width times ``span`` exceeds 1.

    Returns:
        The bracket's upper end (g <= 0 there) once narrow enough.
    """
    lo, hi, glo, ghi = 0.0, 1.0, g0, g1
    side = 0
    for _ in range(ROOT_ITERATIONS):
        if (hi - lo) * span <= 1.0:
            break
        mid = lo + (hi - lo) * (glo / (glo - ghi))
        if not (lo < mid < hi):
            mid = 0.5 * (lo + hi)
        if not (lo < mid < hi):
            break
        gm = function(mid)
        if gm > 0.0:
            lo, glo = mid, gm
            if side == 1:
                ghi = 0.5 * ghi
            side = 1
        else:
            hi, ghi = mid, gm
            if side == -1:
                glo = 0.5 * glo
            side = -1
    return hi


def solve_spd(matrix: list[list[float]], rhs: list[float]) -> list[float]:
    """X with matrix x = rhs, Gaussian elimination without pivoting (SPD)."""
    k = len(rhs)
    a = [row[:] for row in matrix]
    b = rhs[:]
    for p in range(k):
        for r in range(p + 1, k):
            m = a[r][p] / a[p][p]
            for c in range(p + 1, k):
                a[r][c] = a[r][c] - m * a[p][c]
            b[r] = b[r] - m * b[p]
    x = [0.0] * k
    for p in range(k - 1, -1, -1):
        s = b[p]
        for c in range(p + 1, k):
            s = s - a[p][c] * x[c]
        x[p] = s / a[p][p]
    return x


class StickSlip:
    """One plant's friction states in the automatic step (sign model).

    Args:
        plant: The run's true robot.
        stage: Its stage accelerations (:class:`PlantStep`, the sign held).
    """

    def __init__(self, plant: Plant, stage: PlantStep) -> None:
        friction = plant.friction
        assert friction.static is not None
        self.stage = stage
        self.nv = plant.nv
        self.coulomb = friction.coulomb
        self.static = friction.static
        self.rubs = [bool(x > 0.0) for x in friction.static]
        self.friction = friction
        self.stribeck = friction.stribeck_joints

    def acceleration(
        self,
        t: float,
        q: FloatArray,
        v: FloatArray,
        torque: FloatArray,
        held: FloatArray,
        stuck: list[int],
    ) -> tuple[FloatArray, list[float]]:
        """(ddq (nv,), needed torques of the stuck joints, in their order).

        Args:
            t: Time, in s.
            q: Configuration, shape (nq,).
            v: Velocity, shape (nv,).
            torque: tau less the held Coulomb levels h s, shape (nv,).
            held: Sliding signs, shape (nv,) (0 on stuck joints).
            stuck: The stuck joints, ascending.
        """
        if self.stribeck:
            torque = torque.copy()
            excess = self.friction.stribeck_excess
            for i in self.stribeck:
                if held[i] != 0.0:
                    torque[i] = torque[i] - excess(i, float(v[i])) * held[i]
        a0 = self.stage.acceleration(t, q, v, torque)
        if not stuck:
            return a0, []
        columns = []
        for j in stuck:
            pushed = torque.copy()
            pushed[j] = pushed[j] + 1.0
            columns.append(self.stage.acceleration(t, q, v, pushed) - a0)
        block = [[float(columns[c][r]) for c in range(len(stuck))] for r in stuck]
        needed = solve_spd(block, [float(a0[j]) for j in stuck])
        a = a0
        for c in range(len(stuck)):
            a = a - columns[c] * needed[c]
        for j in stuck:
            a[j] = 0.0
        return a, needed

    def settle(
        self,
        t: float,
        q: FloatArray,
        v: FloatArray,
        tau: FloatArray,
        held: FloatArray,
        stuck: list[int],
        released: list[int],
    ) -> tuple[FloatArray, list[int], FloatArray, FloatArray, list[float]]:
        """The active set at (q, v): (held, stuck, torque, ddq, needed).

        Args:
            t: Time, in s.
            q: Configuration, shape (nq,).
            v: Velocity, shape (nv,) (0 on the candidates to stick).
            tau: The period's held torques, shape (nv,).
            held: Signs so far, shape (nv,) (0 on ``stuck``).
            stuck: Candidates to stick, ascending.
            released: Joints just broken free (their sign in ``held``),
                which this settlement does not stick again.

        Returns:
            Signs, stuck joints, tau less the held Coulomb levels, the
            acceleration and the stuck joints' needed torques there.
        """
        held = held.copy()
        stuck = list(stuck)
        for passes in range(self.nv + 1):
            torque = tau - self.coulomb * held
            a, needed = self.acceleration(t, q, v, torque, held, stuck)
            if passes == self.nv:
                break
            worst, excess = -1, 0.0
            for c, j in enumerate(stuck):
                over = abs(needed[c]) - float(self.static[j])
                if over > excess:
                    worst, excess = c, over
            if worst >= 0:
                j = stuck.pop(worst)
                held[j] = 1.0 if needed[worst] > 0.0 else -1.0
                continue
            wrong = -1
            for j in range(self.nv):
                if (
                    self.rubs[j]
                    and v[j] == 0.0
                    and held[j] != 0.0
                    and held[j] * a[j] < 0.0
                    and j not in released
                ):
                    wrong = j
                    break
            if wrong < 0:
                return held, stuck, torque, a, needed
            held[wrong] = 0.0
            stuck = sorted([*stuck, wrong])
        return held, stuck, torque, a, needed
