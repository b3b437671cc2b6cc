"""The one closed-loop simulator: zero-order-hold control, fixed-step physics."""

from __future__ import annotations

import math
import warnings
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from robust_ctrl._validation import FloatArray, as_positive, as_vector
from robust_ctrl.controllers.base import Controller, TrackingState
from robust_ctrl.errors import ControlPeriodWarning, SimulationDiverged
from robust_ctrl.physics import (
    BatchLog,
    CoulombSign,
    Engine,
    Integrator,
    make_physics,
)
from robust_ctrl.plant import Plant
from robust_ctrl.reference import Reference, ReferencePoint
from robust_ctrl.sensor import Sensor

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


def held_mode(
    inverse_mass: FloatArray, linear: FloatArray, layer: FloatArray
) -> tuple[float, int, str]:
    """Fastest velocity mode of a held-torque loop, and where it lives.

    Args:
        inverse_mass: M^-1, shape (nv, nv).
        linear: The laws's linear velocity gain K (viscous friction included),
            shape (nv, nv), in N m s / rad.
        layer: The switching term's gain inside its layer, shape (nv,).

    Returns:
        The largest eigenvalue lambda of M^-1 (K + diag(layer)) in 1 / s, the
        joint with the largest velocity in its mode, and ``"layer"`` or
        ``"linear"``: the term that stores more of the mode's power.
    """
    modes, vectors = np.linalg.eig(inverse_mass @ (linear + np.diag(layer)))
    k = int(np.argmax(np.abs(modes)))
    u = np.real(vectors[:, k])
    joint = int(np.argmax(np.abs(u)))
    term = "layer" if u @ (layer * u) > u @ linear @ u else "linear"
    return float(np.abs(modes[k])), joint, term


def zoh_limit(
    plant: Plant, controller: Controller, reference: Reference, times: FloatArray
) -> tuple[float, int, str]:
    """The largest stable zero-order-hold period, and what sets it.

    The fastest closed-loop velocity mode at a state is the largest eigenvalue
    ``lambda`` of ``M^-1 (K + L + V)``: K the controller's velocity gain, L
    its switching term's gain inside the boundary layer
    (:meth:`Controller.layer_gain`: k / phi for sat and tanh, rho_hat / phi
    for the adaptive switching-gain reading), V the viscous friction; holding
    the torque over a period T is stable only when ``T lambda < 2``
    (forward-Euler limit of ``dv/dt = -lambda v``).

    Args:
        plant: The plant.
        controller: The controller.
        reference: The trajectory; the states checked lie on it (e = de = 0).
        times: Where to check, shape (k,), in s.

    Returns:
        ``2 / max lambda`` in s, and the joint and term of that fastest mode
        (:func:`held_mode`).
    """
    fastest, joint, term = 0.0, 0, "linear"
    zero = np.zeros(plant.nv)
    for t in times:
        r = reference.sample(float(t))
        x = TrackingState(float(t), r.q, r.dq, r, zero, zero)
        linear = controller.velocity_gain(x) + np.diag(plant.friction.viscous)
        mode = held_mode(
            plant.inverse_mass_matrix(x.q), linear, controller.layer_gain(x)
        )
        if mode[0] > fastest:
            fastest, joint, term = mode
    return (np.inf if fastest == 0.0 else 2.0 / fastest), joint, term


