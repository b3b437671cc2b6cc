"""Tracking and effort metrics of a log: IAE (eq. 71), ISE, ITAE, RMS, ...

Integrals use the trapezoidal rule over the log's samples. Every function
takes times of shape (T,) and a signal of shape (T, nv) and returns (nv,).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robust_ctrl._validation import FloatArray, floats
from robust_ctrl.errors import ConfigurationError


def _arrays(
    t: FloatArray, signal: FloatArray, name: str = "e"
) -> tuple[FloatArray, FloatArray]:
    """``t`` and ``signal`` as float arrays, or an error naming the one at fault."""
    return floats("t", t, "shape (T,)"), floats(name, signal, "shape (T, nv)")


def _check(t: FloatArray, signal: FloatArray) -> None:
    if t.ndim != 1 or t.shape[0] < 2:
        raise ConfigurationError(f"t must have shape (T,) with T >= 2, got {t.shape}")
    if signal.ndim != 2 or signal.shape[0] != t.shape[0]:
        raise ConfigurationError(
            f"signal must have shape ({t.shape[0]}, nv), got {signal.shape}"
        )


def _integral(t: FloatArray, signal: FloatArray) -> FloatArray:
    _check(t, signal)
    return np.asarray(np.trapezoid(signal, t, axis=0))


def integral_absolute_error(t: FloatArray, e: FloatArray) -> FloatArray:
    """IAE = ∫ |e| dt per joint (eq. 71), in rad s (m s)."""
    t, e = _arrays(t, e)
    return _integral(t, np.abs(e))


def integral_squared_error(t: FloatArray, e: FloatArray) -> FloatArray:
    """ISE = ∫ e^2 dt per joint, in rad^2 s."""
    t, e = _arrays(t, e)
    return _integral(t, e * e)


def integral_time_absolute_error(t: FloatArray, e: FloatArray) -> FloatArray:
    """ITAE = ∫ t |e| dt per joint, in rad s^2."""
    t, e = _arrays(t, e)
    _check(t, e)
    return _integral(t, t[:, None] * np.abs(e))


def root_mean_square(t: FloatArray, e: FloatArray) -> FloatArray:
    """sqrt(ISE / duration) per joint, in rad."""
    t, e = _arrays(t, e)
    return np.sqrt(integral_squared_error(t, e) / (t[-1] - t[0]))


def max_absolute(signal: FloatArray) -> FloatArray:
    """Max |signal| per joint (peak error or peak torque)."""
    signal = floats("signal", signal, "shape (T, nv)")
    if signal.ndim != 2 or signal.shape[0] == 0:
        raise ConfigurationError(
            f"signal must have shape (T, nv), T >= 1, got {signal.shape}"
        )
    return np.max(np.abs(signal), axis=0)


def control_energy(t: FloatArray, tau: FloatArray) -> FloatArray:
    """∫ tau^2 dt per joint, in N^2 m^2 s."""
    t, tau = _arrays(t, tau, "tau")
    return _integral(t, tau * tau)


def total_variation(tau: FloatArray) -> FloatArray:
    """Chattering index: sum |tau[k+1] - tau[k]| per joint, in N m."""
    tau = floats("tau", tau, "shape (T, nv)")
    if tau.ndim != 2 or tau.shape[0] < 2:
        raise ConfigurationError(
            f"tau must have shape (T, nv), T >= 2, got {tau.shape}"
        )
    return np.sum(np.abs(np.diff(tau, axis=0)), axis=0)


@dataclass(frozen=True)
class TrackingMetrics:
    """Every metric of one run, each of shape (nv,)."""

    iae: FloatArray
    ise: FloatArray
    itae: FloatArray
    rms: FloatArray
    max_error: FloatArray
    energy: FloatArray
    peak_torque: FloatArray
    tv: FloatArray

    @classmethod
    def from_log(cls, t: FloatArray, e: FloatArray, tau: FloatArray) -> TrackingMetrics:
        """Compute all metrics from times (T,), errors (T, nv), torques (T, nv)."""
        return cls(
            iae=integral_absolute_error(t, e),
            ise=integral_squared_error(t, e),
            itae=integral_time_absolute_error(t, e),
            rms=root_mean_square(t, e),
            max_error=max_absolute(e),
            energy=control_energy(t, tau),
            peak_torque=max_absolute(tau),
            tv=total_variation(tau),
        )
