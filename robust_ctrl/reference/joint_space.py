"""Joint-space references: the sinusoid of eq. (67-70), a quintic, a sampled spline."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Literal

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from numpy.typing import ArrayLike

from robust_ctrl._validation import (
    FloatArray,
    as_positive,
    as_vector,
    floats,
)
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.reference.base import Reference

#: The per-joint waveforms of :class:`Sinusoid`.
Waveform = Literal["sin", "cos"]
WAVEFORMS: tuple[Waveform, ...] = ("sin", "cos")


class Sinusoid(Reference):
    """``q_d = q_o ⊕ a ⊙ f(w t + phi)``, f = sin or cos per joint (eq. 67-70).

    ``waveform="cos"`` states a cosine exactly: ``a cos(w t + phi)`` with
    derivatives ``-a w sin(w t + phi)`` and ``-a w^2 cos(w t + phi)``. Writing
    it as ``sin(w t + phi + pi / 2)`` gives the position to rounding but a
    velocity ``a w cos(pi / 2) = 6.1e-17 a w`` where it should be 0, and
    ``sgn`` of that velocity (Coulomb friction, SMC's nominal friction) is a
    full 1 instead of 0. Zeros come out as +0.0, never -0.0.

    Args:
        offset: q_o, shape (nq,).
        amplitude: a, shape (nv,), in rad (m for prismatic joints).
        frequency: w, shape (nv,) or scalar, in rad / s.
        phase: phi, shape (nv,) or scalar, in rad.
        model: Needed when ``nq != nv``.
        waveform: f, ``"sin"`` or ``"cos"``: one for every joint, or a
            sequence of nv of them (the paper's reference is
            ``("sin", "cos", "cos", "cos")``).

    Raises:
        ValueError: On a wrong shape, a non-finite entry, or a waveform that
            is not ``"sin"`` or ``"cos"``.
    """

    def __init__(
        self,
        offset: ArrayLike,
        amplitude: ArrayLike,
        frequency: ArrayLike = 1.0,
        phase: ArrayLike = 0.0,
        model: pin.Model | None = None,
        *,
        waveform: Waveform | Sequence[Waveform] = "sin",
    ) -> None:
        amplitude = floats("amplitude", amplitude, "shape (nv,)")
        nv = amplitude.shape[0] if amplitude.ndim == 1 else -1
        if nv < 0:
            raise ConfigurationError(
                f"amplitude must be a vector, got shape {amplitude.shape}"
            )
        super().__init__(floats("offset", offset, "shape (nq,)"), nv, model)
        self.amplitude = as_vector("amplitude", amplitude, nv)
        self.frequency = as_vector(
            "frequency",
            np.broadcast_to(frequency, (nv,)) if np.ndim(frequency) == 0 else frequency,
            nv,
        )
        self.phase = as_vector(
            "phase", np.broadcast_to(phase, (nv,)) if np.ndim(phase) == 0 else phase, nv
        )
        self.waveform = _waveforms(waveform, nv)
        self._cosine = np.array([f == "cos" for f in self.waveform])

    def _evaluate(self, s: FloatArray, c: FloatArray):
        """x, dx, ddx from the sines and cosines of w t + phi, (..., nv) each.

        One formula for :meth:`tangent` and :meth:`tangent_many`; ``s`` may be
        overwritten.
        """
        cosine = self._cosine
        # f(angle) and f'(angle); a run samples a chunk of thousands of rows
        # at a time, where one waveform for every joint spares two selects
        if not cosine.any():
            f, slope = s, c
        elif cosine.all():
            f, slope = c, np.negative(s, out=s)
        else:
            f, slope = np.where(cosine, c, s), np.where(cosine, -s, c)
        a, w = self.amplitude, self.frequency
        x, dx, ddx = a * f, (a * w) * slope, ((-a) * w * w) * f
        # + 0.0 turns a -0.0 (e.g. -a w sin 0) into +0.0 (IEEE 754)
        for values in (x, dx, ddx):
            np.add(values, 0.0, out=values)
        return x, dx, ddx

    def tangent(self, t: float):
        """``a f(w t + phi)`` and its two derivatives, each (nv,)."""
        angle = self.frequency * t + self.phase
        return self._evaluate(np.sin(angle), np.cos(angle))

    def tangent_many(self, times: FloatArray):
        """Vectorised :meth:`tangent`, arrays (T, nv), equal to it bit for bit.

        Joints of one frequency and phase turn through the same angles, so
        the sines and cosines (most of the cost) are taken once per distinct
        pair: once in all for a reference of one frequency.
        """
        pairs: dict[tuple[bytes, bytes], int] = {}
        column = [
            pairs.setdefault((w.tobytes(), phi.tobytes()), len(pairs))
            for w, phi in zip(self.frequency, self.phase, strict=True)
        ]
        first = [column.index(k) for k in range(len(pairs))]
        angle = np.outer(times, self.frequency[first]) + self.phase[first]
        s, c = np.sin(angle), np.cos(angle)
        if len(first) < len(column):
            s, c = s[:, column], c[:, column]
        return self._evaluate(s, c)


def _waveforms(waveform: object, nv: int) -> tuple[Waveform, ...]:
    """``waveform`` as a tuple of nv entries of :data:`WAVEFORMS`.

    Raises:
        ValueError: If ``waveform`` is neither one of :data:`WAVEFORMS` nor a
            sequence of nv of them.
    """
    if isinstance(waveform, str):
        entries: list[object] = [waveform] * nv
    elif isinstance(waveform, Iterable):
        entries = list(waveform)
    else:
        raise ConfigurationError(
            f"waveform must be 'sin', 'cos' or a sequence of {nv} of them, "
            f"got {waveform!r}"
        )
    if len(entries) != nv:
        raise ConfigurationError(
            f"waveform must have {nv} entries (one per joint), got {len(entries)}"
        )
    checked: list[Waveform] = []
    for index, entry in enumerate(entries):
        if entry not in WAVEFORMS:
            raise ConfigurationError(
                "waveform must be 'sin' or 'cos' in every entry, "
                f"got {entry!r} at index {index}"
            )
        checked.append("cos" if entry == "cos" else "sin")
    return tuple(checked)


class Quintic(Reference):
    """Point-to-point move with a quintic time law (zero end velocity and acceleration).

    Args:
        start: Initial configuration, shape (nq,).
        goal: Final configuration, shape (nq,).
        duration: Move time, in s; > 0. The reference holds ``goal`` afterwards.
        model: Needed when ``nq != nv``.
    """

    def __init__(
        self,
        start: ArrayLike,
        goal: ArrayLike,
        duration: float,
        model: pin.Model | None = None,
    ) -> None:
        start = floats("start", start, "shape (nq,)")
        if start.ndim != 1:
            raise ConfigurationError(f"start must be a vector, got shape {start.shape}")
        nv = model.nv if model is not None else start.shape[0]
        super().__init__(start, nv, model)
        goal = as_vector("goal", goal, self.nq)
        self.duration = as_positive("duration", duration)
        self.displacement = (
            goal - self.origin
            if model is None
            else pin.difference(model, self.origin, goal)
        )

    def tangent(self, t: float):
        """s(t) times the displacement, s = 10 u^3 - 15 u^4 + 6 u^5."""
        T = self.duration
        u = min(max(t / T, 0.0), 1.0)
        s = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
        ds = 30.0 * u * u * (1.0 - u) ** 2 / T
        dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / T**2
        return s * self.displacement, ds * self.displacement, dds * self.displacement


class SampledTrajectory(Reference):
    """A natural cubic spline through sampled configurations.

    q, dq, ddq come from one C2 piecewise cubic, so they are consistent; its
    second derivative is zero at the first and last samples (the natural end
    conditions). Before the first time the reference is the spline at the
    first time; after the last time it holds the last sample at rest.

    Args:
        times: Strictly increasing sample times, shape (T,), T >= 2, in s.
        positions: Configurations, shape (T, nq).
        model: Needed when ``nq != nv``; samples are then taken relative to
            the first one with ``pin.difference``.

    Raises:
        ValueError: If ``times`` is not finite and strictly increasing with
            T >= 2, or ``positions`` is not finite of shape (T, nq).
    """

    def __init__(
        self, times: ArrayLike, positions: ArrayLike, model: pin.Model | None = None
    ) -> None:
        # scipy costs a quarter second to import: only a sampled reference needs it
        from scipy.interpolate import CubicSpline

        times = floats("times", times, "shape (T,)")
        positions = floats("positions", positions, "shape (T, nq)")
        if times.ndim != 1 or times.shape[0] < 2:
            raise ConfigurationError(
                f"times must have shape (T,), T >= 2, got {times.shape}"
            )
        if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0.0):
            raise ConfigurationError("times must be finite and strictly increasing")
        nq = model.nq if model is not None else positions.shape[-1]
        if positions.shape != (times.shape[0], nq):
            raise ConfigurationError(
                f"positions must have shape ({times.shape[0]}, {nq}), "
                f"got {positions.shape}"
            )
        nv = model.nv if model is not None else nq
        super().__init__(positions[0], nv, model)
        if model is None:
            offsets = positions - positions[0]
        else:
            offsets = np.array(
                [pin.difference(model, positions[0], p) for p in positions]
            )
        if not np.all(np.isfinite(offsets)):
            raise ConfigurationError("positions must be finite")
        self.times = times
        self.offsets = offsets
        spline = CubicSpline(times, offsets, axis=0, bc_type="natural")
        # power-basis coefficients per interval, each (T - 1, nv): the value
        # on [t_i, t_i+1] is c3 u^3 + c2 u^2 + c1 u + c0 with u = t - t_i
        self._c3, self._c2, self._c1, self._c0 = spline.c

    def _evaluate(
        self, i: int | npt.NDArray[np.intp], u: float | FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """x, dx, ddx on intervals i at u = t - t_i: one formula for one or many."""
        c3, c2, c1, c0 = self._c3[i], self._c2[i], self._c1[i], self._c0[i]
        return (
            ((c3 * u + c2) * u + c1) * u + c0,
            (3.0 * c3 * u + 2.0 * c2) * u + c1,
            6.0 * c3 * u + 2.0 * c2,
        )

    def tangent(self, t: float):
        """Spline value and derivatives at t, clamped to the sampled span."""
        knots = self.times
        if t >= knots[-1]:
            return self.offsets[-1].copy(), np.zeros(self.nv), np.zeros(self.nv)
        t = max(t, knots[0])
        i = int(np.searchsorted(knots, t, side="right")) - 1
        return self._evaluate(i, t - knots[i])

    def tangent_many(self, times: FloatArray):
        """Vectorised :meth:`tangent`, arrays (T, nv), equal to it bit for bit."""
        times = np.asarray(times, dtype=float)
        knots = self.times
        clamped = np.maximum(times, knots[0])
        # times at or after the last knot are overwritten below: any interval
        i = np.minimum(
            np.searchsorted(knots, clamped, side="right") - 1, len(knots) - 2
        )
        x, dx, ddx = self._evaluate(i, (clamped - knots[i])[:, None])
        after = times >= knots[-1]
        x[after] = self.offsets[-1]
        dx[after] = 0.0
        ddx[after] = 0.0
        return x, dx, ddx
