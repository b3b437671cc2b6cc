"""The one closed-loop simulator: zero-order-hold control, fixed-step physics."""

from __future__ import annotations

import warnings
from collections import deque
from dataclasses import dataclass
from typing import Literal

import numpy as np

from robust_ctrl._validation import FloatArray, as_positive, as_vector
from robust_ctrl.controllers.base import Controller, TrackingState
from robust_ctrl.plant import Plant
from robust_ctrl.reference import Reference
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
#: controller sees, and even computed torque with the exact model then keeps
#: errors of tenths of a radian (per step: 1e-6 rad). Held per step is also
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


def _rk4_step(
    plant: Plant,
    t: float,
    q: FloatArray,
    dq: FloatArray,
    tau: FloatArray,
    h: float,
    hold_sign: bool,
) -> tuple[FloatArray, FloatArray]:
    sign_from = dq if hold_sign else None
    integrate = plant.dynamics.integrate
    a1 = _acceleration(plant, t, q, dq, tau, sign_from)
    v2 = dq + 0.5 * h * a1
    a2 = _acceleration(
        plant, t + 0.5 * h, integrate(q, 0.5 * h * dq), v2, tau, sign_from
    )
    v3 = dq + 0.5 * h * a2
    a3 = _acceleration(
        plant, t + 0.5 * h, integrate(q, 0.5 * h * v2), v3, tau, sign_from
    )
    v4 = dq + h * a3
    a4 = _acceleration(plant, t + h, integrate(q, h * v3), v4, tau, sign_from)
    q_next = integrate(q, (h / 6.0) * (dq + 2.0 * v2 + 2.0 * v3 + v4))
    return q_next, dq + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)


def _euler_step(
    plant: Plant,
    t: float,
    q: FloatArray,
    dq: FloatArray,
    tau: FloatArray,
    h: float,
    hold_sign: bool,
) -> tuple[FloatArray, FloatArray]:
    dq_next = dq + h * _acceleration(plant, t, q, dq, tau, None)
    return plant.dynamics.integrate(q, h * dq_next), dq_next


def _acceleration(
    plant: Plant,
    t: float,
    q: FloatArray,
    dq: FloatArray,
    tau: FloatArray,
    sign_from: FloatArray | None,
) -> FloatArray:
    # The unchecked twin of Plant.acceleration: states are checked once per
    # control period by the loop, not at every stage.
    applied = tau - plant.friction.torque(dq, sign_from)
    if plant.disturbance is not None:
        applied = applied - plant.disturbance(t, q, dq)
    return plant.dynamics.acceleration(q, dq, applied)


def largest_stable_period(
    plant: Plant, controller: Controller, states: list[TrackingState]
):
    """Estimate the largest stable zero-order-hold control period, in s.

    The fastest closed-loop velocity mode at a state is the largest eigenvalue
    ``lambda`` of ``M^-1 (K + V)``, K the controller's velocity gain and V
    the viscous friction; holding the torque over a period T is stable only
    when ``T lambda < 2`` (forward-Euler limit of ``dv/dt = -lambda v``).

    Args:
        plant: The plant.
        controller: The controller.
        states: States to check (e.g. along the reference).

    Returns:
        ``2 / max lambda`` over the states.
    """
    fastest = 0.0
    for x in states:
        gain = controller.velocity_gain(x) + np.diag(plant.friction.viscous)
        modes = np.linalg.eigvals(plant.inverse_mass_matrix(x.q) @ gain)
        fastest = max(fastest, float(np.max(np.abs(modes))))
    return np.inf if fastest == 0.0 else 2.0 / fastest


def _first_bad_joint(q: FloatArray, dq: FloatArray, limit: float) -> int | None:
    bad = ~np.isfinite(dq) | (np.abs(dq) > limit)
    if q.shape == dq.shape:
        bad |= ~np.isfinite(q)
    elif not np.all(np.isfinite(q)):
        return 0
    return int(np.flatnonzero(bad)[0]) if np.any(bad) else None


