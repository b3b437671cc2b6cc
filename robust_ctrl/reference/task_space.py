"""A frame's task-space path as a joint reference: :class:`TaskSpaceReference`."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from robust_ctrl._validation import (
    FloatArray,
    as_positive,
    as_vector,
    check_type,
    floats,
)
from robust_ctrl.caps import MAX_KNOTS
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.limits import JointLimits
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.units import dof_units
from robust_ctrl.reference.base import Reference
from robust_ctrl.reference.frame_task import (
    IK_TOLERANCE,
    SINGULAR_RATIO,
    FrameTask,
    frame_positions,
)
from robust_ctrl.reference.paths import CirclePath, LinePath, TaskPath, WaypointPath
from robust_ctrl.reference.poses import (
    default_reference,
)

#: Time between the knots a task-space reference solves its inverse
#: kinematics at, in s; between knots q is a quintic Hermite polynomial
#: (error O(h^6): far below 1e-9 m at 5 ms on a 0.5 Hz circle).
KNOT_SPACING = 5e-3
#: Largest distance of the frame from its path between knots, in m; beyond
#: it the knots are too far apart for the path.
INTERPOLATION_TOLERANCE = 1e-9
#: Relative slack past a horizon within which a time is still taken (at the
#: last knot): a run's last instant, n times its period, may pass its
#: duration by a rounding.
HORIZON_SLACK = 1e-9


class TaskSpaceReference(Reference):
    """A path of a frame turned into a joint trajectory by inverse kinematics.

    The inverse kinematics is Pinocchio's frame Jacobian with Newton steps,
    made square by a posture held at ``pose`` (the extended Jacobian, see
    :mod:`robust_ctrl.reference.frame_task`), so q is a function of the path alone and
    its velocity and acceleration are exact derivatives: at each knot (every
    ``knot_spacing`` s) q is solved to 1e-13, ``dq = J_a^-1 [dp_d; 0]``,
    ``ddq = J_a^-1 ([ddp_d; 0] - [J' dq; 0])``; between knots q follows the
    quintic Hermite polynomial of those three, so q, dq, ddq are one C2
    function. Pinocchio rather than ``pin-pink``: a reference needs exact
    equality tasks, not a QP's inequalities, and adds no dependency.

    A periodic path (a circle) is solved over one period and repeats; any
    other rests at its end afterwards and at its start before t = 0.
    Given a ``horizon`` (a run's duration) shorter than that, the path is
    solved up to the horizon only, so that the work and memory are bounded by
    the run rather than by the path (a circle at 1e-6 rad/s, a line of a
    day); the reference then refuses a time past its horizon.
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
        horizon: Last time the reference will be asked for, in s (a run's
            duration); > 0. None solves the whole path (a period, or the
            move).

    Attributes:
        robot: The robot, kinematics and dynamics only (no meshes).
        task: The frame's inverse kinematics (:class:`FrameTask`).
        path: The path.
        knot_spacing: The time between knots asked for, in s (``knots``
            are spaced by at most this).
        knots: Knot times, shape (K,), in s, K <= ``MAX_KNOTS`` + 1.
        horizon: Last time the reference is defined at, in s: ``math.inf``
            when the whole path was solved.
        interpolation_error: Largest distance of the frame from the path
            midway between knots, in m.

    Raises:
        ConfigurationError: If the frame or pose is unusable (singular,
            wrong shape), the knots would be more than
            :data:`~robust_ctrl.caps.MAX_KNOTS` (before any is solved), the
            inverse kinematics does not converge or meets a singularity
            along the path (when, and how far), the joint path of a
            periodic path does not close, or the reference leaves a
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
        horizon: float | None = None,
    ) -> None:
        check_type("robot", robot, RobotModel, "robust_ctrl.RobotModel")
        check_type("path", path, TaskPath, "robust_ctrl.reference.TaskPath")
        spacing = as_positive("knot_spacing", knot_spacing)
        span = path.duration
        if horizon is not None and as_positive("horizon", horizon) < span:
            span = float(horizon)
        ratio = span / spacing
        # not ``ratio > MAX_KNOTS``: that is False for NaN
        if not ratio <= MAX_KNOTS:
            raise ConfigurationError(
                f"the {path.describe()} needs {ratio:.4g} knots over {span:g} s at "
                f"knot_spacing = {spacing:g} s, more than MAX_KNOTS = {MAX_KNOTS} "
                "(robust_ctrl.caps): pass horizon= (the run's duration), a "
                "larger knot_spacing or a shorter path"
            )
        count = max(2, math.ceil(ratio))
        pose = _pose(robot, pose)
        # kinematics only: meshes would make every pickle to a campaign
        # worker heavy (a UR5's are 187 MB)
        robot = dataclasses.replace(robot, visual_model=None, collision_model=None)
        model = robot.model
        self.task = FrameTask.at_pose(robot, frame, pose, bool(orientation))
        self.path = path
        self.robot = robot
        self.knot_spacing = spacing
        whole = span == path.duration
        self.horizon = math.inf if whole else span
        knots = np.linspace(0.0, span, count + 1)
        q, dq, ddq = self._solve(knots)
        if path.periodic and whole:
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
        horizon: float | None = None,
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
            horizon: See the class.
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
            horizon=horizon,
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
        horizon: float | None = None,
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
            horizon: See the class.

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
            horizon=horizon,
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
        horizon: float | None = None,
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
            horizon: See the class.
        """
        return cls(
            robot,
            frame,
            WaypointPath(points, times),
            pose=pose,
            orientation=orientation,
            knot_spacing=knot_spacing,
            horizon=horizon,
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
        if self.horizon < math.inf:
            self._check_horizon(times)
            local = np.clip(times, 0.0, self.knots[-1])
        elif self.path.periodic:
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

    def _check_horizon(self, times: FloatArray) -> None:
        """Refuse a time outside what a reference solved up to its horizon holds.

        Raises:
            ConfigurationError: Naming the time and the horizon.
        """
        outside = times > self.horizon * (1.0 + HORIZON_SLACK)
        if self.path.periodic:
            # before 0 a circle is its previous turn, which was not solved
            outside |= times < 0.0
        if np.any(outside):
            t = float(times[outside][0])
            raise ConfigurationError(
                f"t = {t:g} s is outside [0, {self.horizon:g}] s, the span this "
                f"reference of the {self.path.describe()} was solved over "
                "(its horizon=): build it with a horizon that covers the run"
            )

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
