"""The simulated plant: eq. (1), M ddq + C dq + F(dq) + G + tau_d = tau.

Rigid-body dynamics come from a :class:`ForwardDynamics` (Pinocchio's ABA by
default, or the closed-form oracle); friction and the disturbance are applied
here because ``pin.aba`` ignores ``model.damping`` and ``model.friction``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, as_vector, floats
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.friction import CoulombModel, JointFriction
from robust_ctrl.model.limits import JointLimits
from robust_ctrl.model.motor import JointMotor
from robust_ctrl.model.robot_model import RobotModel

#: External disturbance tau_d(t, q, dq) -> shape (nv,), in N m (eq. 1).
Disturbance = Callable[[float, FloatArray, FloatArray], FloatArray]


def _effort_limit(value: ArrayLike, nv: int) -> FloatArray:
    limit = floats("effort_limit", value, f"a scalar or shape ({nv},)")
    limit = np.full(nv, float(limit)) if limit.shape == () else limit
    if limit.shape != (nv,) or np.any(np.isnan(limit)) or np.any(limit <= 0.0):
        raise ConfigurationError(
            f"effort_limit must be a scalar or shape ({nv},) with entries > 0 "
            f"(inf for none), got {value!r}"
        )
    return limit


def actuator_limits(robot: RobotModel) -> FloatArray | None:
    """The effort limits a robot's description declares, as clipping bounds.

    A joint whose ``effortLimit`` is 0 (unknown in its URDF) is unlimited.

    Args:
        robot: The robot.

    Returns:
        Shape (nv,), in N m (N for prismatic joints), inf where unlimited; None
        when no joint has a limit.
    """
    limits = np.where(robot.effort_limit > 0.0, robot.effort_limit, np.inf)
    return limits if bool(np.any(np.isfinite(limits))) else None


class ForwardDynamics(Protocol):
    """What a plant needs of a rigid-body model."""

    nq: int
    nv: int
    dof_names: list[str]
    euclidean: bool  # integrate(q, v) == q + v and difference(a, b) == b - a

    def acceleration(self, q: FloatArray, dq: FloatArray, tau: FloatArray):
        """Frictionless forward dynamics, shape (nv,)."""

    def acceleration_batch(self, Q: FloatArray, V: FloatArray, tau: FloatArray):
        """Frictionless forward dynamics of a batch, arrays (B, n) -> (B, nv)."""

    def integrate(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """Configuration reached from q along tangent v, shape (nq,)."""

    def difference(self, q0: FloatArray, q1: FloatArray) -> FloatArray:
        """Tangent vector from q0 to q1, shape (nv,)."""


class Plant:
    """The true robot under control.

    Args:
        dynamics: Rigid-body forward dynamics (e.g. :class:`RigidBodyDynamics`
            of the *perturbed* model).
        friction: Joint friction; none when None.
        disturbance: tau_d(t, q, dq), shape (nv,), in N m; none when None.
        effort_limit: Actuator limits, shape (nv,) or scalar, in N m; > 0
            (inf leaves a joint unlimited).
            None applies torques unlimited (the paper states no limits).
            They clip the command, before the motor's delay, rounding and
            lag.
        motor: The joints' motors (:mod:`robust_ctrl.model.motor`), which
            the engines apply between the command and the joint
            (:mod:`robust_ctrl.engine.motor_step`); None (or an ideal one):
            the command reaches the joint at once and exactly, the paper's.

    Raises:
        ValueError: If the friction, limits or motor do not match
            ``dynamics.nv``.
    """

    def __init__(
        self,
        dynamics: ForwardDynamics,
        friction: JointFriction | None = None,
        disturbance: Disturbance | None = None,
        effort_limit: ArrayLike | None = None,
        motor: JointMotor | None = None,
    ) -> None:
        self.dynamics = dynamics
        self.nq = dynamics.nq
        self.nv = dynamics.nv
        self.friction = (
            friction if friction is not None else JointFriction.none(self.nv)
        )
        if self.friction.nv != self.nv:
            raise ConfigurationError(
                f"friction must have nv = {self.nv} entries, got {self.friction.nv}"
            )
        self.disturbance = disturbance
        self.effort_limit = (
            None if effort_limit is None else _effort_limit(effort_limit, self.nv)
        )
        if motor is not None:
            if not isinstance(motor, JointMotor):
                raise ConfigurationError(
                    f"motor must be a JointMotor or None, got {type(motor).__name__}"
                )
            if motor.nv != self.nv:
                raise ConfigurationError(
                    f"motor must have nv = {self.nv} entries, got {motor.nv}"
                )
        self.motor = motor

    @classmethod
    def from_model(
        cls,
        robot: RobotModel,
        coulomb_model: CoulombModel = "sign",
        disturbance: Disturbance | None = None,
        effort_limit: ArrayLike | None = None,
    ) -> Plant:
        """Plant with Pinocchio ABA dynamics, the model's own friction and motor.

        Args:
            robot: The true (perturbed) robot.
            coulomb_model: ``"sign"`` (exact) or ``"smooth"`` (tanh).
            disturbance: tau_d(t, q, dq), or None.
            effort_limit: Actuator limits in N m, or None for unlimited.

        Returns:
            The plant.
        """
        return cls(
            RigidBodyDynamics(robot),
            JointFriction.from_model(robot, coulomb_model),
            disturbance,
            effort_limit,
            robot.motor,
        )

    def external_torque(self, t: float, q: FloatArray, dq: FloatArray) -> FloatArray:
        """tau_d(t, q, dq) checked for shape and finiteness; zeros when none."""
        if self.disturbance is None:
            return np.zeros(self.nv)
        return as_vector("disturbance(t, q, dq)", self.disturbance(t, q, dq), self.nv)

    @property
    def limits(self) -> JointLimits:
        """Joint limits of the plant's runs.

        The model's position and velocity limits (none when the dynamics
        carry no Pinocchio model) and the effort limits this plant applies
        (none when it applies none).
        """
        model = getattr(self.dynamics, "model", None)
        declared = (
            JointLimits.from_model(model)
            if model is not None and model.nv == self.nv
            else JointLimits.none(self.nv)
        )
        return declared.with_effort(self.effort_limit)

    def saturate(self, tau: FloatArray) -> FloatArray:
        """Clip tau to the effort limits (identity when there are none)."""
        if self.effort_limit is None:
            return tau
        return np.clip(tau, -self.effort_limit, self.effort_limit)

    def acceleration(
        self,
        t: float,
        q: FloatArray,
        dq: FloatArray,
        tau: FloatArray,
        coulomb_velocity: FloatArray | None = None,
    ) -> FloatArray:
        """Ddq = M^-1 (tau - C dq - F(dq) - G - tau_d), shape (nv,), eq. (16).

        F is the sliding friction (its Stribeck curve included); a joint at
        rest feels sgn(0) = 0 (the static band is the automatic step's).

        Args:
            t: Time, in s (for the disturbance).
            q: Configuration, shape (nq,).
            dq: Velocity, shape (nv,).
            tau: Applied joint torque, shape (nv,), in N m (not saturated here).
            coulomb_velocity: Velocity that sets the Coulomb sign; ``dq`` when
                None.

        Returns:
            Joint acceleration, shape (nv,).

        Raises:
            ValueError: If a vector has the wrong shape or is not finite.
        """
        q = as_vector("q", q, self.nq)
        dq = as_vector("dq", dq, self.nv)
        tau = as_vector("tau", tau, self.nv)
        if coulomb_velocity is not None:
            coulomb_velocity = as_vector("coulomb_velocity", coulomb_velocity, self.nv)
        applied = (
            tau
            - self.friction.torque(dq, coulomb_velocity)
            - self.external_torque(t, q, dq)
        )
        sign_from = dq if coulomb_velocity is None else coulomb_velocity
        direction = self.friction.coulomb_direction(sign_from)
        for i in self.friction.stribeck_joints:
            # the sliding friction's Stribeck excess, in the Coulomb direction
            applied[i] -= (
                self.friction.stribeck_excess(i, float(sign_from[i])) * (direction[i])
            )
        return self.dynamics.acceleration(q, dq, applied)

    def inverse_mass_matrix(self, q: FloatArray) -> FloatArray:
        """M(q)^-1, shape (nv, nv), read off the forward dynamics column by column.

        Works for any :class:`ForwardDynamics` (ABA or the closed form).
        """
        q = as_vector("q", q, self.nq)
        zero = np.zeros(self.nv)
        drift = self.dynamics.acceleration(q, zero, zero)
        return np.column_stack(
            [
                self.dynamics.acceleration(q, zero, column) - drift
                for column in np.eye(self.nv)
            ]
        )

    def required_torque(
        self, t: float, q: FloatArray, dq: FloatArray, ddq: FloatArray
    ) -> FloatArray:
        """The tau that gives acceleration ddq: ``M ddq + C dq + G + F + tau_d``.

        Args:
            t: Time, in s.
            q: Configuration, shape (nq,).
            dq: Velocity, shape (nv,).
            ddq: Acceleration, shape (nv,).

        Returns:
            Joint torque, shape (nv,), in N m.
        """
        dq = as_vector("dq", dq, self.nv)
        ddq = as_vector("ddq", ddq, self.nv)
        free = self.dynamics.acceleration(
            as_vector("q", q, self.nq), dq, np.zeros(self.nv)
        )
        mass = np.linalg.inv(self.inverse_mass_matrix(q))
        return (
            mass @ (ddq - free)
            + self.friction.torque(dq)
            + self.external_torque(t, q, dq)
        )
