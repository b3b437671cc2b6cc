"""Issue 29's friction audit: the automatic step's error in every control period.

    python benchmarks/friction_events.py [--duration 2] [--stiction FS VS]
                                         [--sinusoid W]

The audit's case (``friction_reference.audit_problem``: example-robot-data's
UR5, armature 0.05, masses x 1.15, a 1 kg payload, viscous 0.5 and Coulomb
2 N m per joint, 1 kHz, computed torque, automatic step, compiled engine)
is run once; then every period is integrated again by the independent
reference (``friction_reference.ReferencePlant``: scipy DOP853 at rtol 1e-12
on Pinocchio's CRBA and NLE, reversals and breaking free as events, the
same active-set sticking) from the run's own state at the period's start
under the same held torque. Printed: the worst per-period error over the
tolerance (q and dq apart, and over all periods), the periods with friction
events and their kinds, and the run's cost per period in C++ ABA calls
beside speed.py's baseline before the events (``FRICTION_BASELINE``), the
same run without Coulomb friction next to it. ``--stiction FS VS`` gives
every joint of the true arm static friction FS (N m) and Stribeck velocity
VS (rad / s); ``--sinusoid W`` tracks 0.05 sin(W t + phi_j) rad about a
bent pose instead of the default reference (the tests' window at W = 15:
joints turn and stick every few tens of periods).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import os
import time

import numpy as np
from friction_reference import (
    DQ_TOL,
    FRICTION_BASELINE,
    PERIOD,
    Q_TOL,
    ReferencePlant,
    audit_cost,
    audit_problem,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument(
        "--stiction", nargs=2, type=float, metavar=("FS", "VS"), default=None
    )
    parser.add_argument("--sinusoid", type=float, metavar="W", default=None)
    args = parser.parse_args()
    fields = {}
    if args.sinusoid is not None:
        from robust_ctrl.reference.joint_space import Sinusoid

        fields["reference"] = Sinusoid(
            np.array([0.0, -1.0, 1.0, 0.0, 1.0, 0.0]),
            np.full(6, 0.05),
            args.sinusoid,
            np.linspace(0.0, 2.5, 6),
        )
    problem = audit_problem(args.duration, engine="native", threads=1, **fields)
    if args.stiction is not None:
        fs, vs = args.stiction
        nv = problem.true.nv
        true = problem.true.with_stiction(np.full(nv, fs), np.full(nv, vs))
        problem = dataclasses.replace(problem, true=true)
    log = problem.run("computed_torque")
    true = problem.true
    reference = ReferencePlant(true, true.static_friction, true.stribeck_velocity)
    start = time.perf_counter()
    worst_q = worst_dq = 0.0
    worst_at = -1
    kinds: collections.Counter[str] = collections.Counter()
    periods_with_events = 0
    for k in range(len(log.t) - 1):
        q, v, events = reference.period(log.q[k], log.dq[k], log.tau[k], PERIOD)
        kinds.update(kind for kind, _ in events)
        periods_with_events += bool(events)
        gap_q = float(np.abs(q - log.q[k + 1]).max()) / Q_TOL
        gap_dq = float(np.abs(v - log.dq[k + 1]).max()) / DQ_TOL
        if max(gap_q, gap_dq) > max(worst_q, worst_dq):
            worst_at = k
        worst_q, worst_dq = max(worst_q, gap_q), max(worst_dq, gap_dq)
    periods = len(log.t) - 1
    print(
        f"UR5 audit, {periods} periods ({args.duration:g} s), computed torque, "
        f"automatic step (q_tol {Q_TOL:g} rad, dq_tol {DQ_TOL:g} rad/s)"
        + (
            ""
            if args.stiction is None
            else f", Fs {args.stiction[0]:g} N m, vs {args.stiction[1]:g} rad/s"
        )
    )
    print(
        f"  reference: {time.perf_counter() - start:.1f} s; worst per-period "
        f"error / tolerance: q {worst_q:.3g}, dq {worst_dq:.3g} (period "
        f"{worst_at}): {'within' if max(worst_q, worst_dq) <= 1.0 else 'OVER'} "
        "the tolerance"
    )
    print(
        f"  periods with friction events: {periods_with_events} of {periods}; "
        f"events {dict(kinds)}; substeps {log.substeps}"
    )
    print(f"  (load {os.getloadavg()[0]:.2f})")
    for coulomb in (0.0, 2.0):
        wall, aba, count = audit_cost(args.duration, coulomb)
        ratio = wall / count / aba
        versus = (
            ""
            if not coulomb or FRICTION_BASELINE is None
            else f"; before the events {FRICTION_BASELINE:.1f}: "
            f"{ratio / FRICTION_BASELINE:.2f}x (target <= 1.5x)"
        )
        print(
            f"  cost, Coulomb {coulomb:g} N m: {wall / count * 1e6:.1f} µs per "
            f"period = {ratio:.1f} C++ ABA calls ({aba * 1e6:.3f} µs){versus}"
        )
    print(f"  (load {os.getloadavg()[0]:.2f})")


if __name__ == "__main__":
    main()
