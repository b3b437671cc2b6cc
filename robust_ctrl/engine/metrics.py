"""Tracking and effort metrics of a log: IAE (eq. 71), ISE, ITAE, RMS, ...

Integrals use the trapezoidal rule over the log's samples. Every function
takes times of shape (T,) and a signal of shape (T, nv) and returns (nv,).
Beside the paper's IAE, the metrics that say whether a run worked: the
largest error once settled, the fraction of time each joint's torque sits
at its effort limit, and the worst excursion past a position or velocity
limit (:mod:`robust_ctrl.model.limits`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robust_ctrl._validation import FloatArray, floats
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.limits import JointLimits

BoolArray = NDArray[np.bool_]

#: Relative slack on "t >= settle_time": instants are k T in floating point.
SETTLE_TOLERANCE = 1e-12
#: Share of a run after which its errors count as settled, unless told.
DEFAULT_SETTLE_FRACTION = 0.5


def settle_time_of(duration: float, settle_time: float | None = None) -> float:
    """The settle time of a run of ``duration`` s: ``settle_time``, or half of it."""
    if settle_time is None:
        return DEFAULT_SETTLE_FRACTION * duration
    return float(settle_time)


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


#: Samples per Welch segment of :func:`chattering_fraction` (at most).
WELCH_SEGMENT = 256


def chattering_fraction(
    t: FloatArray, tau: FloatArray, cutoff: float, window: float = 1.0
) -> FloatArray:
    """Share of the torque's power above ``cutoff`` over the last ``window`` s.

    The power spectral density is Welch's (Hann segments of
    :data:`WELCH_SEGMENT` samples, half overlapping) of the torque less its
    mean over the window: a constant torque such as gravity's is no
    chattering. (A mean removed per segment would also take most of a slow
    reference's own torque out of the total.) With
    cutoff = 1 / (2 pi tau_m), a motor's lag bandwidth, it is the share of
    the commanded torque the motor cannot follow.

    Args:
        t: Sample instants, shape (T,), in s, evenly spaced (a log's).
        tau: Torques, shape (T, nv), in N m.
        cutoff: Frequency, in Hz; > 0 (inf: none above it).
        window: The last seconds analysed, > 0 (the whole log if shorter).

    Returns:
        Per joint, shape (nv,), in [0, 1]: the power above ``cutoff`` over
        the total; 0 for a joint whose torque is constant over the window,
        and 0 when ``cutoff`` is at or above the Nyquist frequency.

    Raises:
        ConfigurationError: On a wrong shape, uneven or too few samples (at
            least 8 in the window), a cutoff that is not > 0, or a window
            that is not > 0.
    """
    from scipy.signal import welch

    t, tau = _arrays(t, tau, "tau")
    _check(t, tau)
    if not cutoff > 0.0:
        raise ConfigurationError(f"cutoff must be > 0 Hz, got {cutoff}")
    if not (window > 0.0 and np.isfinite(window)):
        raise ConfigurationError(f"window must be a finite time > 0 s, got {window}")
    steps = np.diff(t)
    dt = float(np.median(steps))
    if not (dt > 0.0 and np.allclose(steps, dt, rtol=1e-6, atol=0.0)):
        raise ConfigurationError("t must be evenly spaced (a log's instants)")
    last = t >= t[-1] - window - 0.5 * dt
    if int(last.sum()) < 8:
        raise ConfigurationError(
            f"window must hold at least 8 samples, got {int(last.sum())}"
        )
    part = tau[last] - tau[last].mean(axis=0)
    frequency, power = welch(
        part,
        fs=1.0 / dt,
        nperseg=min(WELCH_SEGMENT, part.shape[0]),
        detrend=False,
        axis=0,
    )
    total = power.sum(axis=0)
    above = power[frequency > cutoff].sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0.0, above / total, 0.0)


def settled(t: FloatArray, settle_time: float) -> BoolArray:
    """Which instants of ``t`` (T,) count as settled (t >= settle_time), (T,)."""
    return t >= settle_time - SETTLE_TOLERANCE * max(1.0, abs(settle_time))


def settled_max_error(t: FloatArray, e: FloatArray, settle_time: float) -> FloatArray:
    """Max |e| per joint over the instants at or after ``settle_time``.

    Args:
        t: Times, shape (T,), in s.
        e: Errors, shape (T, nv), in rad (m).
        settle_time: In s.

    Returns:
        Shape (nv,); NaN when no instant is that late (a run that stopped
        before it).
    """
    if e.ndim != 2 or t.ndim != 1 or e.shape[0] != t.shape[0]:
        raise ConfigurationError(f"e must have shape ({t.shape[0]}, nv), got {e.shape}")
    late = settled(t, settle_time)
    if not np.any(late):
        return np.full(e.shape[1], np.nan)
    return np.max(np.abs(e[late]), axis=0)


def at_limit(tau: FloatArray, effort: FloatArray) -> BoolArray:
    """Whether each torque sits at its effort limit: |tau| >= limit, (T, nv) bool."""
    return np.abs(tau) >= effort


def saturation_fraction(tau: FloatArray, effort: FloatArray) -> FloatArray:
    """Fraction of the run's time each joint's torque sits at its effort limit.

    Row k of ``tau`` is held over the period that starts at instant k, so
    the last row (held after the run) does not count: the fraction is over
    the T - 1 periods simulated.

    Args:
        tau: Applied (clipped) torques, shape (T, nv), T >= 2.
        effort: Effort limits, shape (nv,); inf where there is none.

    Returns:
        Shape (nv,), in [0, 1].
    """
    if tau.ndim != 2 or tau.shape[0] < 2:
        raise ConfigurationError(
            f"tau must have shape (T, nv), T >= 2, got {tau.shape}"
        )
    return np.mean(at_limit(tau[:-1], effort), axis=0)


def worst_excess(t: FloatArray, excess: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Largest excess per joint and the first time it is reached.

    Args:
        t: Times, shape (T,), in s.
        excess: Excess beyond a limit, >= 0, shape (T, nv).

    Returns:
        (amount (nv,), time (nv,)); time is NaN where the amount is 0.
    """
    amount = np.max(excess, axis=0)
    time = t[np.argmax(excess, axis=0)]
    return amount, np.where(amount > 0.0, time, np.nan)


@dataclass(frozen=True)
class TrackingMetrics:
    """Every metric of one run, each of shape (nv,) unless said otherwise.

    Attributes:
        iae: ∫ |e| dt (eq. 71), in rad s (m s).
        ise: ∫ e^2 dt.
        itae: ∫ t |e| dt.
        rms: sqrt(ISE / duration), in rad (m).
        max_error: Max |e| over the run, in rad (m).
        energy: ∫ tau^2 dt, in N^2 m^2 s.
        peak_torque: Max |tau|, in N m (N).
        tv: Total variation of tau (chattering), in N m (N).
        settle_time: From when ``settled_max_error`` is measured, in s
            (a scalar).
        settled_max_error: Max |e| at t >= ``settle_time``, in rad (m);
            NaN when the run stopped before it.
        saturation: Fraction of the run's time the torque sits at its
            effort limit, in [0, 1]; 0 where no limit applies.
        position_excess: Worst excursion past a position limit, in rad (m);
            0 when none.
        position_excess_time: When it was first reached, in s; NaN for none.
        velocity_excess: Worst |dq| past its velocity limit, rad / s (m / s).
        velocity_excess_time: When it was first reached, in s; NaN for none.
    """

    iae: FloatArray
    ise: FloatArray
    itae: FloatArray
    rms: FloatArray
    max_error: FloatArray
    energy: FloatArray
    peak_torque: FloatArray
    tv: FloatArray
    settle_time: float
    settled_max_error: FloatArray
    saturation: FloatArray
    position_excess: FloatArray
    position_excess_time: FloatArray
    velocity_excess: FloatArray
    velocity_excess_time: FloatArray

    @classmethod
    def from_log(
        cls,
        t: FloatArray,
        e: FloatArray,
        tau: FloatArray,
        *,
        q: FloatArray | None = None,
        dq: FloatArray | None = None,
        limits: JointLimits | None = None,
        settle_time: float | None = None,
    ) -> TrackingMetrics:
        """Compute all metrics of a run.

        Args:
            t: Times, shape (T,), in s; T >= 2.
            e: Errors, shape (T, nv).
            tau: Applied torques, shape (T, nv).
            q: Configurations, shape (T, nq), for the position limits.
            dq: Velocities, shape (T, nv), for the velocity limits.
            limits: The plant's limits (effort: those applied); none when None.
            settle_time: In s; half of ``t[-1]`` when None.

        Returns:
            The metrics.
        """
        nv = e.shape[1]
        limits = JointLimits.none(nv) if limits is None else limits
        settle = settle_time_of(float(t[-1]), settle_time)
        position = (
            limits.position_excess(q) if q is not None else np.zeros((t.shape[0], nv))
        )
        velocity = (
            limits.velocity_excess(dq) if dq is not None else np.zeros((t.shape[0], nv))
        )
        position_excess, position_time = worst_excess(t, position)
        velocity_excess, velocity_time = worst_excess(t, velocity)
        return cls(
            iae=integral_absolute_error(t, e),
            ise=integral_squared_error(t, e),
            itae=integral_time_absolute_error(t, e),
            rms=root_mean_square(t, e),
            max_error=max_absolute(e),
            energy=control_energy(t, tau),
            peak_torque=max_absolute(tau),
            tv=total_variation(tau),
            settle_time=settle,
            settled_max_error=settled_max_error(t, e, settle),
            saturation=saturation_fraction(tau, limits.effort),
            position_excess=position_excess,
            position_excess_time=position_time,
            velocity_excess=velocity_excess,
            velocity_excess_time=velocity_time,
        )
