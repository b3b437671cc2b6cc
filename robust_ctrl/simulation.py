"""The one closed-loop simulator: zero-order-hold control, fixed-step physics."""

from __future__ import annotations

import math
import warnings
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from robust_ctrl._validation import FloatArray, as_positive, as_vector
from robust_ctrl.controllers.base import Controller, TrackingState
from robust_ctrl.plant import Plant
from robust_ctrl.reference import Reference, ReferencePoint
from robust_ctrl.sensor import Sensor

Integrator = Literal["rk4", "semi_implicit_euler"]
CoulombSign = Literal["per_stage", "per_step"]

#: Control and physics period of the benchmark, in s. The paper states none
#: ([open]). With Section 6's gains joint 4's loop has kd (M^-1)_44 of about
#: 3100 / s, so zero-order hold is stable only below about 6e-4 s; 1e-4 s
#: leaves a factor 6.
DEFAULT_PERIOD = 1e-4
#: Coulomb sign held from the start of each physics step rather than taken at
#: every RK4 stage. sgn(dq) is discontinuous, so RK4's stages straddle its jump
#: whenever dq crosses zero within a step; with the sign taken per stage the
#: plant's friction over a step is not h sgn(dq_k), which a sampled-data
#: controller sees, and even computed torque with the exact model, started at
#: rest at q = 0, keeps errors of tenths of a radian (per step: 1e-6 rad),
#: and PD-SMC's joint-4 IAE grows 17x in the paper's scenario. Held per step is also
#: what MuJoCo's RK4 does with qfrc_applied, which the speed benchmark uses.
DEFAULT_COULOMB_SIGN: CoulombSign = "per_step"
#: |dq| beyond which a run is declared diverged, in rad / s (m / s).
DEFAULT_DIVERGENCE_SPEED = 1e3


class SimulationDiverged(RuntimeError):
    """A run left the finite, bounded state space.

    Attributes:
        time: Simulated time at which it was detected, in s.
        joint: Index of the first offending degree of freedom.
        log: The log up to (not including) the failing step.
    """

    def __init__(self, message: str, time: float, joint: int, log: SimulationLog):
        super().__init__(message)
        self.time = time
        self.joint = joint
        self.log = log


class ControlPeriodWarning(UserWarning):
    """The control period is above the estimated zero-order-hold stability limit."""


@dataclass(frozen=True)
class SimulationLog:
    """A closed-loop run sampled at every control instant.

    All arrays have T = number of control instants rows (``t[0] = 0``, the last
    at the final time); columns are nq for configurations, nv otherwise.

    Attributes:
        t: Times, shape (T,), in s.
        q: True configuration, shape (T, nq).
        dq: True velocity, shape (T, nv).
        q_ref: Desired configuration, shape (T, nq).
        dq_ref: Desired velocity, shape (T, nv).
        ddq_ref: Desired acceleration, shape (T, nv).
        e: True position error ``q_ref ⊖ q``, shape (T, nv).
        de: True velocity error, shape (T, nv).
        tau: Torque applied over the period that starts at ``t``, (T, nv).
        S: Sliding variable ``gamma e + de`` of the true state, (T, nv).
        controller_state: e.g. rho_hat, shape (T, k).
        gamma: The controller's gamma used for S, shape (nv,).
    """

    t: FloatArray
    q: FloatArray
    dq: FloatArray
    q_ref: FloatArray
    dq_ref: FloatArray
    ddq_ref: FloatArray
    e: FloatArray
    de: FloatArray
    tau: FloatArray
    S: FloatArray
    controller_state: FloatArray
    gamma: FloatArray

    def truncated(self, rows: int) -> SimulationLog:
        """The first ``rows`` rows of every time series."""
        fields = {
            name: getattr(self, name)[:rows]
            for name in (
                "t",
                "q",
                "dq",
                "q_ref",
                "dq_ref",
                "ddq_ref",
                "e",
                "de",
                "tau",
                "S",
                "controller_state",
            )
        }
        return SimulationLog(**fields, gamma=self.gamma)