def largest_stable_period(
    plant: Plant, controller: Controller, reference: Reference, times: FloatArray
) -> float:
    """The largest stable zero-order-hold period, in s (see :func:`zoh_limit`)."""
    return zoh_limit(plant, controller, reference, times)[0]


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
            check_period, divergence_speed, engine.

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
    engine: Engine = "auto",
) -> list[SimulationLog | SimulationDiverged]:
    """Run several controllers, each in its own closed loop, on one plant.

    The runs advance in lockstep so that the physics of all of them is one
    batched step (:mod:`robust_ctrl.physics`; natively spread over threads
    from 32 runs on): on the SCARA 8 runs batched take 0.7 of their time one
    by one. Each run is bit for bit what :func:`simulate` gives for it
    alone. A run that diverges stops there and does not disturb the others.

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
        engine: Physics engine (:func:`robust_ctrl.physics.make_physics`):
            ``"auto"`` (compiled where it can run the plant, else Python),
            ``"native"`` or ``"python"``. The two compute the same arithmetic.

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
            limit, joint, term = zoh_limit(plant, controller, reference, checks)
            if control_period > limit:
                consequence = (
                    "its boundary layer chatters (the held layer gain k / phi "
                    "overshoots every period)"
                    if term == "layer"
                    else "the run will likely diverge"
                )
                warnings.warn(
                    f"control_period = {control_period} s exceeds the estimated "
                    f"zero-order-hold stability limit {limit:.3g} s for "
                    f"{type(controller).__name__}, set by its {term} term on "
                    f"{dynamics.dof_names[joint]!r}: {consequence}",
                    ControlPeriodWarning,
                    stacklevel=3,
                )

    runs = len(controllers)
    for controller in controllers:
        controller.reset()
    gammas = [c.gamma.copy() for c in controllers]
    # the engine writes each new (B, n) state straight into its row of the
    # logs, and the controllers read rows that are never rewritten
    log = BatchLog.empty(n + 1, runs, nq, nv)
    log_q, log_dq, log_tau = log.q, log.dq, log.tau
    log_q[0], log_dq[0] = start, start_velocity
    states = [np.empty((n + 1, c.state.shape[0])) for c in controllers]
    stateful = [c.state.shape[0] > 0 for c in controllers]
    # per run, what the hot loop touches, bound once
    lanes = [
        (b, c.compute, c.advance, states[b] if stateful[b] else None, c)
        for b, c in enumerate(controllers)
    ]
    advance_physics = make_physics(
        plant, log, step, substeps, integrator, coulomb_sign, engine
    ).advance
    limited = plant.effort_limit is not None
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

    def log_of(b: int, count: int) -> SimulationLog:
        q, dq, tau = (log[:count, b].copy() for log in (log_q, log_dq, log_tau))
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
            tau=tau,
            S=gammas[b] * e + de,
            controller_state=states[b][:count],
            gamma=gammas[b],
        )

    def stop(b: int, count: int, message: str, t: float, joint: int) -> None:
        nonlocal lanes
        active.remove(b)
        lanes = [lane for lane in lanes if lane[0] != b]
        rows[b] = count
        outcomes[b] = SimulationDiverged(message, t, joint, log_of(b, count))

    def non_finite_torques(k: int, t: float, tau: FloatArray) -> None:
        for b in tuple(active):
            bad = ~np.isfinite(tau[b])
            if bad.any():
                stop(
                    b,
                    k,
                    f"controller returned a non-finite torque {tau[b]} at "
                    f"t = {t:.6g} s",
                    t,
                    int(np.flatnonzero(bad)[0]),
                )

    rows_of_reference = zip(times.tolist(), q_ref, dq_ref, ddq_ref, strict=True)
    for k, (t, q_d, dq_d, ddq_d) in enumerate(rows_of_reference):
        r = ReferencePoint(q_d, dq_d, ddq_d)
        Q, V, tau = log_q[k], log_dq[k], log_tau[k]
        E = difference(Q, q_d)
        DE = dq_d - V
        for b, compute, advance, state_log, controller in lanes:
            measured = TrackingState(t, Q[b], V[b], r, E[b], DE[b])
            if queued:
                if sensors is not None:
                    q_m, dq_m = sensors[b].measure(Q[b], V[b])
                    measured = TrackingState(
                        t, q_m, dq_m, r, dynamics.difference(q_m, q_d), dq_d - dq_m
                    )
                pending[b].append(measured)
                measured = pending[b][0]
            torque = compute(measured)
            if torque.shape != (nv,):
                stop(
                    b,
                    k,
                    f"controller returned a torque of shape {torque.shape}, "
                    f"expected ({nv},), at t = {t:.6g} s",
                    t,
                    0,
                )
                continue
            tau[b] = torque
            if state_log is not None:
                state_log[k] = controller.state
            if k < n:
                advance(measured, control_period)
        # clipping would hide an infinite torque; unclipped, a non-finite
        # torque reaches the velocities and the divergence check below
        if limited or k == n:
            if not math.isfinite(tau.sum()):
                non_finite_torques(k, t, tau)
            tau[:] = plant.saturate(tau)
        if not active or k == n:
            break
        peak = advance_physics(k, t)
        # NaN fails every comparison, so the peak catches both; a finite V
        # after a step implies finite stages, hence a finite Q
        if peak <= divergence_speed:
            continue
        if not limited and not math.isfinite(tau.sum()):
            non_finite_torques(k, t, tau)
        for b in tuple(active):
            fine = np.abs(log_dq[k + 1, b]) <= divergence_speed
            if fine.all():
                continue
            joint = int(np.flatnonzero(~fine)[0])
            stop(
                b,
                k + 1,
                f"simulation diverged at t = {t + control_period:.6g} s on "
                f"{dynamics.dof_names[joint]!r} (index {joint}, "
                f"dq = {log_dq[k + 1, b, joint]:.3g}, limit {divergence_speed:g})",
                t + control_period,
                joint,
            )
        if not active:
            break
        # a stopped run's row would go on diverging: park it at the start
        for b in range(runs):
            if outcomes[b] is not None:
                log_q[k + 1, b], log_dq[k + 1, b] = start, 0.0
    results: list[SimulationLog | SimulationDiverged] = []
    for b in range(runs):
        failure = outcomes[b]
        results.append(log_of(b, rows[b]) if failure is None else failure)
    return results
