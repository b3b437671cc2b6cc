"""Joint motors: the torque a joint gets is the command, delayed, rounded and lagged.

Not in the paper, whose torque reaches the joint at once and exactly. Per
degree of freedom a motor declares a transport delay d (in seconds, any
fraction of a control period; the whole-period ``RunOptions.delay`` stays
the sensor-to-command latency of the controller), a torque resolution r
(the command is rounded to a multiple of r) and a first-order lag of time
constant tau_m (the current loop's bandwidth 1 / (2 pi tau_m)):

    u(t) = r round(sat(tau_c(t - d)) / r),   tau_m d(tau_a)/dt = u - tau_a,

with tau_c the command held over each control period, sat the effort limits
and tau_a the torque applied to the joint. A zero entry switches its part
off; :meth:`JointMotor.ideal` (all zeros) is the paper's motor. The armature
(reflected rotor inertia) stays Pinocchio model data (``model.armature``).

The true robot's motor is its plant's (``Plant.from_model``); both engines
apply it between the command and the joint, the lag solved exactly and the
motor started at rest under the first command
(:mod:`robust_ctrl.engine.motor_step`; docs/guides/motors.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, as_count, floats
from robust_ctrl.errors import ConfigurationError


def _entries(name: str, value: ArrayLike | None, nv: int, unit: str) -> FloatArray:
    if value is None:
        return np.zeros(nv)
    array = floats(name, value, f"a scalar or shape ({nv},)")
    if array.shape == ():
        array = np.full(nv, float(array))
    if array.shape != (nv,):
        raise ConfigurationError(
            f"{name} must be a scalar or shape ({nv},), got shape {array.shape}"
        )
    bad = ~np.isfinite(array) | (array < 0.0)
    if np.any(bad):
        index = int(np.flatnonzero(bad)[0])
        raise ConfigurationError(
            f"{name} must be finite and >= 0 {unit} in every entry (0: none), "
            f"got {array[index]} at index {index}"
        )
    return array


@dataclass(frozen=True, eq=False)
class JointMotor:
    """Per-joint motor: first-order torque lag, sub-period delay, resolution.

    Args:
        nv: Number of degrees of freedom, >= 1.
        time_constant: tau_m of the first-order lag, shape (nv,) or a
            scalar, in s; >= 0 (0: none).
        delay: Transport delay of the command, shape (nv,) or a scalar, in
            s; >= 0 (0: none); need not be a whole control period.
        resolution: Torque resolution r, shape (nv,) or a scalar, in N m
            (N for prismatic joints); >= 0 (0: continuous).

    Raises:
        ConfigurationError: If an entry is negative, not finite, or the shape
            is neither () nor (nv,).
    """

    nv: int
    time_constant: FloatArray | None = None
    delay: FloatArray | None = None
    resolution: FloatArray | None = None

    def __post_init__(self) -> None:
        nv = as_count("nv", self.nv)
        object.__setattr__(self, "nv", nv)
        object.__setattr__(
            self,
            "time_constant",
            _entries("time_constant", self.time_constant, nv, "s"),
        )
        object.__setattr__(self, "delay", _entries("delay", self.delay, nv, "s"))
        object.__setattr__(
            self, "resolution", _entries("resolution", self.resolution, nv, "N m")
        )

    @classmethod
    def ideal(cls, nv: int) -> JointMotor:
        """The paper's motor: the command reaches the joint at once and exactly."""
        return cls(nv)

    @property
    def is_ideal(self) -> bool:
        """Whether no joint declares a lag, a delay or a resolution."""
        return not any(
            bool(np.any(part != 0.0))
            for part in (self.time_constant, self.delay, self.resolution)
        )

    def bandwidth(self) -> FloatArray:
        """Each joint's torque bandwidth 1 / (2 pi tau_m), shape (nv,), in Hz.

        Infinite where a joint has no lag.
        """
        assert self.time_constant is not None
        with np.errstate(divide="ignore"):
            return np.where(
                self.time_constant > 0.0,
                1.0 / (2.0 * np.pi * self.time_constant),
                np.inf,
            )
