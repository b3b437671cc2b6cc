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
k = int(sys.argv[1])
p = TrackingProblem.for_robot(nominal, true, ref, duration=(k+2)*PERIOD, control_period=PERIOD, physics_step="auto", controllers=["computed_torque"], engine="python")
log = p.run("computed_torque")
plant = ReferencePlant(p.true, p.true.static_friction, p.true.stribeck_velocity)
qr, vr, ev = plant.period(log.q[k], log.dq[k], log.tau[k], PERIOD)
print(ev, "v0", log.dq[k], "\nref", vr, "\nlog", log.dq[k+1])
orig = A.error_ratio
def spy(e_q, e_v, qt, dqt, T, h):
    r = orig(e_q, e_v, qt, dqt, T, h); print("  trial h", h, "ratio", r); return r
A.error_ratio = spy
auto = AutoStep(p.plant(), PERIOD, 1e-10, 1e-8, 1000)
auto.h = 1e-3
q, v = auto.advance(k * PERIOD, log.q[k], log.dq[k], log.tau[k])
print("err", np.abs(vr - v).max() / DQ_TOL, v)
A.error_ratio = orig
for tol in (1e-11, 1e-12, 1e-13):
    auto = AutoStep(p.plant(), PERIOD, tol, tol*100, 10000)
    q, v = auto.advance(k * PERIOD, log.q[k], log.dq[k], log.tau[k])
    print(tol, "err vs ref", np.abs(vr - v).max() / DQ_TOL, "vs log", np.abs(log.dq[k+1]-v).max()/DQ_TOL, auto.counts().max)
from robust_ctrl.engine.fixed_step import PlantStep
st = PlantStep(p.plant(), 1e-8, "rk4", "per_stage", single=True)
q, v = log.q[k].copy(), log.dq[k].copy()
for i in range(60000):
    q2, v2 = st.step(0, q, v, log.tau[k])
    if v2[2] <= 0: print("rk4 crossing between", i*1e-8, (i+1)*1e-8, v[2], v2[2]); break
    q, v = q2, v2
import scipy.integrate as si
nv=6
def rhs(_, x):
    s = np.sign(x[nv:]); s[2] = 1.0
    stuck = np.zeros(6, bool)
    return np.concatenate([x[nv:], plant.constrained(x[:nv], x[nv:], log.tau[k], s, stuck)[0]])
def ev(_, x): return x[nv+2]
ev.terminal = True
sol = si.solve_ivp(rhs, (0, 1e-3), np.concatenate([log.q[k], log.dq[k]]), method="DOP853", rtol=1e-12, atol=1e-15, events=ev)
print("ref event", sol.t_events)