def simulate(
    plant: Plant,
    controller: Controller,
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
        q0: Initial configuration, shape (nq,); the reference's at t = 0 when None.
        dq0: Initial velocity, shape (nv,); the reference's at t = 0 when None.
        control_period: Zero-order-hold period, in s; > 0.
        physics_step: Integration step, in s; ``control_period`` when None. The
            control period must be a whole multiple of it.
        integrator: ``"rk4"`` (classic fixed-step Runge-Kutta) or
            ``"semi_implicit_euler"``.
        coulomb_sign: ``"per_stage"``: sgn(dq) at every RK4 stage;
            ``"per_step"``: held from the start of each physics step.
        sensor: Measurement model; exact measurement when None.
        delay: Whole control periods between measurement and actuation; >= 0.
        check_period: Warn when ``control_period`` exceeds the estimated
            stability limit (:func:`largest_stable_period`) along the reference.
        divergence_speed: |dq| that counts as divergence, in rad / s; > 0.

    Returns:
        The log.

    Raises:
        ValueError: On inconsistent arguments (sizes, periods, names).
        SimulationDiverged: If the state becomes non-finite or faster than
            ``divergence_speed``; carries the time, joint and partial log.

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
    if controller.nv != nv:
        raise ValueError(f"controller has nv = {controller.nv}, plant has nv = {nv}")
    if reference.nq != nq or reference.nv != nv:
        raise ValueError(
            f"reference has (nq, nv) = ({reference.nq}, {reference.nv}), "
            f"plant has ({nq}, {nv})"
        )
    start = reference.sample(0.0)
    q = as_vector("q0", start.q if q0 is None else q0, nq).copy()
    dq = as_vector("dq0", start.dq if dq0 is None else dq0, nv).copy()

    n = round(duration / control_period)
    times = np.arange(n + 1) * control_period
    references = [reference.sample(float(t)) for t in times]
    difference = plant.dynamics.difference

    def observe(t: float, q_m: FloatArray, dq_m: FloatArray, k: int) -> TrackingState:
        r = references[k]
        return TrackingState(t, q_m, dq_m, r, difference(q_m, r.q), r.dq - dq_m)

    if check_period:
        checks = [
            observe(float(times[k]), references[k].q, references[k].dq, k)
            for k in range(0, n + 1, max(1, n // 20))
        ]
        controller.reset()
        limit = largest_stable_period(plant, controller, checks)
        if control_period > limit:
            warnings.warn(
                f"control_period = {control_period} s exceeds the estimated "
                f"zero-order-hold stability limit {limit:.3g} s for these gains "
                "on this model; the run will likely diverge",
                ControlPeriodWarning,
                stacklevel=2,
            )

    controller.reset()
    log = {
        name: np.empty((n + 1, size))
        for name, size in (
            ("q", nq),
            ("dq", nv),
            ("q_ref", nq),
            ("dq_ref", nv),
            ("ddq_ref", nv),
            ("e", nv),
            ("de", nv),
            ("tau", nv),
            ("S", nv),
            ("controller_state", controller.state.shape[0]),
        )
    }
    step_fn = _rk4_step if integrator == "rk4" else _euler_step
    hold_sign = coulomb_sign == "per_step"
    measuring = sensor.start(plant.dynamics, control_period) if sensor else None
    pending: deque[TrackingState] = deque(maxlen=delay + 1)

    def partial(rows: int) -> SimulationLog:
        return SimulationLog(
            t=times[:rows],
            gamma=controller.gamma.copy(),
            **{k: v[:rows] for k, v in log.items()},
        )

    for k in range(n + 1):
        t = float(times[k])
        truth = observe(t, q, dq, k)
        q_m, dq_m = measuring.measure(q, dq) if measuring else (q, dq)
        pending.append(observe(t, q_m, dq_m, k) if measuring else truth)
        measured = pending[0]
        tau = plant.saturate(controller.compute(measured))
        if tau.shape != (nv,) or not np.all(np.isfinite(tau)):
            raise SimulationDiverged(
                f"controller returned a non-finite or mis-shaped torque {tau} at "
                f"t = {t:.6g} s",
                t,
                0,
                partial(k),
            )
        r = truth.reference
        log["q"][k], log["dq"][k], log["q_ref"][k] = q, dq, r.q
        log["dq_ref"][k], log["ddq_ref"][k] = r.dq, r.ddq
        log["e"][k], log["de"][k], log["tau"][k] = truth.e, truth.de, tau
        log["S"][k] = controller.gamma * truth.e + truth.de
        log["controller_state"][k] = controller.state
        if k == n:
            break
        controller.advance(measured, control_period)
        for i in range(substeps):
            q, dq = step_fn(plant, t + i * step, q, dq, tau, step, hold_sign)
        joint = _first_bad_joint(q, dq, divergence_speed)
        if joint is not None:
            raise SimulationDiverged(
                f"simulation diverged at t = {t + control_period:.6g} s on "
                f"{plant.dynamics.dof_names[joint]!r} (index {joint}, dq = "
                f"{dq[joint]:.3g}, limit {divergence_speed:g})",
                t + control_period,
                joint,
                partial(k + 1),
            )
    return SimulationLog(t=times, gamma=controller.gamma.copy(), **log)
