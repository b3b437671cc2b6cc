"""Task-space paths of a frame and the joint motion that follows them.

A :class:`TaskPath` gives a frame's desired position p_d(t) and its two
derivatives (a circle, a straight line, a spline through waypoints); the
orientation is either free or held at the one the frame has at a reference
pose. :class:`FrameTask` turns a path into joint positions, velocities and
accelerations with Pinocchio's own kinematics (no extra dependency such as
``pin-pink``, whose QP solvers a fixed-rate reference does not need):

* the task is made square by the *extended Jacobian* of Baillieul (1985):
  the r = nv - m redundant directions are held where the reference pose
  puts them, ``N^T (q - q_ref) = 0`` with N (nv, r) an orthonormal basis of
  the task Jacobian's null space at q_ref. This is the posture task of a
  redundant arm (Panda), and it makes q a function of p_d alone, so the
  velocity and acceleration are exact derivatives, not a damped estimate;
* q solves the square system by Newton steps on the frame's position error
  and ``pin.log3`` orientation error (frame Jacobian, warm-started);
* ``dq = J_a^-1 [dp_d; 0]`` and ``ddq = J_a^-1 ([ddp_d; 0] - [J' dq; 0])``
  with J' dq the frame's classical acceleration at zero ddq
  (``pin.getFrameClassicalAcceleration``).

The joints must be one-dimensional (revolute, prismatic, continuous), whose
exponential map is additive, so ``q - q_ref`` is a tangent vector whose time
derivative is dq.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from robust_ctrl._validation import (
    FloatArray,
    as_finite,
    as_positive,
    as_vector,
    check_type,
    floats,
)
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.log import SimulationLog
from robust_ctrl.model import RobotModel

#: Newton stops when the task residual is below this, in m (rad for the
#: orientation and the posture rows).
IK_TOLERANCE = 1e-13
#: Most Newton steps per solve.
IK_ITERATIONS = 50
#: Largest Newton step, in rad (m): keeps a far first guess on its branch.
IK_STEP = 0.5
#: Smallest singular value of the extended Jacobian over its largest below
#: which the arm is called singular.
SINGULAR_RATIO = 1e-6

#: A path's value, velocity and acceleration at times (T,), each (T, 3).
PathSample = tuple[FloatArray, FloatArray, FloatArray]


class TaskPath(ABC):
    """A desired frame position over time (plain data: it pickles to workers).

    Attributes:
        duration: Time the path takes, in s: its period when ``periodic``,
            else the time after which it rests at its end.
        periodic: Whether it repeats with period ``duration``.
    """

    duration: float
    periodic: bool

    @abstractmethod
    def evaluate(self, times: FloatArray) -> PathSample:
        """The path at times (T,): p_d, dp_d, ddp_d, each (T, 3), in m, m/s, m/s^2."""

    @abstractmethod
    def describe(self) -> str:
        """What the path is, in one line (for messages and reports)."""


def _unit(name: str, value: ArrayLike) -> FloatArray:
    vector = as_vector(name, value, 3)
    norm = float(np.linalg.norm(vector))
    if not norm > 0.0:
        raise ConfigurationError(f"{name} must be a non-zero 3-vector, got {vector}")
    return vector / norm


class CirclePath(TaskPath):
    """``p_d = c + r (cos(w t + phi) u + sin(w t + phi) v)``, one turn per 2 pi / w.

    u is the world x axis projected on the plane of ``normal`` (the y axis
    when the normal is along x), v = n x u, so the frame turns
    counter-clockwise seen from the tip of the normal.

    Args:
        center: c, shape (3,), in m.
        radius: r, in m; > 0.
        frequency: w, in rad / s; > 0.
        normal: n, shape (3,), the plane's normal (normalised here).
        phase: phi, in rad.
    """

    periodic = True

    def __init__(
        self,
        center: ArrayLike,
        radius: float,
        frequency: float,
        normal: ArrayLike = (0.0, 0.0, 1.0),
        phase: float = 0.0,
    ) -> None:
        self.center = as_vector("center", center, 3)
        self.radius = as_positive("radius", radius)
        self.frequency = as_positive("frequency", frequency)
        self.normal = _unit("normal", normal)
        self.phase = as_finite("phase", phase)
        n = self.normal
        axis = np.eye(3)[0] if abs(n[0]) < 0.9 else np.eye(3)[1]
        u = axis - n * (axis @ n)
        self.u = u / np.linalg.norm(u)
        self.v = np.cross(n, self.u)
        self.duration = 2.0 * math.pi / self.frequency

    def evaluate(self, times: FloatArray) -> PathSample:
        """The circle and its two derivatives at times (T,), each (T, 3)."""
        w, r = self.frequency, self.radius
        angle = w * np.asarray(times, dtype=float)[:, None] + self.phase
        c, s = np.cos(angle), np.sin(angle)
        return (
            self.center + r * (c * self.u + s * self.v),
            r * w * (-s * self.u + c * self.v),
            -r * w * w * (c * self.u + s * self.v),
        )

    def describe(self) -> str:
        """Radius, frequency, centre and normal."""
        return (
            f"circle of radius {self.radius:g} m at {self.frequency:g} rad/s about "
            f"{np.round(self.center, 4).tolist()} m, normal "
            f"{np.round(self.normal, 4).tolist()}"
        )


class LinePath(TaskPath):
    """A straight move with a quintic time law: rest at both ends.

    Args:
        start: First position, shape (3,), in m.
        end: Last position, shape (3,), in m; != start.
        duration: Move time, in s; > 0. The path rests at ``end`` afterwards.
    """

    periodic = False

    def __init__(self, start: ArrayLike, end: ArrayLike, duration: float) -> None:
        self.start = as_vector("start", start, 3)
        self.end = as_vector("end", end, 3)
        self.duration = as_positive("duration", duration)
        if not np.linalg.norm(self.end - self.start) > 0.0:
            raise ConfigurationError("a line needs end != start (a displacement != 0)")

    def evaluate(self, times: FloatArray) -> PathSample:
        """s(t) (end - start) from start, s = 10 u^3 - 15 u^4 + 6 u^5, u = t / T."""
        T, displacement = self.duration, self.end - self.start
        u = np.clip(np.asarray(times, dtype=float) / T, 0.0, 1.0)[:, None]
        s = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
        ds = 30.0 * u * u * (1.0 - u) ** 2 / T
        dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / T**2
        return self.start + s * displacement, ds * displacement, dds * displacement

    def describe(self) -> str:
        """Both ends and the time."""
        return (
            f"line from {np.round(self.start, 4).tolist()} to "
            f"{np.round(self.end, 4).tolist()} m in {self.duration:g} s"
        )


class WaypointPath(TaskPath):
    """A C2 cubic spline through ``points`` at ``times``, at rest at both ends.

    Before the first time the path holds the first point, after the last
    time the last one.

    Args:
        points: Positions, shape (N, 3), N >= 2, in m.
        times: Strictly increasing times, shape (N,), >= 0, in s.
    """

    periodic = False

    def __init__(self, points: ArrayLike, times: ArrayLike) -> None:
        # scipy costs a quarter second to import: only a spline path needs it
        from scipy.interpolate import CubicSpline

        points = floats("points", points, "shape (N, 3)")
        times = floats("times", times, "shape (N,)")
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 2:
            raise ConfigurationError(
                f"points must have shape (N, 3), N >= 2, got {points.shape}"
            )
        if times.shape != (points.shape[0],):
            raise ConfigurationError(
                f"times must have shape ({points.shape[0]},), got {times.shape}"
            )
        if not (np.all(np.isfinite(points)) and np.all(np.isfinite(times))):
            raise ConfigurationError("points and times must be finite")
        if times[0] < 0.0 or np.any(np.diff(times) <= 0.0):
            raise ConfigurationError("times must be >= 0 and strictly increasing")
        self.points, self.times = points, times
        self.duration = float(times[-1])
        self._spline = CubicSpline(times, points, axis=0, bc_type="clamped")

    def evaluate(self, times: FloatArray) -> PathSample:
        """The spline and its two derivatives at times (T,), each (T, 3)."""
        raw = np.asarray(times, dtype=float)
        clipped = np.clip(raw, self.times[0], self.times[-1])
        ddp = self._spline(clipped, 2)
        # at rest outside the span (the spline's end accelerations are not 0)
        ddp[(raw < self.times[0]) | (raw > self.times[-1])] = 0.0
        return self._spline(clipped), self._spline(clipped, 1), ddp

    def describe(self) -> str:
        """How many waypoints, in how long."""
        return f"spline through {len(self.points)} waypoints in {self.duration:g} s"


@dataclass(frozen=True)
class FrameTask:
    """Inverse kinematics of one frame, made square by a posture (see module).

    Build it with :meth:`at_pose`.

    Attributes:
        robot: The robot.
        frame: Name of the frame.
        frame_id: Its Pinocchio index.
        orientation: Whether the frame's orientation is held (6 task rows)
            or free (3 rows).
        pose: Reference pose q_ref, shape (nq,).
        rotation: The held orientation (the frame's at q_ref), shape (3, 3).
        null: Basis N of the redundant directions at q_ref, shape (nv, r).
    """

    robot: RobotModel
    frame: str
    frame_id: int
    orientation: bool
    pose: FloatArray
    rotation: FloatArray
    null: FloatArray

    @classmethod
    def at_pose(
        cls, robot: RobotModel, frame: str, pose: FloatArray, orientation: bool
    ) -> FrameTask:
        """The task of ``frame`` with its posture held where ``pose`` puts it.

        Raises:
            ConfigurationError: If the frame does not exist, a joint is not
                one-dimensional, the task has more rows than the arm has
                joints, or the frame's Jacobian is singular at ``pose``.
        """
        model = robot.model
        for j in range(1, model.njoints):
            if model.joints[j].nv > 1:
                raise ConfigurationError(
                    f"joint {model.names[j]!r} has {model.joints[j].nv} degrees of "
                    "freedom: a task-space reference needs one-dimensional joints "
                    "(a fixed-base arm)"
                )
        rows = 6 if orientation else 3
        if rows > model.nv:
            raise ConfigurationError(
                f"a {'position and orientation' if orientation else 'position'} "
                f"task has {rows} rows; {robot.name!r} has {model.nv} joints "
                "(use orientation=False)"
            )
        frame_id = _frame_id(model, frame)
        data = model.createData()
        pin.framesForwardKinematics(model, data, pose)
        rotation = data.oMf[frame_id].rotation.copy()
        jacobian = _task_jacobian(model, data, frame_id, pose, orientation)
        _, singular, vt = np.linalg.svd(jacobian)
        if singular[-1] < SINGULAR_RATIO * singular[0]:
            raise ConfigurationError(
                f"frame {frame!r} is at a singularity at the pose {np.round(pose, 4)}"
                f" (singular values {np.round(singular, 6)}): pass pose= a "
                "configuration where the arm is not stretched or folded"
            )
        return cls(
            robot, frame, frame_id, orientation, pose.copy(), rotation, vt[rows:].T
        )

    @property
    def rows(self) -> int:
        """Task rows m: 3 (position) or 6 (position and orientation)."""
        return 6 if self.orientation else 3

    def residual(self, q: FloatArray, target: FloatArray) -> FloatArray:
        """Position error, orientation error (log3) and posture rows, (nv,)."""
        model, data = self.robot.model, self.robot.model.createData()
        pin.framesForwardKinematics(model, data, q)
        return self._residual(data, q, target)

    def _residual(self, data: pin.Data, q: FloatArray, target: FloatArray):
        placement = data.oMf[self.frame_id]
        parts = [placement.translation - target]
        if self.orientation:
            parts.append(pin.log3(self.rotation.T @ placement.rotation))
        parts.append(self.null.T @ pin.difference(self.robot.model, self.pose, q))
        return np.concatenate(parts)

    def solve(self, target: FloatArray, guess: FloatArray) -> tuple[FloatArray, float]:
        """The q with the frame at ``target`` and the posture held, by Newton.

        Args:
            target: Frame position, shape (3,), in m.
            guess: First guess, shape (nq,).

        Returns:
            q (nq,) and the residual's norm there (below
            :data:`IK_TOLERANCE` on success).
        """
        model = self.robot.model
        data = model.createData()
        q = guess.copy()
        norm = math.inf
        for _ in range(IK_ITERATIONS):
            pin.framesForwardKinematics(model, data, q)
            residual = self._residual(data, q, target)
            norm = float(np.linalg.norm(residual))
            if norm < IK_TOLERANCE:
                break
            jacobian = self._newton_jacobian(data, q)
            step = -np.linalg.lstsq(jacobian, residual, rcond=None)[0]
            largest = float(np.max(np.abs(step)))
            if largest > IK_STEP:
                step *= IK_STEP / largest
            q = pin.integrate(model, q, step)
        return q, norm

    def _newton_jacobian(self, data: pin.Data, q: FloatArray) -> FloatArray:
        """The residual's Jacobian (nv, nv): log3's on the local angular rows."""
        model = self.robot.model
        world = pin.computeFrameJacobian(
            model, data, q, self.frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        rows = [world[:3]]
        if self.orientation:
            rotation = data.oMf[self.frame_id].rotation
            error = self.rotation.T @ rotation
            rows.append(pin.Jlog3(error) @ rotation.T @ world[3:])
        rows.append(self.null.T)
        return np.vstack(rows)

    def rates(
        self, q: FloatArray, velocity: FloatArray, acceleration: FloatArray
    ) -> tuple[FloatArray, FloatArray, float]:
        """The dq and ddq at a solution q for the path's dp_d and ddp_d.

        Args:
            q: A solution of :meth:`solve`, shape (nq,).
            velocity: dp_d, shape (3,), in m / s.
            acceleration: ddp_d, shape (3,), in m / s^2.

        Returns:
            dq (nv,), ddq (nv,) and the extended Jacobian's smallest over
            largest singular value (near 0: near a singularity).
        """
        model = self.robot.model
        data = model.createData()
        extended = np.vstack(
            [
                _task_jacobian(model, data, self.frame_id, q, self.orientation),
                self.null.T,
            ]
        )
        singular = np.linalg.svd(extended, compute_uv=False)
        rhs = np.zeros(model.nv)
        rhs[:3] = velocity
        dq = np.linalg.solve(extended, rhs)  # eq. of the extended Jacobian
        pin.forwardKinematics(model, data, q, dq, np.zeros(model.nv))
        drift = pin.getFrameClassicalAcceleration(
            model, data, self.frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        rhs = np.zeros(model.nv)
        rhs[:3] = acceleration - drift.linear
        if self.orientation:
            rhs[3:6] = -drift.angular
        ddq = np.linalg.solve(extended, rhs)
        return dq, ddq, float(singular[-1] / singular[0])


def _frame_id(model: pin.Model, frame: object) -> int:
    """The index of the frame named ``frame``.

    Raises:
        ArgumentTypeError: If ``frame`` is not a str.
        ConfigurationError: If ``frame`` is not the name of one of the
            model's frames (the message lists them).
    """
    check_type("frame", frame, str, "frame name (str)")
    if not model.existFrame(frame):
        raise ConfigurationError(
            f"frame {frame!r} does not exist; frames are "
            f"{[f.name for f in model.frames]}"
        )
    return model.getFrameId(frame)


def _task_jacobian(
    model: pin.Model, data: pin.Data, frame_id: int, q: FloatArray, orientation: bool
) -> FloatArray:
    """The frame's world-aligned Jacobian rows the task holds, (m, nv)."""
    jacobian = pin.computeFrameJacobian(
        model, data, q, frame_id, pin.LOCAL_WORLD_ALIGNED
    )
    return jacobian if orientation else jacobian[:3]


