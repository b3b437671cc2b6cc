"""The friction audit of issue 29: its UR5 and an independent reference plant.

One place for both, imported by ``benchmarks/speed.py`` (section 8),
``benchmarks/friction_events.py`` (the full audit) and
``tests/test_friction_events.py`` (short windows):

- :func:`audit_robots`: example-robot-data's UR5, armature 0.05 kg m^2,
  viscous 0.5 N m s / rad and Coulomb 2 N m per joint (the nominal), and the
  true arm: every link's mass x 1.15 and a 1 kg payload on ``tool0``.
- :func:`reference_period`: one control period of a plant integrated by
  scipy's ``solve_ivp`` (DOP853, rtol 1e-12) on Pinocchio's CRBA and NLE
  (its armature on M's diagonal), with terminal events for each velocity
  reversal and for a stuck joint's needed torque leaving its static band,
  and the stuck joints solved together by an active-set iteration. It
  shares no code with ``robust_ctrl.engine``: only the friction law
  (sliding Fc + (Fs - Fc) exp(-(v / vs)^2), static band Fs) is common.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import add_payload, scale_links, with_friction

#: The audit's conditions: armature, mass factor, payload, friction, rate.
ARMATURE = 0.05
MASS_FACTOR = 1.15
PAYLOAD_KG = 1.0
VISCOUS, COULOMB = 0.5, 2.0
PERIOD = 1e-3
#: The automatic step's default tolerance per period (RunOptions).
Q_TOL, DQ_TOL = 1e-10, 1e-8
#: speed.py section 8's ratio (wall per period / C++ ABA call) before issue
#: 29's events (commit d42ea3c): 17.0 and 17.3 at load 2.2-2.4 on 2 shared
#: cores (7.9 and 9.2 without Coulomb friction); rebuilt and timed side by
#: side with the events at load 7-8: 18.0 and 20.3 (the events: 14.7, 12.6).
FRICTION_BASELINE: float | None = 17.2


def audit_robots(coulomb: float = COULOMB) -> tuple[RobotModel, RobotModel]:
    """(nominal, true) UR5 of the audit, with ``coulomb`` N m per joint."""
    ur5 = RobotModel.from_example_robot_data("ur5").with_armature(ARMATURE)
    nv = ur5.nv
    nominal = with_friction(ur5, np.full(nv, VISCOUS), np.full(nv, coulomb))
    links = len(nominal.dof_names)
    heavier = scale_links(nominal, np.full(links, MASS_FACTOR))
    return nominal, add_payload(heavier, "tool0", PAYLOAD_KG)


def audit_problem(duration: float, coulomb: float = COULOMB, reference=None, **fields):
    """The audit's study: computed torque on the audit's UR5, automatic step.

    ``reference`` the trajectory (the design's default when None); ``fields``
    the problem's other fields (engine, threads, ...).
    """
    from robust_ctrl.closed_loop.problem import TrackingProblem

    nominal, true = audit_robots(coulomb)
    return TrackingProblem.for_robot(
        nominal,
        true,
        reference,
        duration=duration,
        control_period=PERIOD,
        physics_step="auto",
        controllers=["computed_torque"],
        **fields,
    )


class ReferencePlant:
    """M(q) ddq + nle(q, dq) + F = tau on Pinocchio's CRBA and NLE, by scipy.

    Args:
        robot: The true robot (Euclidean joints: q + v).
        static: Fs per joint, shape (nv,), in N m; the Coulomb level when None.
        stribeck_velocity: vs per joint, shape (nv,); 0 (none) when None.
    """

    def __init__(self, robot: RobotModel, static=None, stribeck_velocity=None):
        self.model = robot.model
        self.data = self.model.createData()
        self.nv = self.model.nv
        self.viscous = np.asarray(robot.viscous, dtype=float)
        self.coulomb = np.asarray(robot.coulomb, dtype=float)
        self.static = self.coulomb.copy() if static is None else np.asarray(static)
        self.vs = (
            np.zeros(self.nv)
            if stribeck_velocity is None
            else np.asarray(stribeck_velocity)
        )

    def sliding(self, v: np.ndarray) -> np.ndarray:
        """Sliding friction magnitude Fc + (Fs - Fc) exp(-(v / vs)^2), (nv,)."""
        out = self.coulomb.copy()
        for i in range(self.nv):
            if self.vs[i] > 0.0:
                out[i] += (self.static[i] - self.coulomb[i]) * math.exp(
                    -((v[i] / self.vs[i]) ** 2)
                )
        return out

    def terms(self, q, v):
        """(M, nle) at (q, v); Pinocchio 3's CRBA puts the armature on M's diagonal."""
        M = pin.crba(self.model, self.data, q).copy()
        M = np.triu(M) + np.triu(M, 1).T  # CRBA fills the upper triangle
        nle = pin.nonLinearEffects(self.model, self.data, q, v).copy()
        return M, nle

    def constrained(self, q, v, tau, signs, stuck):
        """(ddq, needed torque of the stuck joints) under held signs.

        Sliding joints feel viscous + signs * sliding(v); stuck joints have
        ddq = 0 and the friction torque f that holds them (entries 0 elsewhere).
        """
        M, nle = self.terms(q, v)
        rhs = tau - nle - self.viscous * v - signs * self.sliding(v) * (~stuck)
        free = ~stuck
        ddq = np.zeros(self.nv)
        if free.any():
            ddq[free] = np.linalg.solve(M[np.ix_(free, free)], rhs[free])
        needed = np.zeros(self.nv)
        # stuck rows: M_SF ddq_F = rhs_S - f_S
        needed[stuck] = rhs[stuck] - M[np.ix_(stuck, free)] @ ddq[free]
        return ddq, needed

    def settle(self, q, v, tau, signs, stuck, forced=()):
        """Active set at a state: which joints at rest stick, the others' signs.

        Joints in ``forced`` (a needed torque that just left its band) are
        released, and not stuck again here; then, at most nv passes: release
        the stuck joint whose needed torque exceeds its band the most, or
        stick a joint released from rest whose acceleration opposes its sign.
        """
        stuck, signs = stuck.copy(), signs.copy()
        for i in forced:
            stuck[i] = False
        for _ in range(self.nv + 1):
            ddq, needed = self.constrained(q, v, tau, signs, stuck)
            excess = np.where(stuck, np.abs(needed) - self.static, -np.inf)
            worst = int(np.argmax(excess))
            if excess[worst] > 0.0:
                stuck[worst] = False
                signs[worst] = np.sign(needed[worst])
                continue
            wrong = (~stuck) & (v == 0.0) & (self.static > 0.0) & (signs * ddq < 0.0)
            wrong[list(forced)] = False
            if wrong.any():
                stuck[int(np.flatnonzero(wrong)[0])] = True
                continue
            break
        signs = np.where(stuck, 0.0, signs)
        return signs, stuck

    def period(self, q, v, tau, duration, pieces=None):
        """(q, dq, events) one period later under the held torques ``tau``.

        ``pieces``: a motor's applied torque instead, a list of (end, torque)
        in order, ``torque(t)`` (nv,) the torque over [previous end, end)
        (t from the period's start, the last end ``duration``); the friction
        state is settled again where a piece starts.

        ``events`` lists (kind, joint) in order: kind ``"stick"`` (a reversal
        after which the joint stays at rest), ``"reversal"`` (one after which
        it slides the other way) or ``"breakaway"``.
        """
        q, v = np.array(q, dtype=float), np.array(v, dtype=float)
        if pieces is None:
            pieces = [(duration, lambda _t: tau)]
        signs = np.sign(v)
        stuck = (v == 0.0) & (self.static > 0.0)
        t, events = 0.0, []
        for end, torque in pieces:
            signs, stuck = self.settle(q, v, torque(t), signs, stuck)
            q, v, t, signs, stuck = self.piece(
                q, v, torque, t, end, signs, stuck, events
            )
        return q, v, events

    def piece(self, q, v, torque, t, end, signs, stuck, events):
        """(q, dq, t, signs, stuck) at ``end`` from t under ``torque(t)``.

        The events on the way are appended to ``events``.
        """
        nv = self.nv
        while t < end:

            def rhs(time, x, signs=signs, stuck=stuck):
                ddq, _needed = self.constrained(
                    x[:nv], x[nv:], torque(time), signs, stuck
                )
                return np.concatenate([x[nv:] * ~stuck, ddq])

            checks = []
            for i in range(nv):
                if stuck[i]:

                    def leaves(time, x, i=i, signs=signs, stuck=stuck):
                        needed = self.constrained(
                            x[:nv], x[nv:], torque(time), signs, stuck
                        )[1]
                        return self.static[i] - abs(needed[i])

                    checks.append((i, "band", leaves))
                elif signs[i] * v[i] > 0.0 and self.static[i] > 0.0:
                    # (one just released from rest, v = 0, is not checked:
                    # its reversal would be located at the start)

                    def reverses(_, x, i=i, s=signs[i]):
                        return s * x[nv + i]

                    checks.append((i, "velocity", reverses))
            functions = []
            for _, _, g in checks:
                g.terminal, g.direction = True, -1.0
                functions.append(g)
            solution = solve_ivp(
                rhs,
                (t, end),
                np.concatenate([q, v]),
                method="DOP853",
                rtol=1e-12,
                atol=1e-15,
                events=functions or None,
            )
            x = solution.y[:, -1]
            q, v = x[:nv].copy(), x[nv:].copy()
            t = float(solution.t[-1])
            if solution.status != 1:
                break
            hit = next(
                index for index, times in enumerate(solution.t_events) if times.size
            )
            joint, kind = checks[hit][0], checks[hit][1]
            tau = torque(t)
            if kind == "velocity":
                v[joint] = 0.0
                stuck[joint] = True
                signs[joint] = 0.0
                signs, stuck = self.settle(q, v, tau, signs, stuck)
                events.append(("stick" if stuck[joint] else "reversal", joint))
            else:
                needed = self.constrained(q, v, tau, signs, stuck)[1]
                signs[joint] = np.sign(needed[joint])
                signs, stuck = self.settle(q, v, tau, signs, stuck, forced=(joint,))
                events.append(("breakaway", joint))
        return q, v, t, signs, stuck


def audit_cost(duration: float, coulomb: float = COULOMB, repeats: int = 3):
    """(wall s of one compiled run, C++ ABA call s, periods) of the audit's study.

    One run of computed torque on the native engine, one thread, its best of
    ``repeats``; the C++ ABA call (``Body.time_aba``, inside the extension)
    timed before and after it, the mean of the two.
    """
    import time

    from robust_ctrl.native import extension as native

    problem = audit_problem(duration, coulomb, engine="native", threads=1)
    body = native.native_body(problem.true.model)
    r = problem.reference.sample(0.1)
    tau = problem.nominal_model().inverse_dynamics(r.q, r.dq, r.ddq)

    def aba() -> float:
        return min(body.time_aba(r.q, r.dq, tau, 200_000) for _ in range(repeats))

    before = aba()
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        problem.run("computed_torque")
        walls.append(time.perf_counter() - start)
    return min(walls), 0.5 * (before + aba()), round(duration / PERIOD)
