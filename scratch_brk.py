import sys, numpy as np
sys.path.insert(0, "tests"); sys.path.insert(0, ".")
from test_friction_events import resting_scara, ReferencePlant, AutoStep, PERIOD
robot, plant, q, g = resting_scara(3.0, stribeck=0.05)
tau = g.copy(); tau[0] += 3.2
ref = ReferencePlant(robot, plant.friction.static, plant.friction.stribeck_velocity)
qr, vr, ev = ref.period(q, np.zeros(4), tau, PERIOD); print("ref", vr[0], ev)
for tol in (1e-10, 1e-11, 1e-12, 1e-13):
    a = AutoStep(plant, PERIOD, tol, tol*100, 1000)
    q1, v1 = a.advance(0, q, np.zeros(4), tau); print(tol, v1[0], a.counts())
a = AutoStep(plant, PERIOD, 1e-10, 1e-8, 1000)
held, stuck, torque, acc, need = a.slip.settle(0, q, np.zeros(4), tau, np.zeros(4), [0,1,2,3], [])
print("ours", held, stuck, acc, need)
s, st = ref.settle(q, np.zeros(4), tau, np.zeros(4), np.ones(4, bool))
print("ref ", s, st, ref.constrained(q, np.zeros(4), tau, s, st))
print("ratio", 1.6866412894473444e-05/1e-3, 1.6869639708069307e-05/1e-3)
stk = np.array([False, True, True, True]); sg = np.array([1.0, 0, 0, 0])
def f(x):
    ddq, _ = ref.constrained(x[:4], x[4:], tau, sg, stk)
    return np.concatenate([x[4:] * ~stk, ddq])
x = np.concatenate([q, np.zeros(4)]); n = 2000; h = PERIOD / n
for i in range(n):
    k1 = f(x); k2 = f(x + h/2*k1); k3 = f(x + h/2*k2); k4 = f(x + h*k3)
    x = x + h/6*(k1 + 2*k2 + 2*k3 + k4)
print("rk4 on ref rhs", x[4])
from scipy.integrate import solve_ivp
sol = solve_ivp(lambda t, x: f(x), (0, PERIOD), np.concatenate([q, np.zeros(4)]), method="DOP853", rtol=1e-13, atol=1e-18)
print("dop853 tight", sol.y[4, -1])
vv = np.array([1e-5, 0, 0, 0])
print("ref at v", f(np.concatenate([q, vv]))[4:])
aa, nn = a.slip.acceleration(0, q, vv, tau - 2.0*sg, sg, [1,2,3]); print("ours at v", aa)
print("ref at 0", f(np.concatenate([q, 0*vv]))[4:])
