"""The joint motion that follows a frame's task-space path.

A :class:`~robust_ctrl.reference.paths.TaskPath` gives the frame's desired
position; the orientation is either free or held at the one the frame has
at a reference pose. :class:`FrameTask` turns a path into joint positions,
velocities and accelerations with Pinocchio's own kinematics (no extra
dependency such as ``pin-pink``, whose QP solvers a fixed-rate reference does
not need):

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
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from robust_ctrl._validation import (
    FloatArray,
    check_type,
    floats,
)
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.robot_model import RobotModel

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
