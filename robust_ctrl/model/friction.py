"""Joint friction: viscous plus Coulomb, F = v dq + h sgn(dq) (paper eq. 61).

Beyond the paper, a joint may declare static friction Fs >= h (stiction: the
torque a joint at rest holds before it breaks free) and a Stribeck velocity
vs, the scale of the dip from Fs to h once it slides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from robust_ctrl._validation import (
    FloatArray,
    as_count,
    as_gain,
    as_positive,
    as_vector,
    floats,
)
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.sign import sgn

CoulombModel = Literal["sign", "smooth"]

#: Velocity scale of the smooth Coulomb model, in rad / s: h tanh(dq / eps)
#: is within 1 % of h sgn(dq) once |dq| > 2.65 eps. Its slope h / eps is a
#: stiffness: on the SCARA's joint 4 (M^-1 about 52 / kg m^2) eps = 0.05 gives
#: about 1e4 / s, inside fixed-step RK4's stability limit at 1e-4 s.
DEFAULT_SMOOTHING_VELOCITY = 0.05


def coulomb_direction(
    coulomb_model: CoulombModel, smoothing_velocity: float, dq: FloatArray
) -> FloatArray:
    """The Coulomb term's direction: sgn(dq), or tanh(dq / eps) when smooth.

    Args:
        coulomb_model: ``"sign"`` or ``"smooth"``.
        smoothing_velocity: eps of the smooth model, in rad / s.
        dq: Joint velocities, shape (nv,) or (B, nv), in rad / s.

    Returns:
        Unitless directions, the shape of ``dq``.
    """
    if coulomb_model == "sign":
        return sgn(dq)
    return np.tanh(dq / smoothing_velocity)


def friction_torque(
    viscous: FloatArray, coulomb: FloatArray, dq: FloatArray, direction: FloatArray
) -> FloatArray:
    """``v dq + h direction`` (eq. 61): the one friction arithmetic of the laws.

    Args:
        viscous: v, shape (nv,) or (B, nv), in N m s / rad.
        coulomb: h, shape (nv,) or (B, nv), in N m.
        dq: Joint velocities for the viscous part, (nv,) or (B, nv), in rad / s.
        direction: :func:`coulomb_direction` of the velocity that sets the
            Coulomb sign, the shape of ``dq``.

    Returns:
        Friction torque, the shape of ``dq``, in N m.
    """
    return viscous * dq + coulomb * direction


@dataclass(frozen=True)
class JointFriction:
    """Viscous + Coulomb friction per degree of freedom.

    ``F(dq) = v dq + h sgn(dq)`` with ``coulomb_model="sign"`` (the paper's,
    exact, discontinuous at dq = 0 where sgn(0) = 0), or
    ``F(dq) = v dq + h tanh(dq / eps)`` with ``coulomb_model="smooth"``
    (Lipschitz, so fixed-step integrators converge at their design order).

    Stiction (not in the paper; URDF has no field for it): ``static`` Fs >= h
    is the static band, the torque a joint at rest holds before it breaks
    free; ``stribeck_velocity`` vs sets the Stribeck curve of the sliding
    friction, ``h + (Fs - h) exp(-(dq / vs)^2)`` (vs = 0: none, the friction
    drops from Fs to h as the joint breaks free). The defaults (Fs = h,
    vs = 0) are the paper's model. The Stribeck curve acts under every step;
    the static band (a joint at rest held while the torque it needs is
    within [-Fs, Fs]) only in the automatic step under the sign model, whose
    events bring a joint exactly to rest (``robust_ctrl.engine.friction_events``).

    Attributes:
        viscous: v, shape (nv,), in N m s / rad; >= 0.
        coulomb: h, shape (nv,), in N m; >= 0.
        coulomb_model: ``"sign"`` or ``"smooth"``.
        smoothing_velocity: eps of the smooth model, in rad / s; > 0.
        static: Fs, shape (nv,), in N m; >= ``coulomb`` entry by entry;
            ``coulomb`` when None.
        stribeck_velocity: vs, shape (nv,) or a scalar, in rad / s; >= 0
            (0: no Stribeck curve); 0 when None.
    """

    viscous: FloatArray
    coulomb: FloatArray
    coulomb_model: CoulombModel = "sign"
    smoothing_velocity: float = DEFAULT_SMOOTHING_VELOCITY
    static: FloatArray | None = None
    stribeck_velocity: FloatArray | None = None

    def __post_init__(self) -> None:
        viscous = floats("viscous", self.viscous, "shape (nv,)")
        nv = viscous.shape[0] if viscous.ndim == 1 else -1
        if nv < 0:
            raise ConfigurationError(
                f"viscous must be a vector, got shape {viscous.shape}"
            )
        object.__setattr__(
            self, "viscous", as_gain("viscous", viscous, nv, allow_zero=True)
        )
        object.__setattr__(
            self, "coulomb", as_gain("coulomb", self.coulomb, nv, allow_zero=True)
        )
        if self.coulomb_model not in ("sign", "smooth"):
            raise ConfigurationError(
                f"coulomb_model must be 'sign' or 'smooth', got {self.coulomb_model!r}"
            )
        object.__setattr__(
            self,
            "smoothing_velocity",
            as_positive("smoothing_velocity", self.smoothing_velocity),
        )
        static = (
            self.coulomb.copy()
            if self.static is None
            else as_gain("static", self.static, nv, allow_zero=True)
        )
        if np.any(static < self.coulomb):
            index = int(np.flatnonzero(static < self.coulomb)[0])
            raise ConfigurationError(
                f"static must be >= coulomb in every entry (static friction is "
                f"at least the sliding one), got {static[index]} < "
                f"{self.coulomb[index]} at index {index}"
            )
        object.__setattr__(self, "static", static)
        object.__setattr__(
            self,
            "stribeck_velocity",
            np.zeros(nv)
            if self.stribeck_velocity is None
            else as_gain(
                "stribeck_velocity", self.stribeck_velocity, nv, allow_zero=True
            ),
        )

    @property
    def has_stiction(self) -> bool:
        """Whether a joint declares static friction above its Coulomb level."""
        assert self.static is not None
        return bool(np.any(self.static > self.coulomb))

    @classmethod
    def from_model(
        cls,
        robot: RobotModel,
        coulomb_model: CoulombModel = "sign",
        smoothing_velocity: float = DEFAULT_SMOOTHING_VELOCITY,
    ) -> JointFriction:
        """Friction read from ``model.damping`` (v) and ``model.friction`` (h).

        Static friction and the Stribeck velocity are the robot's
        (:meth:`RobotModel.with_stiction`), none when it declares none.
        """
        return cls(
            robot.viscous,
            robot.coulomb,
            coulomb_model,
            smoothing_velocity,
            robot.static_friction,
            robot.stribeck_velocity,
        )

    @classmethod
    def none(cls, nv: int) -> JointFriction:
        """No friction on ``nv`` degrees of freedom."""
        nv = as_count("nv", nv)
        return cls(np.zeros(nv), np.zeros(nv))

    @property
    def stribeck_joints(self) -> list[int]:
        """Joints with a Stribeck curve: vs > 0 and Fs > h, in ascending order."""
        assert self.static is not None and self.stribeck_velocity is not None
        dips = (self.stribeck_velocity > 0.0) & (self.static > self.coulomb)
        return [int(i) for i in np.flatnonzero(dips)]

    def stribeck_excess(self, joint: int, dq: float) -> float:
        """(Fs - h) exp(-(dq / vs)^2) of one joint with a Stribeck curve, in N m.

        What the sliding friction exceeds the Coulomb level by at velocity
        ``dq`` (rad / s). ``math.exp``, the C library's: the compiled engine
        calls the same ``exp``, so the engines agree to the bit.
        """
        assert self.static is not None and self.stribeck_velocity is not None
        ratio = dq / float(self.stribeck_velocity[joint])
        gap = float(self.static[joint] - self.coulomb[joint])
        return gap * math.exp(-(ratio * ratio))

    @property
    def nv(self) -> int:
        """Number of degrees of freedom."""
        return int(self.viscous.shape[0])

    def coulomb_direction(self, dq: FloatArray) -> FloatArray:
        """sgn(dq) or tanh(dq / eps) (:func:`coulomb_direction`), shape of ``dq``."""
        return coulomb_direction(self.coulomb_model, self.smoothing_velocity, dq)

    def torque(self, dq: FloatArray, direction_from: FloatArray | None = None):
        """Friction torque, shape (nv,), in N m.

        Args:
            dq: Joint velocity, shape (nv,), for the viscous part.
            direction_from: Velocity whose sign sets the Coulomb part; ``dq``
                when None. A simulator passes the velocity at the start of a
                step to hold the Coulomb sign over the step.

        Returns:
            ``v dq + h sgn(direction_from)`` (or its smooth version).
        """
        direction = self.coulomb_direction(
            dq if direction_from is None else direction_from
        )
        return friction_torque(self.viscous, self.coulomb, dq, direction)

    def checked_torque(self, dq: FloatArray) -> FloatArray:
        """:meth:`torque` after checking ``dq`` has shape (nv,) and is finite."""
        return self.torque(as_vector("dq", dq, self.nv))
