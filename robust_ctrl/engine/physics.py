"""Fixed-step integration of a batch of runs from one control instant to the next.

The simulator keeps instant-major buffers (:class:`BatchLog`) of a chunk of
control instants, reused chunk after chunk; an engine's ``advance(k, t)``
integrates every run from row k to row k + 1 under the torques of row k,
held (zero-order hold) over ``substeps`` fixed steps. Each run has its own
plant (a campaign's draws differ in masses, friction and payload), all on
the same joints.
Two engines compute the same arithmetic. :class:`PythonPhysics` is numpy around
``pin.aba``; it handles every plant. :class:`NativePhysics` is the compiled
extension (:mod:`robust_ctrl.native`, built at install when a C++ compiler
is there): the same arithmetic in the same order on a Pinocchio model rebuilt in
C++ from the plant's, one Python call per control period instead of about
thirty numpy operations and four ``pin.aba`` calls per step. It covers plants without a
:class:`~robust_ctrl.model.disturbance` callback whose joints are revolute or
prismatic (any axis, bounded or continuous); :func:`native_unsupported` says
why not otherwise. The extension also holds the compiled twins of the
built-in laws (:func:`robust_ctrl.native.compiled_loop`), which let a batch
on the native engine run its whole closed loop there.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol, cast

import numpy as np
import pinocchio as pin

from robust_ctrl._validation import FloatArray, IntArray
from robust_ctrl.engine.auto_step import AutoStep
from robust_ctrl.engine.fixed_step import PlantStep
from robust_ctrl.engine.log import SubstepCounts
from robust_ctrl.engine.motor_step import MotorState, MotorTiming
from robust_ctrl.engine.options import (
    DEFAULT_MAX_SUBSTEPS,
    CoulombSign,
    Engine,
    Integrator,
)
from robust_ctrl.errors import ConfigurationError, NativeEngineWarning
from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.plant import Plant
from robust_ctrl.native.extension import (
    model_unsupported,
    native_available,
    native_motor,
    native_stepper,
)


def usable_cores() -> int:
    """The cores this process may run on (its affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # no affinity on macOS or Windows
        return os.cpu_count() or 1


@dataclass(frozen=True)
class BatchLog:
    """Instant-major logs of a batch of B runs over T control instants.

    Attributes:
        q: Configurations, shape (T, B, nq), C-contiguous float64.
        dq: Velocities, shape (T, B, nv).
        tau: Torques commanded over the period that starts at each instant
            (after the effort limits), shape (T, B, nv), in N m; what the
            joints get where the motor is ideal.
        tau_applied: With a motor, the mean torque the joints got over that
            period (:mod:`robust_ctrl.engine.motor_step`), (T, B, nv), in
            N m, written by the engine; None when every motor is ideal.
    """

    q: FloatArray
    dq: FloatArray
    tau: FloatArray
    tau_applied: FloatArray | None = None

    @classmethod
    def empty(
        cls, instants: int, runs: int, nq: int, nv: int, applied: bool = False
    ) -> BatchLog:
        """Logs with torques zero and states unset; ``applied``: a motor's too."""
        return cls(
            np.empty((instants, runs, nq)),
            np.empty((instants, runs, nv)),
            np.zeros((instants, runs, nv)),
            np.zeros((instants, runs, nv)) if applied else None,
        )


class Physics(Protocol):
    """Integration of a batch from one control instant to the next."""

    def substep_counts(self, run: int) -> SubstepCounts | None:
        """A run's automatic substeps so far; None for fixed steps."""
        ...

    def advance(self, k: int, t: float) -> float:
        """Integrate every run from log row k to row k + 1.

        Args:
            k: Control instant, 0 <= k < T - 1.
            t: Its time, in s.

        Returns:
            ``max |dq|`` over row k + 1 (NaN if any is NaN), for the
            divergence check.
        """
        ...

    def finish(self, k: int) -> None:
        """Write the motors' applied torque of row k, the run's last.

        No period follows it in the run: the mean over the period its
        command would start (the motor does not depend on the arm). Nothing
        without a motor.
        """
        ...


def plant_index(
    plants: Plant | Sequence[Plant], runs: int | None = None
) -> tuple[list[Plant], list[int]]:
    """The distinct plants of a batch (by identity), and each run's among them.

    Args:
        plants: One plant for every run, or one per run.
        runs: The batch size B, which a sequence must match; not checked
            when None.

    Raises:
        ValueError: If a sequence does not hold ``runs`` plants.
    """
    if isinstance(plants, Plant):
        return [plants], [0] * (1 if runs is None else runs)
    if runs is not None and len(plants) != runs:
        raise ConfigurationError(
            f"plants must hold one plant per run ({runs}), got {len(plants)}"
        )
    distinct: dict[int, int] = {}
    unique: list[Plant] = []
    index = []
    for plant in plants:
        if id(plant) not in distinct:
            distinct[id(plant)] = len(unique)
            unique.append(plant)
        index.append(distinct[id(plant)])
    return unique, index


def native_unsupported(plant: Plant) -> str | None:
    """Why the native engine cannot run ``plant``, or None when it can."""
    if not native_available():
        return model_unsupported(pin.Model())
    if not isinstance(plant.dynamics, RigidBodyDynamics):
        kind = type(plant.dynamics).__name__
        return f"the plant's dynamics is a {kind}, not Pinocchio's"
    if plant.disturbance is not None:
        return "the plant has a disturbance, a Python callable"
    return model_unsupported(plant.dynamics.model)


def motor_timing(plant: Plant, period: float) -> MotorTiming | None:
    """The plant's motor inside a period of length ``period``; None when ideal."""
    motor = plant.motor
    return None if motor is None or motor.is_ideal else MotorTiming(motor, period)


class PythonPhysics:
    """The step in numpy around ``pin.aba``; every plant.

    States are (B, nq) and (B, nv) arrays, one row per run; the runs of each
    plant are stepped together (:class:`PlantStep`), the Coulomb sign taken
    per stage or held per step. With a ``step_tolerance`` the substeps are
    automatic (:class:`~robust_ctrl.engine.auto_step.AutoStep`), run by run.
    A plant's motor (:mod:`robust_ctrl.engine.motor_step`) is stepped with
    its runs: fixed steps split where a delayed command takes over, each
    under the lag's exact torque; its mean over each period goes to the
    logs' ``tau_applied``.

    Args:
        plants: The true robot of each run, shape (B,) (the same object for
            runs that share one), or one for every run.
        log: The logs to read row k from and write row k + 1 into.
        step: Integration step h, in s (the control period when automatic).
        substeps: Fixed steps per control period, >= 1 (1 when automatic).
        integrator: ``"rk4"`` or ``"semi_implicit_euler"``.
        coulomb_sign: ``"per_stage"`` or ``"per_step"``.
        step_tolerance: (q_tol, dq_tol) of the automatic step, or None for
            fixed steps.
        max_substeps: Most automatic substeps per period.
    """

    def __init__(
        self,
        plants: Plant | Sequence[Plant],
        log: BatchLog,
        step: float,
        substeps: int,
        integrator: Integrator,
        coulomb_sign: CoulombSign,
        step_tolerance: tuple[float, float] | None = None,
        max_substeps: int = DEFAULT_MAX_SUBSTEPS,
    ) -> None:
        self.log = log
        self.substeps = substeps
        self.h = step
        self.period = period = step * substeps
        unique, index = plant_index(plants, log.q.shape[1])
        self.autos = (
            None
            if step_tolerance is None
            else [
                AutoStep(unique[p], period, *step_tolerance, max_substeps)
                for p in index
            ]
        )
        runs = np.asarray(index)
        #: Per plant: its step and rows, and with a motor its runs' motor
        #: state and fixed steps (:meth:`MotorTiming.fixed_steps`).
        self.groups: list[tuple[Any, ...]] = []
        #: Per plant with a motor: its runs' state, fixed steps and rows.
        self.motors: list[tuple[MotorState, tuple, slice | IntArray]] = []
        for p, plant in enumerate(unique):
            mine = np.flatnonzero(runs == p)
            steps = PlantStep(plant, step, integrator, coulomb_sign, mine.size == 1)
            rows = rows_of(mine)
            timing = motor_timing(plant, period)
            if timing is None:
                self.groups.append((steps, rows))
                continue
            shape = (plant.nv,) if steps.single else (mine.size, plant.nv)
            state = MotorState(timing, shape)
            self.motors.append((state, timing.fixed_steps(substeps), rows))
            self.groups.append((steps, rows, state, self.motors[-1][1]))

    def advance(self, k: int, t: float) -> float:
        """Integrate row k of the logs to row k + 1; see :class:`Physics`."""
        log = self.log
        if self.autos is not None:
            for b, auto in enumerate(self.autos):
                log.q[k + 1, b], log.dq[k + 1, b] = auto.advance(
                    t, log.q[k, b], log.dq[k, b], log.tau[k, b]
                )
                if auto.motor is not None:
                    assert log.tau_applied is not None
                    log.tau_applied[k, b] = auto.motor_mean
            return float(np.abs(log.dq[k + 1]).max())
        motor: list[Any]
        for steps, rows, *motor in self.groups:
            tau = log.tau[k, rows]
            q, v = log.q[k, rows], log.dq[k, rows]
            if steps.single:
                q, v, tau = q.reshape(-1), v.reshape(-1), tau.reshape(-1)
            if motor:
                q, v = self._motor_period(k, t, steps, rows, q, v, tau, *motor)
            else:
                for i in range(self.substeps):
                    q, v = steps.step(t + i * self.h, q, v, tau)
            log.q[k + 1, rows], log.dq[k + 1, rows] = q, v
        return float(np.abs(log.dq[k + 1]).max())

    def _motor_period(self, k, t, steps, rows, q, v, tau, state, schedule):
        """One period of fixed steps under a motor's applied torque.

        The steps of :meth:`MotorTiming.fixed_steps` (split where a piece
        starts), each under the lag's exact torque at its start, middle and
        end; the period's mean applied torque into ``tau_applied``.
        """
        inputs = state.take(tau)
        lagsum = np.zeros_like(state.applied)
        piece = -1
        for offset, length, p, half, full, gain in zip(*schedule, strict=True):
            if p != piece:
                piece = int(p)
                state.enter(inputs[piece])
            u, start = inputs[piece], state.applied
            gap = start - u
            end = u + gap * full
            q, v = steps.step(t + offset, q, v, start, length, u + gap * half, end)
            lagsum = lagsum + gap * gain
            state.applied = end
        assert self.log.tau_applied is not None
        mean = state.piece_mean(inputs) + lagsum / self.period
        self.log.tau_applied[k, rows] = mean.reshape(-1, mean.shape[-1])
        return q, v

    def finish(self, k: int) -> None:
        """The motors' applied torque of row k, the last; see :class:`Physics`."""
        log = self.log
        if self.autos is not None:
            for b, auto in enumerate(self.autos):
                if auto.motor is not None:
                    assert log.tau_applied is not None
                    log.tau_applied[k, b] = auto.motor.tail(log.tau[k, b])
            return
        for state, _, rows in self.motors:
            assert log.tau_applied is not None
            tau = log.tau[k, rows]
            mean = state.tail(tau.reshape(state.applied.shape))
            log.tau_applied[k, rows] = mean.reshape(-1, mean.shape[-1])

    def substep_counts(self, run: int) -> SubstepCounts | None:
        """Run ``run``'s automatic substeps so far; None for fixed steps."""
        return None if self.autos is None else self.autos[run].counts()


def rows_of(indices: IntArray | Sequence[int]) -> slice | IntArray:
    """Row indices as a slice where they are evenly spaced (a view, no copy)."""
    indices = np.asarray(indices, dtype=np.int64)
    if indices.size == 1:
        return slice(int(indices[0]), int(indices[0]) + 1)
    step = int(indices[1] - indices[0]) if indices.size > 1 else 1
    if step > 0 and np.all(np.diff(indices) == step):
        return slice(int(indices[0]), int(indices[-1]) + 1, step)
    return indices


class NativePhysics:
    """The same step compiled (:mod:`robust_ctrl.native`), one call per period.

    Each distinct plant's model is rebuilt in C++ once, on its first run
    (``RigidBodyDynamics.native_body``: joint types and axes, parent tree,
    placements, link inertias, armature and gravity) with its own friction;
    every run is stepped on its own plant, all runs in one call. Where
    Pinocchio's ABA compiles alike here and in the ``pin`` wheel (x86-64
    without fused multiply-add) the engines agree bit for bit under sgn
    Coulomb friction; the smooth model's tanh is libm's here and numpy's
    there, which differ in the last bit now and then. Tests hold the engines
    together over whole runs.

    ``advance`` is the compiled ``Stepper.advance`` itself (one call per
    control period, substeps included); the stepper holds the logs, and
    each run's motor state (:mod:`robust_ctrl.engine.motor_step`, its
    constants computed here and handed over: :func:`compiled_motor`).

    Args:
        plants: The true robot of each run, shape (B,) (the same object for
            runs that share one), or one for every run; see
            :func:`native_unsupported`.
        log: The logs to read row k from and write row k + 1 into.
        step: Integration step h, in s.
        substeps: Fixed steps per control period, >= 1.
        integrator: ``"rk4"`` or ``"semi_implicit_euler"``.
        coulomb_sign: ``"per_stage"`` or ``"per_step"``.
        threads: Threads a batch's runs are spread over (OpenMP); rows are
            independent, so the result does not depend on it. >= 1.
        step_tolerance: (q_tol, dq_tol) of the automatic step
            (:mod:`robust_ctrl.engine.auto_step`, the same arithmetic compiled), or
            None for fixed steps.
        max_substeps: Most automatic substeps per period.

    Raises:
        ValueError: If the native engine cannot run a plant (says why).
    """

    def __init__(
        self,
        plants: Plant | Sequence[Plant],
        log: BatchLog,
        step: float,
        substeps: int,
        integrator: Integrator,
        coulomb_sign: CoulombSign,
        threads: int = 1,
        step_tolerance: tuple[float, float] | None = None,
        max_substeps: int = DEFAULT_MAX_SUBSTEPS,
    ) -> None:
        unique, index = plant_index(plants, log.q.shape[1])
        for plant in unique:
            reason = native_unsupported(plant)
            if reason is not None:
                raise ConfigurationError(
                    f"engine='native' cannot run this plant: {reason}"
                )
        frictions = [plant.friction for plant in unique]
        self.stepper = native_stepper(
            # the plant's own, built once: a plant run again rebuilds nothing
            bodies=[
                cast(RigidBodyDynamics, plant.dynamics).native_body()
                for plant in unique
            ],
            viscous=np.array([f.viscous for f in frictions]),
            coulomb=np.array([f.coulomb for f in frictions]),
            smoothing_velocity=np.array(
                [
                    0.0 if f.coulomb_model == "sign" else f.smoothing_velocity
                    for f in frictions
                ]
            ),
            plant_of_run=index,
            rk4=integrator == "rk4",
            hold_sign=coulomb_sign == "per_step",
            euclidean=all(plant.dynamics.euclidean for plant in unique),
            step=step,
            substeps=substeps,
            threads=threads,
            log_q=log.q,
            log_dq=log.dq,
            log_tau=log.tau,
            auto_step=step_tolerance is not None,
            q_tolerance=1.0 if step_tolerance is None else step_tolerance[0],
            dq_tolerance=1.0 if step_tolerance is None else step_tolerance[1],
            max_substeps=max_substeps,
            static_friction=np.array([f.static for f in frictions]),
            stribeck_velocity=np.array([f.stribeck_velocity for f in frictions]),
            motors=[compiled_motor(p, step * substeps, substeps) for p in unique],
            log_tau_applied=log.tau_applied,
        )
        # the compiled method itself, not a Python wrapper: called every period
        self.advance = self.stepper.advance
        self.finish = self.stepper.finish

    def substep_counts(self, run: int) -> SubstepCounts | None:
        """Run ``run``'s automatic substeps so far; None for fixed steps."""
        if not self.stepper.auto_step:
            return None
        return SubstepCounts.from_totals(self.stepper.substep_totals(run))


def compiled_motor(plant: Plant, period: float, substeps: int) -> Any:
    """The plant's motor for the compiled step (:func:`native_motor`), or None."""
    timing = motor_timing(plant, period)
    if timing is None:
        return None
    offsets, lengths, piece, half, full, gain = timing.fixed_steps(substeps)
    return native_motor(
        lag=timing.lag,
        rate=timing.rate,
        resolution=timing.resolution,
        whole=timing.whole.tolist(),
        ends=timing.ends.tolist(),
        weights=timing.weights.tolist(),
        newer=timing.newer.astype(float),
        offsets=offsets.tolist(),
        lengths=lengths.tolist(),
        piece=piece.tolist(),
        half=half,
        full=full,
        gain=gain,
    )


def resolve_engine(
    plant: Plant | Sequence[Plant], engine: Engine
) -> Literal["native", "python"]:
    """The engine that ``engine`` stands for on ``plant`` (or on every one).

    Raises:
        ValueError: On an unknown engine, or ``"native"`` where it cannot run.
    """
    if engine not in ("auto", "native", "python"):
        raise ConfigurationError(
            f"engine must be 'auto', 'native' or 'python', got {engine!r}"
        )
    if engine == "python":
        return "python"
    plants = plant_index(plant)[0]
    reason = next(filter(None, map(native_unsupported, plants)), None)
    if reason is None:
        return "native"
    if engine == "native":
        raise ConfigurationError(f"engine='native' cannot run this plant: {reason}")
    return "python"


def make_physics(
    plants: Plant | Sequence[Plant],
    log: BatchLog,
    step: float,
    substeps: int,
    integrator: Integrator,
    coulomb_sign: CoulombSign,
    engine: Engine = "auto",
    threads: int | None = None,
    step_tolerance: tuple[float, float] | None = None,
    max_substeps: int = DEFAULT_MAX_SUBSTEPS,
) -> Physics:
    """The engine for the batch of runs that ``log`` holds.

    Args:
        plants: The true robot of each run, shape (B,), or one for every run.
        log: Instant-major logs of the batch; the engine writes its states.
        step: Integration step, in s.
        substeps: Fixed steps per control period, >= 1.
        integrator: ``"rk4"`` or ``"semi_implicit_euler"``.
        coulomb_sign: ``"per_stage"`` or ``"per_step"``.
        engine: ``"native"`` (compiled; an error if it cannot run the plant),
            ``"python"``, or ``"auto"``: native where it can, else Python.
        threads: Threads of the native engine; when None, one per run up to
            the cores this process may use (:func:`usable_cores`).
        step_tolerance: (q_tol, dq_tol) per control period of the automatic
            step (``step`` is then the control period, ``substeps`` 1), or
            None for fixed steps.
        max_substeps: Most automatic substeps per period.

    Raises:
        ValueError: On an unknown engine, or ``"native"`` where it cannot run.

    Warns:
        NativeEngineWarning: When ``"auto"`` falls back because the extension
            was not built (pip hides the build's own warning); falling back
            for a plant the native engine does not cover is by design.
    """
    if resolve_engine(plants, engine) == "native":
        if threads is None:
            threads = min(log.q.shape[1], usable_cores())
        return NativePhysics(
            plants,
            log,
            step,
            substeps,
            integrator,
            coulomb_sign,
            threads,
            step_tolerance,
            max_substeps,
        )
    if engine == "auto" and not native_available():
        warnings.warn(
            f"{model_unsupported(pin.Model())}; simulating on the Python engine, "
            "about 10x slower",
            NativeEngineWarning,
            stacklevel=3,
        )
    return PythonPhysics(
        plants,
        log,
        step,
        substeps,
        integrator,
        coulomb_sign,
        step_tolerance,
        max_substeps,
    )
