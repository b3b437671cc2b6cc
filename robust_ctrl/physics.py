"""Fixed-step integration of a batch of runs from one control instant to the next.

The simulator keeps instant-major buffers (:class:`BatchLog`) of a chunk of
control instants, reused chunk after chunk; an engine's ``advance(k, t)``
integrates every run from row k to row k + 1 under the torques of row k,
held (zero-order hold) over ``substeps`` fixed steps.
Two engines compute the same arithmetic. :class:`PythonPhysics` is numpy around
``pin.aba``; it handles every plant. :class:`NativePhysics` is the compiled
extension ``robust_ctrl._stepper`` (built at install when a C++ compiler is
there): the same arithmetic in the same order on a Pinocchio model rebuilt in
C++ from the plant's, one Python call per control period instead of about
thirty numpy operations and four ``pin.aba`` calls per step. It covers plants without a
:class:`~robust_ctrl.disturbance` callback whose joints are revolute or
prismatic (any axis, bounded or continuous); :func:`native_unsupported` says
why not otherwise.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.dynamics import RigidBodyDynamics
from robust_ctrl.errors import NativeEngineWarning
from robust_ctrl.options import CoulombSign, Engine, Integrator
from robust_ctrl.plant import Plant

try:
    from robust_ctrl import _stepper
except ImportError:  # built without a compiler: the Python engine runs
    _stepper = None  # type: ignore[assignment]

#: Runs per thread of a native batch step: a second thread starts at 32
#: runs. Measured on the 2-core machine here, OpenMP's hand-over between
#: control periods makes a second thread win or lose up to 20 % at 8 runs
#: from one run to the next; at 32 runs the parallel part dominates.
NATIVE_RUNS_PER_THREAD = 16


@dataclass(frozen=True)
class BatchLog:
    """Instant-major logs of a batch of B runs over T control instants.

    Attributes:
        q: Configurations, shape (T, B, nq), C-contiguous float64.
        dq: Velocities, shape (T, B, nv).
        tau: Torques applied over the period that starts at each instant,
            shape (T, B, nv), in N m.
    """

    q: FloatArray
    dq: FloatArray
    tau: FloatArray

    @classmethod
    def empty(cls, instants: int, runs: int, nq: int, nv: int) -> BatchLog:
        """Logs with torques zero and states unset."""
        return cls(
            np.empty((instants, runs, nq)),
            np.empty((instants, runs, nv)),
            np.zeros((instants, runs, nv)),
        )


class Physics(Protocol):
    """Integration of a batch from one control instant to the next."""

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


def native_available() -> bool:
    """Whether the compiled engine was built at install."""
    return _stepper is not None


def native_unsupported(plant: Plant) -> str | None:
    """Why the native engine cannot run ``plant``, or None when it can."""
    if _stepper is None:
        return (
            "the extension robust_ctrl._stepper was not built (no C++17 compiler "
            "at install time?); reinstall with one to enable it"
        )
    if not isinstance(plant.dynamics, RigidBodyDynamics):
        kind = type(plant.dynamics).__name__
        return f"the plant's dynamics is a {kind}, not Pinocchio's"
    if plant.disturbance is not None:
        return "the plant has a disturbance, a Python callable"
    model = plant.dynamics.model
    for j in range(1, model.njoints):
        kind = model.joints[j].shortname()
        if kind not in _stepper.JOINT_TYPES:
            return (
                f"joint {model.names[j]!r} is a {kind}; the native engine "
                f"rebuilds {', '.join(_stepper.JOINT_TYPES)}"
            )
    return None


class PythonPhysics:
    """The step in numpy around ``pin.aba``; every plant.

    States are (B, nq) and (B, nv) arrays, one row per run, all on the same
    plant; the Coulomb sign is taken per stage or held per step. A batch of
    one is integrated on its row as plain vectors (``pin.aba`` directly),
    which spares the per-stage bookkeeping of a batch. The accelerations are
    :meth:`Plant.acceleration`'s, without its per-call checks (the loop
    checks states once per period); a test holds the two together.

    Args:
        plant: The true robot.
        log: The logs to read row k from and write row k + 1 into.
        step: Integration step h, in s.
        substeps: Fixed steps per control period, >= 1.
        integrator: ``"rk4"`` or ``"semi_implicit_euler"``.
        coulomb_sign: ``"per_stage"`` or ``"per_step"``.
    """

    def __init__(
        self,
        plant: Plant,
        log: BatchLog,
        step: float,
        substeps: int,
        integrator: Integrator,
        coulomb_sign: CoulombSign,
    ) -> None:
        runs = log.q.shape[1]
        self.log = log
        self.substeps = substeps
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

    def advance(self, k: int, t: float) -> float:
        """Integrate row k of the logs to row k + 1; see :class:`Physics`."""
        log = self.log
        tau = log.tau[k]
        if self.single:
            q, v, tau = log.q[k, 0], log.dq[k, 0], tau[0]
        else:
            q, v = log.q[k], log.dq[k]
        for i in range(self.substeps):
            q, v = self._step(t + i * self.h, q, v, tau)
        log.q[k + 1], log.dq[k + 1] = q, v
        return float(np.abs(log.dq[k + 1]).max())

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


class NativePhysics:
    """The same step compiled (``robust_ctrl._stepper``), one call per period.

    The C++ model is rebuilt from the plant's: joint types and axes, parent
    tree, placements, link inertias, armature and gravity; friction is the
    plant's. Where Pinocchio's ABA compiles alike here and in the ``pin``
    wheel (x86-64 without fused multiply-add) the engines agree bit for bit
    under sgn Coulomb friction; the smooth model's tanh is libm's here and
    numpy's there, which differ in the last bit now and then. Tests hold the
    engines together over whole runs.

    ``advance`` is the compiled ``Stepper.advance`` itself (one call per
    control period, substeps included); the stepper holds the logs.

    Args:
        plant: The true robot; see :func:`native_unsupported`.
        log: The logs to read row k from and write row k + 1 into.
        step: Integration step h, in s.
        substeps: Fixed steps per control period, >= 1.
        integrator: ``"rk4"`` or ``"semi_implicit_euler"``.
        coulomb_sign: ``"per_stage"`` or ``"per_step"``.
        threads: Threads a batch's runs are spread over (OpenMP); rows are
            independent, so the result does not depend on it. >= 1.

    Raises:
        ValueError: If the native engine cannot run this plant (says why).
    """

    def __init__(
        self,
        plant: Plant,
        log: BatchLog,
        step: float,
        substeps: int,
        integrator: Integrator,
        coulomb_sign: CoulombSign,
        threads: int = 1,
    ) -> None:
        reason = native_unsupported(plant)
        if reason is not None:
            raise ValueError(f"engine='native' cannot run this plant: {reason}")
        assert isinstance(plant.dynamics, RigidBodyDynamics)  # checked above
        model = plant.dynamics.model
        joints = range(1, model.njoints)
        models = [model.joints[j] for j in joints]
        friction = plant.friction
        self.stepper = _stepper.Stepper(
            kinds=[m.shortname() for m in models],
            parents=[int(model.parents[j]) for j in joints],
            axes=[_axis(m) for m in models],
            rotations=[model.jointPlacements[j].rotation for j in joints],
            translations=[model.jointPlacements[j].translation for j in joints],
            masses=[model.inertias[j].mass for j in joints],
            levers=[model.inertias[j].lever for j in joints],
            inertias=[model.inertias[j].inertia for j in joints],
            gravity_linear=model.gravity.linear,
            gravity_angular=model.gravity.angular,
            armature=np.asarray(model.armature, dtype=float),
            viscous=friction.viscous,
            coulomb=friction.coulomb,
            smoothing_velocity=(
                0.0 if friction.coulomb_model == "sign" else friction.smoothing_velocity
            ),
            rk4=integrator == "rk4",
            hold_sign=coulomb_sign == "per_step",
            euclidean=plant.dynamics.euclidean,
            step=step,
            substeps=substeps,
            threads=threads,
            log_q=log.q,
            log_dq=log.dq,
            log_tau=log.tau,
        )
        # the compiled method itself, not a Python wrapper: called every period
        self.advance = self.stepper.advance

    def aba(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        """Frictionless ABA of the rebuilt model, shape (nv,)."""
        return self.stepper.aba(q, dq, tau)


def _axis(joint) -> FloatArray:
    """A joint's axis where it has a free one, else a placeholder."""
    axis = getattr(joint.extract(), "axis", None)
    return np.zeros(3) if axis is None else np.asarray(axis, dtype=float)


