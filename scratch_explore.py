import sys, numpy as np, warnings, collections
sys.path.insert(0, "benchmarks"); warnings.simplefilter("ignore")
from friction_reference import audit_robots, ReferencePlant, PERIOD, Q_TOL, DQ_TOL
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.reference.joint_space import Sinusoid
nominal, true = audit_robots()
w = float(sys.argv[1]); amp = float(sys.argv[2]); dur = float(sys.argv[3]); eng = sys.argv[4]
fs = float(sys.argv[5]) if len(sys.argv) > 5 else 0.0
if fs:
    true = true.with_stiction(np.full(6, fs), np.full(6, float(sys.argv[6])))
ref = Sinusoid(np.array([0.0, -1.0, 1.0, 0.0, 1.0, 0.0]), np.full(6, amp), w, np.linspace(0, 2.5, 6))
p = TrackingProblem.for_robot(nominal, true, ref, duration=dur, control_period=PERIOD, physics_step="auto", controllers=["computed_torque"], engine=eng)
log = p.run("computed_torque")
plant = ReferencePlant(p.true, p.true.static_friction, p.true.stribeck_velocity)
other = dict(python="native", native="python")[eng]
import dataclasses
log2 = dataclasses.replace(p, engine=other).run("computed_torque")
print("engines equal", np.array_equal(log.q, log2.q) and np.array_equal(log.dq, log2.dq))
worst = 0; kinds = collections.Counter(); evp = 0
for k in range(len(log.t) - 1):
    q, v, ev = plant.period(log.q[k], log.dq[k], log.tau[k], PERIOD)
    e = max(np.abs(q - log.q[k+1]).max() / Q_TOL, np.abs(v - log.dq[k+1]).max() / DQ_TOL)
    kinds.update(x[0] for x in ev); evp += bool(ev)
    worst = max(worst, e)
    if e > 1: print("OVER", k, ev, e)
print("worst", worst, "event periods", evp, dict(kinds))