class _Physics:
    """Fixed-step integration of a batch of states under held torques.

    States are (B, nq) and (B, nv) arrays, one row per run, all on the same
    plant; the Coulomb sign is taken per stage or held per step. A batch of
    one is integrated on its row as plain vectors (``pin.aba`` directly),
    which spares the per-stage bookkeeping of a batch. The accelerations are
    :meth:`Plant.acceleration`'s, without its per-call checks (the loop
    checks states once per period); a test holds the two together.
    """

    def __init__(
        self,
        plant: Plant,
        step: float,
        integrator: Integrator,
        coulomb_sign: CoulombSign,
        runs: int,
    ) -> None:
        self.dynamics = plant.dynamics
        self.h = step
        self.rk4 = integrator == "rk4"
        self.hold_sign = coulomb_sign == "per_step"
        self.viscous = plant.friction.viscous
        self.coulomb = plant.friction.coulomb
        self.direction = plant.friction.coulomb_direction
        self.disturbance = plant.disturbance
        self.single = runs == 1
        self.forward = (
            plant.dynamics.acceleration
            if self.single
            else plant.dynamics.acceleration_batch
        )
        self.euclidean = plant.dynamics.euclidean

    def integrate(self, Q: FloatArray, V: FloatArray) -> FloatArray:
        """Configurations reached from Q along V (row by row on Lie groups)."""
        if self.euclidean:
            return Q + V
        if self.single:
            return self.dynamics.integrate(Q, V)
        return np.array(
            [self.dynamics.integrate(q, v) for q, v in zip(Q, V, strict=True)]
        )

    def acceleration(self, t: float, Q: FloatArray, V: FloatArray, torque: FloatArray):
        """Accelerations; ``torque`` is tau minus any held Coulomb term."""
        applied = torque - self.viscous * V
        if not self.hold_sign:
            applied -= self.coulomb * self.direction(V)
        if self.disturbance is not None:
            if self.single:
                applied -= self.disturbance(t, Q, V)
            else:
                applied -= np.array(
                    [self.disturbance(t, q, v) for q, v in zip(Q, V, strict=True)]
                )
        return self.forward(Q, V, applied)

    def step(self, t: float, Q: FloatArray, V: FloatArray, tau: FloatArray):
        """One physics step of every run, arrays (B, n); returns the new (Q, V)."""
        if self.single:
            q, v = self._step(t, Q[0], V[0], tau[0])
            return q[None], v[None]
        return self._step(t, Q, V, tau)

    def _step(self, t: float, Q: FloatArray, V: FloatArray, tau: FloatArray):
        h = self.h
        torque = tau
        if self.hold_sign:
            torque = tau - self.coulomb * self.direction(V)
        if not self.rk4:  # semi-implicit Euler
            V_next = V + h * self.acceleration(t, Q, V, torque)
            return self.integrate(Q, h * V_next), V_next
        half, sixth = 0.5 * h, h / 6.0
        a1 = self.acceleration(t, Q, V, torque)
        V2 = V + half * a1
        a2 = self.acceleration(t + half, self.integrate(Q, half * V), V2, torque)
        V3 = V + half * a2
        a3 = self.acceleration(t + half, self.integrate(Q, half * V2), V3, torque)
        V4 = V + h * a3
        a4 = self.acceleration(t + h, self.integrate(Q, h * V3), V4, torque)
        Q_next = self.integrate(Q, sixth * (V + 2.0 * (V2 + V3) + V4))
        return Q_next, V + sixth * (a1 + 2.0 * (a2 + a3) + a4)