def resolve_engine(plant: Plant, engine: Engine) -> Literal["native", "python"]:
    """The engine that ``engine`` stands for on ``plant``.

    Raises:
        ValueError: On an unknown engine, or ``"native"`` where it cannot run.
    """
    if engine not in ("auto", "native", "python"):
        raise ValueError(f"engine must be 'auto', 'native' or 'python', got {engine!r}")
    if engine == "python":
        return "python"
    reason = native_unsupported(plant)
    if reason is None:
        return "native"
    if engine == "native":
        raise ValueError(f"engine='native' cannot run this plant: {reason}")
    return "python"


def make_physics(
    plant: Plant,
    log: BatchLog,
    step: float,
    substeps: int,
    integrator: Integrator,
    coulomb_sign: CoulombSign,
    engine: Engine = "auto",
) -> Physics:
    """The engine for the batch of runs that ``log`` holds.

    Args:
        plant: The true robot.
        log: Instant-major logs of the batch; the engine writes its states.
        step: Integration step, in s.
        substeps: Fixed steps per control period, >= 1.
        integrator: ``"rk4"`` or ``"semi_implicit_euler"``.
        coulomb_sign: ``"per_stage"`` or ``"per_step"``.
        engine: ``"native"`` (compiled; an error if it cannot run the plant),
            ``"python"``, or ``"auto"``: native where it can, else Python.

    Raises:
        ValueError: On an unknown engine, or ``"native"`` where it cannot run.

    Warns:
        NativeEngineWarning: When ``"auto"`` falls back because the extension
            was not built (pip hides the build's own warning); falling back
            for a plant the native engine does not cover is by design.
    """
    if resolve_engine(plant, engine) == "native":
        runs = log.q.shape[1]
        threads = min(os.cpu_count() or 1, max(1, runs // NATIVE_RUNS_PER_THREAD))
        return NativePhysics(
            plant, log, step, substeps, integrator, coulomb_sign, threads
        )
    if engine == "auto" and _stepper is None:
        warnings.warn(
            f"{native_unsupported(plant)}; simulating on the Python engine, "
            "about 2x slower",
            NativeEngineWarning,
            stacklevel=3,
        )
    return PythonPhysics(plant, log, step, substeps, integrator, coulomb_sign)