def frame_positions(robot: RobotModel, frame: str, q: ArrayLike) -> FloatArray:
    """Positions of ``frame`` at configurations ``q`` (T, nq), shape (T, 3), in m.

    Raises:
        ConfigurationError: If the frame does not exist or ``q`` is not (T, nq).
    """
    model = robot.model
    frame_id = _frame_id(model, frame)
    q = floats("q", q, "shape (T, nq)")
    if q.ndim != 2 or q.shape[1] != model.nq:
        raise ConfigurationError(f"q must have shape (T, {model.nq}), got {q.shape}")
    data = model.createData()
    out = np.empty((q.shape[0], 3))
    for k, row in enumerate(q):
        pin.framesForwardKinematics(model, data, row)
        out[k] = data.oMf[frame_id].translation
    return out


def task_space_error(log: SimulationLog, robot: RobotModel, frame: str) -> FloatArray:
    """Distance between the frame where the arm is and where the reference puts it.

    ``|p(q(t)) - p(q_d(t))|`` over a recorded run, from forward kinematics
    of the logged and the reference configurations.

    Args:
        log: A recorded run (``record="full"``).
        robot: The robot the reference is for (the nominal model: the
            kinematics is not uncertain).
        frame: Name of the frame.

    Returns:
        The error, shape (T,), in m.

    Raises:
        ConfigurationError: If the frame does not exist or the log's
            configurations do not fit the robot.
    """
    actual = frame_positions(robot, frame, log.q)
    desired = frame_positions(robot, frame, log.q_ref)
    return np.linalg.norm(actual - desired, axis=1)