def largest_stable_period(
    plant: Plant, controller: Controller, reference: Reference, times: FloatArray
) -> float:
    """Estimate the largest stable zero-order-hold control period, in s.

    The fastest closed-loop velocity mode at a state is the largest eigenvalue
    ``lambda`` of ``M^-1 (K + V)``, K the controller's velocity gain and V
    the viscous friction; holding the torque over a period T is stable only
    when ``T lambda < 2`` (forward-Euler limit of ``dv/dt = -lambda v``).

    Args:
        plant: The plant.
        controller: The controller.
        reference: The trajectory; the states checked lie on it (e = de = 0).
        times: Where to check, shape (k,), in s.

    Returns:
        ``2 / max lambda`` over the states.
    """
    fastest = 0.0
    zero = np.zeros(plant.nv)
    for t in times:
        r = reference.sample(float(t))
        x = TrackingState(float(t), r.q, r.dq, r, zero, zero)
        gain = controller.velocity_gain(x) + np.diag(plant.friction.viscous)
        modes = np.linalg.eigvals(plant.inverse_mass_matrix(x.q) @ gain)
        fastest = max(fastest, float(np.max(np.abs(modes))))
    return np.inf if fastest == 0.0 else 2.0 / fastest


def simulate(
    plant: Plant,
    controller: Controller,
    reference: Reference,
    duration: float,
    **options: Any,
) -> SimulationLog:
    """Run one closed loop from t = 0 to ``duration``.

    At every control instant the sensor measures the true state, the
    controller computes a torque from the measurement (``delay`` periods old),
    the plant's effort limits clip it, and the torque is held while the
    physics takes ``control_period / physics_step`` fixed steps.

    Args:
        plant: The true robot.
        controller: The law under test; :meth:`Controller.reset` is called first.
        reference: Desired trajectory.
        duration: Simulated time, in s; > 0.
        **options: As for :func:`simulate_many`: q0, dq0, control_period,
            physics_step, integrator, coulomb_sign, sensor, delay,
            check_period, divergence_speed.

    Returns:
        The log.

    Raises:
        ValueError: On inconsistent arguments (sizes, periods, names).
        SimulationDiverged: If the state becomes non-finite or faster than
            ``divergence_speed``; carries the time, joint and partial log.

    Warns:
        ControlPeriodWarning: If the control period is likely unstable.
    """
    (outcome,) = simulate_many(plant, [controller], reference, duration, **options)
    if isinstance(outcome, SimulationDiverged):
        raise outcome
    return outcome


