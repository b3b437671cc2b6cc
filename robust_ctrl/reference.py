"""Reference trajectories q_d(t), dq_d(t), ddq_d(t).

A reference on a model with ``nq != nv`` (continuous joints) is built on the
tangent space at an offset configuration: ``q_d(t) = integrate(q_o, x(t))``
with ``x(t)`` in R^nv, so ``dq_d = dx/dt`` and ``ddq_d = d2x/dt2`` exactly
for Pinocchio's one-dimensional joints (their exponential map is additive).
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from collections.abc import Iterable, Sequence
from typing import Literal, NamedTuple, cast

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from numpy.typing import ArrayLike

from robust_ctrl._validation import (
    FloatArray,
    as_positive,
    as_vector,
    check_type,
    floats,
)
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.limits import JointLimits
from robust_ctrl.log import SimulationLog
from robust_ctrl.metrics import settle_time_of, settled
from robust_ctrl.model import RobotModel
from robust_ctrl.task_space import (
    IK_TOLERANCE,
    SINGULAR_RATIO,
    CirclePath,
    FrameTask,
    LinePath,
    TaskPath,
    WaypointPath,
    frame_positions,
)
from robust_ctrl.units import dof_units


class ReferencePoint(NamedTuple):
    """The desired state at one instant (an immutable record).

    Attributes:
        q: Desired configuration q_d, shape (nq,).
        dq: Desired velocity dq_d, shape (nv,).
        ddq: Desired acceleration ddq_d, shape (nv,).
    """

    q: FloatArray
    dq: FloatArray
    ddq: FloatArray


class Reference(ABC):
    """A trajectory in the configuration space of one model.

    Args:
        origin: Offset configuration q_o, shape (nq,).
        model: Pinocchio model, needed when ``nq != nv``; None for a
            Euclidean configuration space (``nq == nv``).
    """

    def __init__(self, origin: ArrayLike, nv: int, model: pin.Model | None = None):
        origin = floats("origin", origin, "shape (nq,)")
        if model is not None and model.nv != nv:
            raise ConfigurationError(
                f"reference has nv = {nv}, model has nv = {model.nv}"
            )
        if model is None and origin.ndim == 1 and origin.shape[0] > nv:
            raise ConfigurationError(
                f"origin has {origin.shape[0]} entries for {nv} velocities: a model "
                "is needed for a reference with nq != nv (pass model=)"
            )
        nq = model.nq if model is not None else nv
        self.origin = as_vector("origin", origin, nq)
        self.model = model
        self.nq = nq
        self.nv = nv

    @abstractmethod
    def tangent(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Offset x(t) from the origin and its two derivatives, each (nv,)."""

    def _configuration(self, x: FloatArray) -> FloatArray:
        if self.model is None:
            return self.origin + x
        return pin.integrate(self.model, self.origin, x)

    def tangent_many(self, times: FloatArray):
        """:meth:`tangent` at each time, arrays (T, nv); subclasses vectorise it."""
        rows = [self.tangent(float(t)) for t in times]
        return tuple(np.array([row[i] for row in rows]) for i in range(3))

    def sample_many(
        self, times: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """q_d (T, nq), dq_d (T, nv) and ddq_d (T, nv) at times of shape (T,).

        Raises:
            ValueError: If the trajectory is not finite somewhere.
        """
        x, dx, ddx = self.tangent_many(np.asarray(times, dtype=float))
        q = (
            self.origin + x
            if self.model is None
            else np.array([self._configuration(row) for row in x])
        )
        for name, values in (("q", q), ("dq", dx), ("ddq", ddx)):
            if not np.all(np.isfinite(values)):
                k = int(np.flatnonzero(~np.all(np.isfinite(values), axis=1))[0])
                raise ConfigurationError(
                    f"reference {name} is not finite at t = {times[k]} s"
                )
        return q, dx, ddx

    def sample(self, t: float) -> ReferencePoint:
        """Evaluate the reference at time ``t`` (s).

        Raises:
            ValueError: If the trajectory evaluates to NaN or inf.
        """
        x, dx, ddx = self.tangent(t)
        q = self._configuration(x)
        if not (
            np.all(np.isfinite(q))
            and np.all(np.isfinite(dx))
            and np.all(np.isfinite(ddx))
        ):
            raise ConfigurationError(f"reference is not finite at t = {t} s")
        return ReferencePoint(q, dx, ddx)


#: The per-joint waveforms of :class:`Sinusoid`.
Waveform = Literal["sin", "cos"]
WAVEFORMS: tuple[Waveform, ...] = ("sin", "cos")


class Sinusoid(Reference):
    """``q_d = q_o ⊕ a ⊙ f(w t + phi)``, f = sin or cos per joint (eq. 67-70).

    ``waveform="cos"`` states a cosine exactly: ``a cos(w t + phi)`` with
    derivatives ``-a w sin(w t + phi)`` and ``-a w^2 cos(w t + phi)``. Writing
    it as ``sin(w t + phi + pi / 2)`` gives the position to rounding but a
    velocity ``a w cos(pi / 2) = 6.1e-17 a w`` where it should be 0, and
    ``sgn`` of that velocity (Coulomb friction, SMC's nominal friction) is a
    full 1 instead of 0. Zeros come out as +0.0, never -0.0.

    Args:
        offset: q_o, shape (nq,).
        amplitude: a, shape (nv,), in rad (m for prismatic joints).
        frequency: w, shape (nv,) or scalar, in rad / s.
        phase: phi, shape (nv,) or scalar, in rad.
        model: Needed when ``nq != nv``.
        waveform: f, ``"sin"`` or ``"cos"``: one for every joint, or a
            sequence of nv of them (the paper's reference is
            ``("sin", "cos", "cos", "cos")``).

    Raises:
        ValueError: On a wrong shape, a non-finite entry, or a waveform that
            is not ``"sin"`` or ``"cos"``.
    """

    def __init__(
        self,
        offset: ArrayLike,
        amplitude: ArrayLike,
        frequency: ArrayLike = 1.0,
        phase: ArrayLike = 0.0,
        model: pin.Model | None = None,
        *,
        waveform: Waveform | Sequence[Waveform] = "sin",
    ) -> None:
        amplitude = floats("amplitude", amplitude, "shape (nv,)")
        nv = amplitude.shape[0] if amplitude.ndim == 1 else -1
        if nv < 0:
            raise ConfigurationError(
                f"amplitude must be a vector, got shape {amplitude.shape}"
            )
        super().__init__(floats("offset", offset, "shape (nq,)"), nv, model)
        self.amplitude = as_vector("amplitude", amplitude, nv)
        self.frequency = as_vector(
            "frequency",
            np.broadcast_to(frequency, (nv,)) if np.ndim(frequency) == 0 else frequency,
            nv,
        )
        self.phase = as_vector(
            "phase", np.broadcast_to(phase, (nv,)) if np.ndim(phase) == 0 else phase, nv
        )
        self.waveform = _waveforms(waveform, nv)
        self._cosine = np.array([f == "cos" for f in self.waveform])

    def _evaluate(self, angle: FloatArray):
        """x, dx, ddx at angles w t + phi of shape (..., nv): one formula for both."""
        s, c = np.sin(angle), np.cos(angle)
        f = np.where(self._cosine, c, s)  # f(angle)
        slope = np.where(self._cosine, -s, c)  # f'(angle)
        w = self.frequency
        # + 0.0 turns a -0.0 (e.g. -a w sin 0) into +0.0 (IEEE 754)
        return (
            self.amplitude * f + 0.0,
            self.amplitude * w * slope + 0.0,
            -self.amplitude * w * w * f + 0.0,
        )

    def tangent(self, t: float):
        """``a f(w t + phi)`` and its two derivatives, each (nv,)."""
        return self._evaluate(self.frequency * t + self.phase)

    def tangent_many(self, times: FloatArray):
        """Vectorised :meth:`tangent`, arrays (T, nv), equal to it bit for bit."""
        return self._evaluate(np.outer(times, self.frequency) + self.phase)


def _waveforms(waveform: object, nv: int) -> tuple[Waveform, ...]:
    """``waveform`` as a tuple of nv entries of :data:`WAVEFORMS`.

    Raises:
        ValueError: If ``waveform`` is neither one of :data:`WAVEFORMS` nor a
            sequence of nv of them.
    """
    if isinstance(waveform, str):
        entries: list[object] = [waveform] * nv
    elif isinstance(waveform, Iterable):
        entries = list(waveform)
    else:
        raise ConfigurationError(
            f"waveform must be 'sin', 'cos' or a sequence of {nv} of them, "
            f"got {waveform!r}"
        )
    if len(entries) != nv:
        raise ConfigurationError(
            f"waveform must have {nv} entries (one per joint), got {len(entries)}"
        )
    checked: list[Waveform] = []
    for index, entry in enumerate(entries):
        if entry not in WAVEFORMS:
            raise ConfigurationError(
                "waveform must be 'sin' or 'cos' in every entry, "
                f"got {entry!r} at index {index}"
            )
        checked.append("cos" if entry == "cos" else "sin")
    return tuple(checked)


#: What :func:`default_reference` takes as its centre: None (the middle of
#: each joint's range), a named pose of the model, or a configuration (nq,).
Center = str | ArrayLike | None


def named_poses(model: pin.Model | RobotModel) -> dict[str, FloatArray]:
    """The reference configurations a model carries, by name, each (nq,).

    example-robot-data's loader reads them from the robot's SRDF (e.g.
    ``"home"``, ``"arm_up"``, ``"standing"``) into
    ``model.referenceConfigurations``; locking joints keeps them, reduced.

    Args:
        model: The robot: a :class:`~robust_ctrl.model.RobotModel` or its
            Pinocchio model.

    Returns:
        Name -> configuration, for those of the model's size (nq,).
    """
    if isinstance(model, RobotModel):
        model = model.model
    check_type("model", model, pin.Model, "RobotModel or a pinocchio.Model")
    # the binding's map iterates over entries with .key() and .data()
    poses = {
        str(entry.key()): np.array(entry.data(), dtype=float)
        for entry in model.referenceConfigurations
    }
    return {name: q for name, q in poses.items() if q.shape == (model.nq,)}


def _center(model: pin.Model, center: Center) -> FloatArray:
    """The configuration (nq,) ``center`` names or gives, checked."""
    if isinstance(center, str):
        poses = named_poses(model)
        if center not in poses:
            known = ", ".join(sorted(poses)) or "none"
            raise ConfigurationError(
                f"center: the model has no pose {center!r} (its named poses: "
                f"{known}); give a configuration of shape ({model.nq},)"
            )
        return poses[center]
    q = as_vector("center", center, model.nq)
    if not pin.isNormalized(model, q, 1e-9):
        raise ConfigurationError(
            "center is not normalized (a quaternion or a unit complex of a "
            "joint does not have norm 1)"
        )
    return q


def default_reference(
    model: pin.Model | RobotModel,
    amplitude: ArrayLike = 0.1,
    frequency: float = 1.0,
    *,
    center: Center = None,
) -> Sinusoid:
    """The paper's sinusoid generalised to any fixed-base model.

    Joint 1 follows ``a sin(w t)``, the others ``a cos(w t)`` (as eq. 67-70)
    around ``center``: by default the middle of each joint's range where the
    range is finite and narrower than 4 pi, the neutral configuration
    otherwise (continuous joints). A scalar amplitude shrinks to a quarter
    of a narrow range; a per-joint one is taken as given.

    Args:
        model: The robot: a :class:`~robust_ctrl.model.RobotModel` or its
            Pinocchio model.
        amplitude: a, in rad (m for prismatic joints); > 0: a scalar or
            shape (nv,).
        frequency: w, in rad / s; > 0.
        center: Where the motion is centred: None (as above), the name of a
            pose the model carries (:func:`named_poses`), or a configuration
            of shape (nq,).

    Returns:
        The reference.

    Raises:
        TypeError: If ``model`` is neither.
        ConfigurationError: On a model without a moving joint, an
            amplitude that is not > 0 of shape (nv,), an unknown pose name,
            or a centre of the wrong shape.
    """
    if isinstance(model, RobotModel):
        model = model.model
    check_type("model", model, pin.Model, "RobotModel or a pinocchio.Model")
    if model.nv == 0:
        raise ConfigurationError(
            f"model {model.name!r} has no moving joint (nv = 0): a reference "
            "needs at least one"
        )
    frequency = as_positive("frequency", frequency)
    per_joint = np.ndim(amplitude) > 0
    if per_joint:
        amplitudes = as_vector("amplitude", amplitude, model.nv)
        if not np.all(amplitudes > 0.0):
            raise ConfigurationError(
                f"amplitude must be > 0 on every joint, got {amplitudes}"
            )
    else:
        amplitudes = np.full(model.nv, as_positive("amplitude", cast(float, amplitude)))
    origin = pin.neutral(model) if center is None else _center(model, center)
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq != joint.nv:
            continue
        for k in range(joint.nq):
            lo = model.lowerPositionLimit[joint.idx_q + k]
            up = model.upperPositionLimit[joint.idx_q + k]
            if np.isfinite(lo) and np.isfinite(up) and 0.0 < up - lo < 4.0 * np.pi:
                if center is None:
                    origin[joint.idx_q + k] = 0.5 * (lo + up)
                if not per_joint:
                    amplitudes[joint.idx_v + k] = min(
                        amplitudes[joint.idx_v + k], 0.25 * (up - lo)
                    )
    waveform: list[Waveform] = ["cos"] * model.nv
    waveform[0] = "sin"
    return Sinusoid(
        origin,
        amplitudes,
        frequency,
        0.0,
        model if model.nq != model.nv else None,
        waveform=waveform,
    )


class Quintic(Reference):
    """Point-to-point move with a quintic time law (zero end velocity and acceleration).

    Args:
        start: Initial configuration, shape (nq,).
        goal: Final configuration, shape (nq,).
        duration: Move time, in s; > 0. The reference holds ``goal`` afterwards.
        model: Needed when ``nq != nv``.
    """

    def __init__(
        self,
        start: ArrayLike,
        goal: ArrayLike,
        duration: float,
        model: pin.Model | None = None,
    ) -> None:
        start = floats("start", start, "shape (nq,)")
        if start.ndim != 1:
            raise ConfigurationError(f"start must be a vector, got shape {start.shape}")
        nv = model.nv if model is not None else start.shape[0]
        super().__init__(start, nv, model)
        goal = as_vector("goal", goal, self.nq)
        self.duration = as_positive("duration", duration)
        self.displacement = (
            goal - self.origin
            if model is None
            else pin.difference(model, self.origin, goal)
        )

    def tangent(self, t: float):
        """s(t) times the displacement, s = 10 u^3 - 15 u^4 + 6 u^5."""
        T = self.duration
        u = min(max(t / T, 0.0), 1.0)
        s = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
        ds = 30.0 * u * u * (1.0 - u) ** 2 / T
        dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / T**2
        return s * self.displacement, ds * self.displacement, dds * self.displacement


class SampledTrajectory(Reference):
    """A natural cubic spline through sampled configurations.

    q, dq, ddq come from one C2 piecewise cubic, so they are consistent; its
    second derivative is zero at the first and last samples (the natural end
    conditions). Before the first time the reference is the spline at the
    first time; after the last time it holds the last sample at rest.

    Args:
        times: Strictly increasing sample times, shape (T,), T >= 2, in s.
        positions: Configurations, shape (T, nq).
        model: Needed when ``nq != nv``; samples are then taken relative to
            the first one with ``pin.difference``.

    Raises:
        ValueError: If ``times`` is not finite and strictly increasing with
            T >= 2, or ``positions`` is not finite of shape (T, nq).
    """

    def __init__(
        self, times: ArrayLike, positions: ArrayLike, model: pin.Model | None = None
    ) -> None:
        # scipy costs a quarter second to import: only a sampled reference needs it
        from scipy.interpolate import CubicSpline

        times = floats("times", times, "shape (T,)")
        positions = floats("positions", positions, "shape (T, nq)")
        if times.ndim != 1 or times.shape[0] < 2:
            raise ConfigurationError(
                f"times must have shape (T,), T >= 2, got {times.shape}"
            )
        if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0.0):
            raise ConfigurationError("times must be finite and strictly increasing")
        nq = model.nq if model is not None else positions.shape[-1]
        if positions.shape != (times.shape[0], nq):
            raise ConfigurationError(
                f"positions must have shape ({times.shape[0]}, {nq}), "
                f"got {positions.shape}"
            )
        nv = model.nv if model is not None else nq
        super().__init__(positions[0], nv, model)
        if model is None:
            offsets = positions - positions[0]
        else:
            offsets = np.array(
                [pin.difference(model, positions[0], p) for p in positions]
            )
        if not np.all(np.isfinite(offsets)):
            raise ConfigurationError("positions must be finite")
        self.times = times
        self.offsets = offsets
        spline = CubicSpline(times, offsets, axis=0, bc_type="natural")
        # power-basis coefficients per interval, each (T - 1, nv): the value
        # on [t_i, t_i+1] is c3 u^3 + c2 u^2 + c1 u + c0 with u = t - t_i
        self._c3, self._c2, self._c1, self._c0 = spline.c

    def _evaluate(
        self, i: int | npt.NDArray[np.intp], u: float | FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """x, dx, ddx on intervals i at u = t - t_i: one formula for one or many."""
        c3, c2, c1, c0 = self._c3[i], self._c2[i], self._c1[i], self._c0[i]
        return (
            ((c3 * u + c2) * u + c1) * u + c0,
            (3.0 * c3 * u + 2.0 * c2) * u + c1,
            6.0 * c3 * u + 2.0 * c2,
        )

    def tangent(self, t: float):
        """Spline value and derivatives at t, clamped to the sampled span."""
        knots = self.times
        if t >= knots[-1]:
            return self.offsets[-1].copy(), np.zeros(self.nv), np.zeros(self.nv)
        t = max(t, knots[0])
        i = int(np.searchsorted(knots, t, side="right")) - 1
        return self._evaluate(i, t - knots[i])

    def tangent_many(self, times: FloatArray):
        """Vectorised :meth:`tangent`, arrays (T, nv), equal to it bit for bit."""
        times = np.asarray(times, dtype=float)
        knots = self.times
        clamped = np.maximum(times, knots[0])
        # times at or after the last knot are overwritten below: any interval
        i = np.minimum(
            np.searchsorted(knots, clamped, side="right") - 1, len(knots) - 2
        )
        x, dx, ddx = self._evaluate(i, (clamped - knots[i])[:, None])
        after = times >= knots[-1]
        x[after] = self.offsets[-1]
        dx[after] = 0.0
        ddx[after] = 0.0
        return x, dx, ddx


#: Time between the knots a task-space reference solves its inverse
#: kinematics at, in s; between knots q is a quintic Hermite polynomial
#: (error O(h^6): far below 1e-9 m at 5 ms on a 0.5 Hz circle).
KNOT_SPACING = 5e-3
#: Largest distance of the frame from its path between knots, in m; beyond
#: it the knots are too far apart for the path.
INTERPOLATION_TOLERANCE = 1e-9


class TaskSpaceReference(Reference):
    """A path of a frame turned into a joint trajectory by inverse kinematics.

    The inverse kinematics is Pinocchio's frame Jacobian with Newton steps,
    made square by a posture held at ``pose`` (the extended Jacobian, see
    :mod:`robust_ctrl.task_space`), so q is a function of the path alone and
    its velocity and acceleration are exact derivatives: at each knot (every
    ``knot_spacing`` s) q is solved to 1e-13, ``dq = J_a^-1 [dp_d; 0]``,
    ``ddq = J_a^-1 ([ddp_d; 0] - [J' dq; 0])``; between knots q follows the
    quintic Hermite polynomial of those three, so q, dq, ddq are one C2
    function. Pinocchio rather than ``pin-pink``: a reference needs exact
    equality tasks, not a QP's inequalities, and adds no dependency.

    A periodic path (a circle) is solved over one period and repeats; any
    other rests at its end afterwards and at its start before t = 0.
    Build one with :meth:`circle`, :meth:`line` or :meth:`waypoints`.

    Args:
        robot: The robot (fixed base, one-dimensional joints).
        frame: Name of the frame that follows the path (e.g. ``"tool0"``).
        path: The frame's desired position over time.
        pose: Reference pose q_ref, shape (nq,): the first Newton guess and
            the posture the redundant directions keep;
            :func:`default_reference`'s centre when None.
        orientation: Hold the frame's orientation at the one it has at
            ``pose`` (needs nv >= 6); free when False.
        knot_spacing: Time between knots, in s; > 0.

    Attributes:
        robot: The robot, kinematics and dynamics only (no meshes).
        task: The frame's inverse kinematics (:class:`FrameTask`).
        path: The path.
        knots: Knot times, shape (K,), in s.
        interpolation_error: Largest distance of the frame from the path
            midway between knots, in m.

    Raises:
        ConfigurationError: If the frame or pose is unusable (singular,
            wrong shape), the inverse kinematics does not converge or meets
            a singularity along the path (when, and how far), the joint path
            of a periodic path does not close, or the reference leaves a
            joint's position or velocity limit (which joint, when, by how
            much).
    """

    def __init__(
        self,
        robot: RobotModel,
        frame: str,
        path: TaskPath,
        *,
        pose: ArrayLike | None = None,
        orientation: bool = False,
        knot_spacing: float = KNOT_SPACING,
    ) -> None:
        check_type("robot", robot, RobotModel, "robust_ctrl.RobotModel")
        check_type("path", path, TaskPath, "robust_ctrl.task_space.TaskPath")
        pose = _pose(robot, pose)
        # kinematics only: meshes would make every pickle to a campaign
        # worker heavy (a UR5's are 187 MB)
        robot = dataclasses.replace(robot, visual_model=None, collision_model=None)
        model = robot.model
        spacing = as_positive("knot_spacing", knot_spacing)
        self.task = FrameTask.at_pose(robot, frame, pose, bool(orientation))
        self.path = path
        self.robot = robot
        count = max(2, math.ceil(path.duration / spacing))
        knots = np.linspace(0.0, path.duration, count + 1)
        q, dq, ddq = self._solve(knots)
        if path.periodic:
            gap = float(np.max(np.abs(pin.difference(model, q[0], q[-1]))))
            if gap > 1e-9:
                raise ConfigurationError(
                    f"the joint path of {path.describe()} does not close after one "
                    f"period (joints {gap:.3g} rad apart): the posture held at pose "
                    "does not fix the arm's branch; pass another pose="
                )
            q[-1], dq[-1], ddq[-1] = q[0], dq[0], ddq[0]
        _check_limits(robot, knots, q, dq)
        super().__init__(q[0], model.nv, model if model.nq != model.nv else None)
        offsets = np.array([pin.difference(model, q[0], row) for row in q])
        self.knots = knots
        self._spacing = float(knots[1] - knots[0])
        self._coefficients = _quintic_hermite(offsets, dq, ddq, self._spacing)
        middle = 0.5 * (knots[:-1] + knots[1:])
        self.interpolation_error = float(np.max(self.task_error(middle)))
        if self.interpolation_error > INTERPOLATION_TOLERANCE:
            raise ConfigurationError(
                f"knot_spacing = {spacing:g} s leaves the frame "
                f"{self.interpolation_error:.3g} m off its path between knots "
                f"(more than {INTERPOLATION_TOLERANCE:g} m): pass a smaller one"
            )

    def _solve(self, knots: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The knots' q (K, nq), dq (K, nv) and ddq (K, nv), warm-started."""
        task, model = self.task, self.robot.model
        positions, velocities, accelerations = self.path.evaluate(knots)
        q = np.empty((len(knots), model.nq))
        dq = np.empty((len(knots), model.nv))
        ddq = np.empty((len(knots), model.nv))
        guess = task.pose
        for k, t in enumerate(knots):
            q[k], residual = task.solve(positions[k], guess)
            if not residual < IK_TOLERANCE * 100.0:
                raise ConfigurationError(
                    f"inverse kinematics of frame {task.frame!r} did not converge at "
                    f"t = {t:.4g} s (residual {residual:.3g} m) on the "
                    f"{self.path.describe()}: the path leaves the arm's reach "
                    "from this pose; pass another pose= or a smaller path"
                )
            dq[k], ddq[k], ratio = task.rates(q[k], velocities[k], accelerations[k])
            if ratio < SINGULAR_RATIO:
                raise ConfigurationError(
                    f"frame {task.frame!r} nears a singularity at t = {t:.4g} s "
                    f"(singular value ratio {ratio:.3g}) on the "
                    f"{self.path.describe()}: pass another pose= or a smaller path"
                )
            if k + 1 < len(knots):
                # a second-order prediction: Newton then needs one or two steps
                h = knots[k + 1] - t
                guess = pin.integrate(model, q[k], dq[k] * h + 0.5 * ddq[k] * h * h)
        return q, dq, ddq

    @classmethod
    def circle(
        cls,
        robot: RobotModel,
        frame: str,
        radius: float = 0.1,
        frequency: float = 1.0,
        center: ArrayLike | None = None,
        normal: ArrayLike = (0.0, 0.0, 1.0),
        *,
        phase: float = 0.0,
        pose: ArrayLike | None = None,
        orientation: bool = False,
        knot_spacing: float = KNOT_SPACING,
    ) -> TaskSpaceReference:
        """The frame on a circle, one turn every 2 pi / ``frequency`` s.

        ``p_d = c + r (cos(w t + phi) u + sin(w t + phi) v)`` with u the world
        x axis projected on the circle's plane (y when ``normal`` is along
        x) and v = n x u.

        Args:
            robot: The robot.
            frame: The frame that draws the circle.
            radius: r, in m; > 0.
            frequency: w, in rad / s (pi rad / s is 0.5 Hz); > 0.
            center: c, shape (3,), in m, in the world frame; where the frame
                is at ``pose`` when None.
            normal: The circle's plane normal, shape (3,).
            phase: phi, in rad.
            pose: See the class; :func:`default_reference`'s centre when None.
            orientation: See the class.
            knot_spacing: See the class.
        """
        pose = _pose(robot, pose)
        if center is None:
            center = frame_positions(robot, frame, pose[None])[0]
        path = CirclePath(center, radius, frequency, normal, phase)
        return cls(
            robot,
            frame,
            path,
            pose=pose,
            orientation=orientation,
            knot_spacing=knot_spacing,
        )

    @classmethod
    def line(
        cls,
        robot: RobotModel,
        frame: str,
        end: ArrayLike | None = None,
        *,
        displacement: ArrayLike | None = None,
        start: ArrayLike | None = None,
        duration: float = 1.0,
        pose: ArrayLike | None = None,
        orientation: bool = False,
        knot_spacing: float = KNOT_SPACING,
    ) -> TaskSpaceReference:
        """The frame on a straight line, at rest at both ends (quintic time law).

        Args:
            robot: The robot.
            frame: The frame that moves.
            end: Last position, shape (3,), in m; or give ``displacement``.
            displacement: end - start, shape (3,), in m.
            start: First position, shape (3,), in m; where the frame is at
                ``pose`` when None.
            duration: Move time, in s; > 0.
            pose: See the class.
            orientation: See the class.
            knot_spacing: See the class.

        Raises:
            ConfigurationError: Unless exactly one of ``end`` and
                ``displacement`` is given.
        """
        if (end is None) == (displacement is None):
            raise ConfigurationError("give exactly one of end and displacement")
        pose = _pose(robot, pose)
        first = (
            frame_positions(robot, frame, pose[None])[0]
            if start is None
            else as_vector("start", start, 3)
        )
        last = (
            first + as_vector("displacement", displacement, 3)
            if end is None
            else as_vector("end", end, 3)
        )
        return cls(
            robot,
            frame,
            LinePath(first, last, duration),
            pose=pose,
            orientation=orientation,
            knot_spacing=knot_spacing,
        )

    @classmethod
    def waypoints(
        cls,
        robot: RobotModel,
        frame: str,
        points: ArrayLike,
        times: ArrayLike,
        *,
        pose: ArrayLike | None = None,
        orientation: bool = False,
        knot_spacing: float = KNOT_SPACING,
    ) -> TaskSpaceReference:
        """The frame through ``points`` at ``times`` (a C2 spline, at rest at the ends).

        Args:
            robot: The robot.
            frame: The frame that moves.
            points: Positions, shape (N, 3), N >= 2, in m.
            times: Strictly increasing times, shape (N,), >= 0, in s.
            pose: See the class.
            orientation: See the class.
            knot_spacing: See the class.
        """
        return cls(
            robot,
            frame,
            WaypointPath(points, times),
            pose=pose,
            orientation=orientation,
            knot_spacing=knot_spacing,
        )

    def tangent(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Offset from q(0) and its two derivatives at ``t``, each (nv,)."""
        x, dx, ddx = self.tangent_many(np.array([float(t)]))
        return x[0], dx[0], ddx[0]

    def tangent_many(
        self, times: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Offsets, velocities and accelerations at times (T,), each (T, nv)."""
        times = np.asarray(times, dtype=float)
        duration = self.path.duration
        if self.path.periodic:
            local = np.mod(times, duration)
        else:
            local = np.clip(times, 0.0, duration)
        h = self._spacing
        i = np.clip((local // h).astype(np.intp), 0, len(self.knots) - 2)
        u = (local - self.knots[i])[:, None]
        c = [coefficient[i] for coefficient in self._coefficients]
        x = c[0] + u * (c[1] + u * (c[2] + u * (c[3] + u * (c[4] + u * c[5]))))
        dx = c[1] + u * (
            2.0 * c[2] + u * (3.0 * c[3] + u * (4.0 * c[4] + u * 5.0 * c[5]))
        )
        ddx = 2.0 * c[2] + u * (6.0 * c[3] + u * (12.0 * c[4] + u * 20.0 * c[5]))
        if not self.path.periodic:
            # at rest outside the path's span
            resting = (times < 0.0) | (times > duration)
            dx[resting] = 0.0
            ddx[resting] = 0.0
        return x, dx, ddx

    def frame_positions(self, q: ArrayLike) -> FloatArray:
        """Where the frame is at configurations (T, nq): shape (T, 3), in m."""
        return frame_positions(self.robot, self.task.frame, q)

    def task_error(self, times: ArrayLike, q: ArrayLike | None = None) -> FloatArray:
        """Distance of the frame from its path, in m, shape (T,).

        Args:
            times: Times, shape (T,), in s.
            q: Configurations there, shape (T, nq) (e.g. a run's ``log.q``);
                this reference's own when None.
        """
        times = floats("times", times, "shape (T,)").reshape(-1)
        if q is None:
            q = self.sample_many(times)[0]
        desired = self.path.evaluate(
            np.mod(times, self.path.duration) if self.path.periodic else times
        )[0]
        return np.linalg.norm(self.frame_positions(q) - desired, axis=1)

    def settled_task_error(self, log: SimulationLog) -> float:
        """Largest distance of the frame from its path once settled, in m.

        The task-space twin of ``log.metrics().settled_max_error`` (rad per
        joint): the same settle time (the log's, or half the run).

        Args:
            log: A recorded run of this reference (``record="full"``).
        """
        check_type("log", log, SimulationLog, "robust_ctrl.SimulationLog")
        after = settled(log.t, settle_time_of(log.t_end, log.settle_time))
        return float(np.max(self.task_error(log.t[after], log.q[after])))


def _pose(robot: RobotModel, pose: ArrayLike | None) -> FloatArray:
    """The reference pose, shape (nq,): default_reference's centre when None."""
    check_type("robot", robot, RobotModel, "robust_ctrl.RobotModel")
    if pose is None:
        return default_reference(robot).origin.copy()
    return as_vector("pose", pose, robot.nq)


def _quintic_hermite(
    x: FloatArray, v: FloatArray, a: FloatArray, h: float
) -> tuple[FloatArray, ...]:
    """Power-basis coefficients c0..c5, each (K - 1, nv), of the quintic per interval.

    On [t_i, t_i + h] the polynomial in u = t - t_i takes x, v, a at both
    ends: c0 = x_i, c1 = v_i, c2 = a_i / 2, and c3..c5 solve the three end
    conditions.
    """
    x0, x1, v0, v1, a0, a1 = x[:-1], x[1:], v[:-1], v[1:], a[:-1], a[1:]
    gap = x1 - x0 - v0 * h - 0.5 * a0 * h * h
    slope = (v1 - v0 - a0 * h) * h
    bend = (a1 - a0) * h * h
    return (
        x0,
        v0,
        0.5 * a0,
        (10.0 * gap - 4.0 * slope + 0.5 * bend) / h**3,
        (-15.0 * gap + 7.0 * slope - bend) / h**4,
        (6.0 * gap - 3.0 * slope + 0.5 * bend) / h**5,
    )


def _check_limits(
    robot: RobotModel, times: FloatArray, q: FloatArray, dq: FloatArray
) -> None:
    """Refuse a joint path past a position or velocity limit (which joint, when)."""
    limits = JointLimits.from_model(robot.model)
    for kind, excess, values, low, high in (
        ("position", limits.position_excess(q), None, limits.lower, limits.upper),
        ("velocity", limits.velocity_excess(dq), dq, -limits.velocity, limits.velocity),
    ):
        if not np.any(excess > 0.0):
            continue
        k, j = np.unravel_index(int(np.argmax(excess > 0.0)), excess.shape)
        value = q[k, limits.position_index[j]] if values is None else values[k, j]
        joint = dof_units(robot.model)[j]  # m and m/s on a prismatic joint
        unit = joint.position if kind == "position" else joint.velocity
        raise ConfigurationError(
            f"the task-space reference leaves joint {robot.dof_names[j]!r}'s "
            f"{kind} limits [{low[j]:.4g}, {high[j]:.4g}] {unit} at t = "
            f"{times[k]:.4g} s ({value:.4g} {unit}; worst excess "
            f"{float(excess[:, j].max()):.3g}): move the path, slow it, or pass "
            "another pose="
        )
