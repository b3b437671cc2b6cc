import sys, numpy as np, warnings
sys.path.insert(0, "benchmarks"); warnings.simplefilter("ignore")
from friction_reference import audit_robots, ReferencePlant, PERIOD, Q_TOL, DQ_TOL
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.reference.joint_space import Sinusoid
from robust_ctrl.engine.auto_step import AutoStep
import robust_ctrl.engine.auto_step as A
nominal, true = audit_robots()
true = true.with_stiction(np.full(6, 3.0), np.full(6, 0.05))
ref = Sinusoid(np.array([0.0, -1.0, 1.0, 0.0, 1.0, 0.0]), np.full(6, 0.05), 15, np.linspace(0, 2.5, 6))
p = TrackingProblem.for_robot(nominal, true, ref, duration=0.01, control_period=PERIOD, physics_step="auto", controllers=["computed_torque"], engine="python")
log = p.run("computed_torque")
plant = ReferencePlant(p.true, p.true.static_friction, p.true.stribeck_velocity)
k = 2
qr, vr, ev = plant.period(log.q[k], log.dq[k], log.tau[k], PERIOD)
print(ev, "q err", (qr - log.q[k+1]) / Q_TOL, "\ndq err", (vr - log.dq[k+1]) / DQ_TOL)
for tol in (1e-10, 1e-11, 1e-12):
    auto = AutoStep(p.plant(), PERIOD, tol, tol * 100, 1000)
    q, v = auto.advance(k * PERIOD, log.q[k], log.dq[k], log.tau[k])
    print(tol, "dq err", np.abs(vr - v).max() / DQ_TOL, auto.counts())
A.EVENT_SHARE = 1e-9
import robust_ctrl.engine.friction_events as F
auto = AutoStep(p.plant(), PERIOD, 1e-10, 1e-8, 1000)
q, v = auto.advance(k * PERIOD, log.q[k], log.dq[k], log.tau[k])
print("tight share", np.abs(vr - v).max() / DQ_TOL)
for rt in (1e-10, 1e-13):
    import scipy.integrate
A.EVENT_SHARE = 1e-3
orig = A.error_ratio
def spy(e_q, e_v, qt, dqt, T, h):
    r = orig(e_q, e_v, qt, dqt, T, h); print("  trial h", h, "ratio", r, "eq", np.abs(e_q).max(), "ev", np.abs(e_v).max()); return r
A.error_ratio = spy
auto = AutoStep(p.plant(), PERIOD, 1e-10, 1e-8, 1000)
auto.h = 1e-3
q, v = auto.advance(k * PERIOD, log.q[k], log.dq[k], log.tau[k])
print("h=T start", np.abs(vr - v).max() / DQ_TOL, v)
