"""Task-space paths of a frame: p_d(t) and its two derivatives.

A :class:`TaskPath` gives a frame's desired position (a circle, a straight
line, a spline through waypoints); :class:`~robust_ctrl.reference.frame_task.FrameTask`
turns it into joint motion.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import ArrayLike

from robust_ctrl._validation import (
    FloatArray,
    as_finite,
    as_positive,
    as_vector,
    floats,
)
from robust_ctrl.errors import ConfigurationError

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
