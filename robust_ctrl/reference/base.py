"""What every reference is: q_d(t), dq_d(t), ddq_d(t) on a model's tangent space.

A reference on a model with ``nq != nv`` (continuous joints) is built on the
tangent space at an offset configuration: ``q_d(t) = integrate(q_o, x(t))``
with ``x(t)`` in R^nv, so ``dq_d = dx/dt`` and ``ddq_d = d2x/dt2`` exactly
for Pinocchio's one-dimensional joints (their exponential map is additive).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from robust_ctrl._validation import (
    FloatArray,
    as_vector,
    floats,
)
from robust_ctrl.errors import ConfigurationError


class ReferencePoint(NamedTuple):
    """The desired state at one instant (an immutable record).

    Attributes:
        q: Desired configuration q_d, shape (nq,).
        dq: Desired velocity dq_d, shape (nv,).
        ddq: Desired acceleration ddq_d, shape (nv,).
    """

    q: FloatArray
    dq: FloatArray
    ddq: FloatArray


class Reference(ABC):
    """A trajectory in the configuration space of one model.

    Args:
        origin: Offset configuration q_o, shape (nq,).
        model: Pinocchio model, needed when ``nq != nv``; None for a
            Euclidean configuration space (``nq == nv``).

    Attributes:
        horizon: Last time the reference is defined at, in s: ``math.inf``
            (every time) unless a subclass was built over a run's span only
            (a task-space path solved up to a ``horizon=``).
    """

    horizon: float = math.inf

    def __init__(self, origin: ArrayLike, nv: int, model: pin.Model | None = None):
        origin = floats("origin", origin, "shape (nq,)")
        if model is not None and model.nv != nv:
            raise ConfigurationError(
                f"reference has nv = {nv}, model has nv = {model.nv}"
            )
        if model is None and origin.ndim == 1 and origin.shape[0] > nv:
            raise ConfigurationError(
                f"origin has {origin.shape[0]} entries for {nv} velocities: a model "
                "is needed for a reference with nq != nv (pass model=)"
            )
        nq = model.nq if model is not None else nv
        self.origin = as_vector("origin", origin, nq)
        self.model = model
        self.nq = nq
        self.nv = nv

    @abstractmethod
    def tangent(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Offset x(t) from the origin and its two derivatives, each (nv,)."""

    def _configuration(self, x: FloatArray) -> FloatArray:
        if self.model is None:
            return self.origin + x
        return pin.integrate(self.model, self.origin, x)

    def tangent_many(self, times: FloatArray):
        """:meth:`tangent` at each time, arrays (T, nv); subclasses vectorise it."""
        rows = [self.tangent(float(t)) for t in times]
        return tuple(np.array([row[i] for row in rows]) for i in range(3))

    def sample_many(
        self, times: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """q_d (T, nq), dq_d (T, nv) and ddq_d (T, nv) at times of shape (T,).

        Raises:
            ValueError: If the trajectory is not finite somewhere.
        """
        x, dx, ddx = self.tangent_many(np.asarray(times, dtype=float))
        q = (
            self.origin + x
            if self.model is None
            else np.array([self._configuration(row) for row in x])
        )
        for name, values in (("q", q), ("dq", dx), ("ddq", ddx)):
            # one pass, no mask, in the common case: a finite sum means finite
            # entries (an overflowing sum falls through to the entries)
            if not math.isfinite(values.sum()) and not np.all(np.isfinite(values)):
                k = int(np.flatnonzero(~np.all(np.isfinite(values), axis=1))[0])
                raise ConfigurationError(
                    f"reference {name} is not finite at t = {times[k]} s"
                )
        return q, dx, ddx

    def sample(self, t: float) -> ReferencePoint:
        """Evaluate the reference at time ``t`` (s).

        Raises:
            ValueError: If the trajectory evaluates to NaN or inf.
        """
        x, dx, ddx = self.tangent(t)
        q = self._configuration(x)
        if not (
            np.all(np.isfinite(q))
            and np.all(np.isfinite(dx))
            and np.all(np.isfinite(ddx))
        ):
            raise ConfigurationError(f"reference is not finite at t = {t} s")
        return ReferencePoint(q, dx, ddx)
