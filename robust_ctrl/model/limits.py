"""A robot's joint limits: position, velocity and effort, per degree of freedom.

Pinocchio keeps position limits per configuration coordinate and marks an
absent limit with the largest float (or 0 for an unknown URDF velocity or
effort); :class:`JointLimits` turns that into one value per degree of
freedom with ``inf`` for "no limit", so a check is one comparison. A
continuous joint (``nq = 2``, cos and sin) has no position limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from robust_ctrl._validation import FloatArray, IntArray

#: A Pinocchio limit at or beyond this magnitude means "none" (its default
#: is the largest float).
NO_LIMIT = 1e300


def _known(values: FloatArray, positive: bool) -> FloatArray:
    """``values`` with the unknown ones (huge, non-finite, or <= 0) set to inf."""
    values = np.array(values, dtype=float)
    unknown = ~np.isfinite(values) | (np.abs(values) >= NO_LIMIT)
    if positive:
        unknown |= values <= 0.0
    values[unknown] = np.inf
    return values


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Position, velocity and effort limits, one entry per degree of freedom.

    Attributes:
        lower: Lowest position, shape (nv,), in rad (m for a prismatic
            joint); -inf where there is none.
        upper: Highest position, shape (nv,); +inf where there is none.
        position_index: Index into q of each degree of freedom's position,
            shape (nv,); -1 where the position is not one coordinate
            (continuous joints), which then has no position limit.
        velocity: Largest |dq|, shape (nv,), in rad / s (m / s); inf where
            unknown.
        effort: Largest |tau|, shape (nv,), in N m (N); inf where unknown.
    """

    lower: FloatArray
    upper: FloatArray
    position_index: IntArray
    velocity: FloatArray
    effort: FloatArray

    @classmethod
    def from_model(cls, model: pin.Model) -> JointLimits:
        """The limits a Pinocchio model declares (its URDF's ``<limit>``)."""
        nv = model.nv
        lower, upper = np.full(nv, -np.inf), np.full(nv, np.inf)
        index = np.full(nv, -1, dtype=np.int64)
        for j in range(1, model.njoints):
            joint = model.joints[j]
            if joint.nq != joint.nv:
                continue
            for k in range(joint.nv):
                iq, iv = joint.idx_q + k, joint.idx_v + k
                index[iv] = iq
                low = float(model.lowerPositionLimit[iq])
                high = float(model.upperPositionLimit[iq])
                if np.isfinite(low) and abs(low) < NO_LIMIT:
                    lower[iv] = low
                if np.isfinite(high) and abs(high) < NO_LIMIT:
                    upper[iv] = high
        return cls(
            lower,
            upper,
            index,
            _known(model.velocityLimit, positive=True),
            _known(model.effortLimit, positive=True),
        )

    @classmethod
    def none(cls, nv: int) -> JointLimits:
        """No limit on any of ``nv`` degrees of freedom."""
        inf = np.full(nv, np.inf)
        return cls(-inf, inf.copy(), np.full(nv, -1, dtype=np.int64), inf, inf)

    def __eq__(self, other: object) -> bool:
        """Equal when every array is equal."""
        if not isinstance(other, JointLimits):
            return NotImplemented
        mine, theirs = self.arrays(), other.arrays()
        return all(np.array_equal(mine[name], theirs[name]) for name in mine)

    __hash__ = None  # type: ignore[assignment]

    @property
    def nv(self) -> int:
        """Number of degrees of freedom."""
        return int(self.velocity.shape[0])

    def with_effort(self, effort: FloatArray | None) -> JointLimits:
        """These limits with the effort limits actually applied (inf: none)."""
        applied = np.full(self.nv, np.inf) if effort is None else _known(effort, True)
        return JointLimits(
            self.lower, self.upper, self.position_index, self.velocity, applied
        )

    def position_excess(self, q: FloatArray) -> FloatArray:
        """How far each position lies outside its limits, >= 0.

        Args:
            q: Configurations, shape (T, nq).

        Returns:
            Shape (T, nv), in rad (m); 0 inside the limits and where there
            are none.
        """
        has = self.position_index >= 0
        excess = np.zeros((q.shape[0], self.nv))
        if np.any(has):
            x = q[:, self.position_index[has]]
            excess[:, has] = np.maximum(
                np.maximum(x - self.upper[has], self.lower[has] - x), 0.0
            )
        return excess

    def velocity_excess(self, dq: FloatArray) -> FloatArray:
        """How far each |dq| lies beyond its limit, >= 0, shape (T, nv)."""
        return np.maximum(np.abs(dq) - self.velocity, 0.0)

    def arrays(self) -> dict[str, FloatArray | IntArray]:
        """The limits as named arrays (for saving with a log)."""
        return {
            "limits_lower": self.lower,
            "limits_upper": self.upper,
            "limits_position_index": self.position_index,
            "limits_velocity": self.velocity,
            "limits_effort": self.effort,
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, Any]) -> JointLimits:
        """Inverse of :meth:`arrays`."""
        return cls(
            np.asarray(arrays["limits_lower"], dtype=float),
            np.asarray(arrays["limits_upper"], dtype=float),
            np.asarray(arrays["limits_position_index"], dtype=np.int64),
            np.asarray(arrays["limits_velocity"], dtype=float),
            np.asarray(arrays["limits_effort"], dtype=float),
        )
