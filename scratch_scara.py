import sys, numpy as np, warnings, collections, dataclasses
sys.path.insert(0, "benchmarks"); warnings.simplefilter("ignore")
from friction_reference import ReferencePlant, PERIOD, Q_TOL, DQ_TOL
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.reference.joint_space import Sinusoid
from robust_ctrl.robots.scara import load_scara
robot = load_scara()
print(robot.viscous, robot.coulomb, robot.armature, robot.nq)
w = float(sys.argv[1]); amp = float(sys.argv[2]); dur = float(sys.argv[3])
ref = Sinusoid(np.array([0.3, 0.5, -0.2, 0.0]), np.array([amp, amp, amp / 5, amp]), w, np.linspace(0, 2.5, 4))
p = TrackingProblem.for_robot(robot, robot, ref, duration=dur, control_period=PERIOD, physics_step="auto", controllers=["computed_torque"], engine="python")
log = p.run("computed_torque")
log2 = dataclasses.replace(p, engine="native").run("computed_torque")
print("engines equal", np.array_equal(log.q, log2.q) and np.array_equal(log.dq, log2.dq))
plant = ReferencePlant(p.true)
worst = 0; kinds = collections.Counter(); evp = 0
for k in range(len(log.t) - 1):
    q, v, ev = plant.period(log.q[k], log.dq[k], log.tau[k], PERIOD)
    e = max(np.abs(q - log.q[k+1]).max() / Q_TOL, np.abs(v - log.dq[k+1]).max() / DQ_TOL)
    kinds.update(x[0] for x in ev); evp += bool(ev)
    worst = max(worst, e)
    if e > 1: print("OVER", k, ev, e)
print("worst", worst, "event periods", evp, dict(kinds))