def simulate_many(
    plant: Plant,
    controllers: Sequence[Controller],
    reference: Reference,
    duration: float,
    *,
    q0: FloatArray | None = None,
    dq0: FloatArray | None = None,
    control_period: float = DEFAULT_PERIOD,
    physics_step: float | None = None,
    integrator: Integrator = "rk4",
    coulomb_sign: CoulombSign = DEFAULT_COULOMB_SIGN,
    sensor: Sensor | None = None,
    delay: int = 0,
    check_period: bool = True,
    divergence_speed: float = DEFAULT_DIVERGENCE_SPEED,
) -> list[SimulationLog | SimulationDiverged]:
    """Run several controllers, each in its own closed loop, on one plant.

    The runs advance in lockstep so that the physics of all of them is one
    batched computation (the plant's ``acceleration_batch``), which halves
    the time per run on the SCARA; each run is bit for bit what
    :func:`simulate` gives for it alone. A run that diverges stops there and
    does not disturb the others.

    Args:
        plant: The true robot.
        controllers: One law per run; each is reset first.
        reference: Desired trajectory, shared.
        duration: Simulated time, in s; > 0.
        q0: Initial configuration, shape (nq,); the reference's at t = 0 when None.
        dq0: Initial velocity, shape (nv,); the reference's at t = 0 when None.
        control_period: Zero-order-hold period, in s; > 0.
        physics_step: Integration step, in s; ``control_period`` when None. The
            control period must be a whole multiple of it.
        integrator: ``"rk4"`` (classic fixed-step Runge-Kutta) or
            ``"semi_implicit_euler"``.
        coulomb_sign: ``"per_stage"``: sgn(dq) at every RK4 stage;
            ``"per_step"``: held from the start of each physics step.
        sensor: Measurement model (one noise stream per run, same seed);
            exact measurement when None.
        delay: Whole control periods between measurement and actuation; >= 0.
        check_period: Warn when ``control_period`` exceeds the estimated
            stability limit (:func:`largest_stable_period`) along the reference.
        divergence_speed: |dq| that counts as divergence, in rad / s; > 0.

    Returns:
        Per controller, its log, or the :class:`SimulationDiverged` that
        ended it (which carries the partial log).

    Raises:
        ValueError: On inconsistent arguments (sizes, periods, names).

    Warns:
        ControlPeriodWarning: If the control period is likely unstable.
    """
    duration = as_positive("duration", duration)
    control_period = as_positive("control_period", control_period)
    step = (
        control_period
        if physics_step is None
        else as_positive("physics_step", physics_step)
    )
    substeps = round(control_period / step)
    if substeps < 1 or abs(substeps * step - control_period) > 1e-9 * control_period:
        raise ValueError(
            f"control_period ({control_period} s) must be a whole multiple of "
            f"physics_step ({step} s)"
        )
    if integrator not in ("rk4", "semi_implicit_euler"):
        raise ValueError(
            f"integrator must be 'rk4' or 'semi_implicit_euler', got {integrator!r}"
        )
    if coulomb_sign not in ("per_stage", "per_step"):
        raise ValueError(
            f"coulomb_sign must be 'per_stage' or 'per_step', got {coulomb_sign!r}"
        )
    if not isinstance(delay, int) or delay < 0:
        raise ValueError(f"delay must be a whole number of periods >= 0, got {delay!r}")
    divergence_speed = as_positive("divergence_speed", divergence_speed)
    nq, nv = plant.nq, plant.nv
    if not controllers:
        raise ValueError("controllers must hold at least one controller")
    for controller in controllers:
        if controller.nv != nv:
            raise ValueError(
                f"controller has nv = {controller.nv}, plant has nv = {nv}"
            )
    if reference.nq != nq or reference.nv != nv:
        raise ValueError(
            f"reference has (nq, nv) = ({reference.nq}, {reference.nv}), "
            f"plant has ({nq}, {nv})"
        )
    n = round(duration / control_period)
    times = np.arange(n + 1) * control_period
    q_ref, dq_ref, ddq_ref = reference.sample_many(times)
    start = as_vector("q0", q_ref[0] if q0 is None else q0, nq)
    start_velocity = as_vector("dq0", dq_ref[0] if dq0 is None else dq0, nv)
    dynamics = plant.dynamics

    def difference(Q: FloatArray, targets: FloatArray) -> FloatArray:
        """Targets ⊖ Q row by row; ``targets`` is one row or one per row of Q."""
        if dynamics.euclidean:
            return targets - Q
        rows = np.broadcast_to(targets, Q.shape)
        return np.array(
            [dynamics.difference(q, z) for q, z in zip(Q, rows, strict=True)]
        ).reshape(Q.shape[0], nv)

    if check_period:
        checks = times[:: max(1, n // 20)]
        for controller in controllers:
            controller.reset()
            limit = largest_stable_period(plant, controller, reference, checks)
            if control_period > limit:
                warnings.warn(
                    f"control_period = {control_period} s exceeds the estimated "
                    f"zero-order-hold stability limit {limit:.3g} s for "
                    f"{type(controller).__name__} on this model; the run will "
                    "likely diverge",
                    ControlPeriodWarning,
                    stacklevel=3,
                )

    runs = len(controllers)
    for controller in controllers:
        controller.reset()
    gammas = [c.gamma.copy() for c in controllers]
    trajectory = {
        name: np.empty((runs, n + 1, width))
        for name, width in (("q", nq), ("dq", nv), ("tau", nv))
    }
    log_q, log_dq, log_tau = trajectory["q"], trajectory["dq"], trajectory["tau"]
    states = [np.empty((n + 1, c.state.shape[0])) for c in controllers]
    stateful = [c.state.shape[0] > 0 for c in controllers]
    Q = np.tile(start, (runs, 1))
    V = np.tile(start_velocity, (runs, 1))
    tau: FloatArray = np.zeros((runs, nv))
    physics = _Physics(plant, step, integrator, coulomb_sign, runs)
    sensors = (
        [sensor.start(dynamics, control_period) for _ in controllers]
        if sensor
        else None
    )
    queued = sensors is not None or delay > 0
    pending: list[deque[TrackingState]] = [deque(maxlen=delay + 1) for _ in controllers]
    active = list(range(runs))
    rows = [n + 1] * runs
    outcomes: list[SimulationDiverged | None] = [None] * runs

    def partial(b: int, count: int) -> SimulationLog:
        q, dq = trajectory["q"][b, :count], trajectory["dq"][b, :count]
        e = difference(q, q_ref[:count])
        de = dq_ref[:count] - dq
        return SimulationLog(
            t=times[:count],
            q=q,
            dq=dq,
            q_ref=q_ref[:count],
            dq_ref=dq_ref[:count],
            ddq_ref=ddq_ref[:count],
            e=e,
            de=de,
            tau=trajectory["tau"][b, :count],
            S=gammas[b] * e + de,
            controller_state=states[b][:count],
            gamma=gammas[b],
        )

    def stop(b: int, count: int, message: str, t: float, joint: int) -> None:
        active.remove(b)
        rows[b] = count
        outcomes[b] = SimulationDiverged(message, t, joint, partial(b, count))
        Q[b], V[b], tau[b] = start, 0.0, 0.0  # keep the batch finite

    for k in range(n + 1):
        t = float(times[k])
        r = ReferencePoint(q_ref[k], dq_ref[k], ddq_ref[k])
        E = difference(Q, r.q)
        DE = r.dq - V
        for b in tuple(active):
            measured = TrackingState(t, Q[b], V[b], r, E[b], DE[b])
            if queued:
                if sensors is not None:
                    q_m, dq_m = sensors[b].measure(Q[b], V[b])
                    measured = TrackingState(
                        t, q_m, dq_m, r, dynamics.difference(q_m, r.q), r.dq - dq_m
                    )
                pending[b].append(measured)
                measured = pending[b][0]
            torque = controllers[b].compute(measured)
            if torque.shape != (nv,) or not math.isfinite(torque.sum()):
                stop(
                    b,
                    k,
                    "controller returned a non-finite or mis-shaped torque "
                    f"{torque} at t = {t:.6g} s",
                    t,
                    0,
                )
                continue
            tau[b] = torque
            if stateful[b]:
                states[b][k] = controllers[b].state
            if k < n:
                controllers[b].advance(measured, control_period)
        if not active:
            break
        tau = plant.saturate(tau)
        log_q[:, k], log_dq[:, k], log_tau[:, k] = Q, V, tau
        if k == n:
            break
        for i in range(substeps):
            Q, V = physics.step(t + i * step, Q, V, tau)
        # NaN fails every comparison, so one reduction catches both; a finite
        # V after a step implies finite stages, hence a finite Q
        if np.abs(V).max() <= divergence_speed:
            continue
        for b in tuple(active):
            fine = np.abs(V[b]) <= divergence_speed
            if fine.all():
                continue
            joint = int(np.flatnonzero(~fine)[0])
            stop(
                b,
                k + 1,
                f"simulation diverged at t = {t + control_period:.6g} s on "
                f"{dynamics.dof_names[joint]!r} (index {joint}, "
                f"dq = {V[b, joint]:.3g}, limit {divergence_speed:g})",
                t + control_period,
                joint,
            )
    results: list[SimulationLog | SimulationDiverged] = []
    for b in range(runs):
        failure = outcomes[b]
        results.append(partial(b, rows[b]) if failure is None else failure)
    return results
