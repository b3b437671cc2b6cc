"""The controller interface shared by every law in robust_ctrl."""

from __future__ import annotations

import warnings
from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.errors import ConfigurationError, GainConditionWarning
from robust_ctrl.reference import ReferencePoint


class TrackingState(NamedTuple):
    """What a controller sees at one control instant.

    An immutable record (a NamedTuple: made once per control period per run,
    so it must be cheap to create).

    Attributes:
        t: Time, in s.
        q: Measured configuration, shape (nq,).
        dq: Measured velocity, shape (nv,).
        reference: Desired state at ``t``.
        e: Position error ``q_d ⊖ q`` (``pin.difference(q, q_d)``), shape (nv,).
        de: Velocity error ``dq_d - dq``, shape (nv,).
    """

    t: float
    q: FloatArray
    dq: FloatArray
    reference: ReferencePoint
    e: FloatArray
    de: FloatArray


class Controller(ABC):
    """A joint-torque feedback law ``tau = compute(x)``.

    The simulator calls :meth:`compute` once per control period and then
    :meth:`advance` with that period, so a stateful law (adaptive, integral)
    moves its state forward exactly once per period. :meth:`reset` returns it
    to its initial state; a second run after :meth:`reset` is bit-identical.

    Attributes:
        nv: Number of degrees of freedom.
        gamma: Slope of the sliding variable ``S = gamma e + de`` (eq. 13)
            logged for this controller, shape (nv,), in 1 / s.
    """

    nv: int
    gamma: FloatArray

    def reset(self) -> None:  # noqa: B027 - stateless laws have nothing to reset
        """Return to the initial internal state."""

    @abstractmethod
    def compute(self, x: TrackingState) -> FloatArray:
        """Joint torque for state ``x``, shape (nv,), in N m."""

    def advance(self, x: TrackingState, dt: float) -> None:  # noqa: B027
        """Move the internal state forward by one control period ``dt`` (s)."""

    @property
    def state(self) -> FloatArray:
        """Internal state logged per step (e.g. rho_hat), shape (k,)."""
        return np.zeros(0)

    def restore(self, state: FloatArray) -> None:
        """Set the internal state to one :attr:`state` returned (e.g. a log row).

        Lets a check evaluate the law where a run took it, e.g. the layer
        gain rho_hat / phi of the adaptive switching reading once rho_hat
        has grown.

        Args:
            state: Shape (k,) of :attr:`state`; finite.

        Raises:
            ConfigurationError: On another shape or a non-finite value.
        """
        values = np.asarray(state, dtype=float)
        if values.shape != self.state.shape or not np.all(np.isfinite(values)):
            raise ConfigurationError(
                f"state must be finite with shape {self.state.shape}, got "
                f"{values.shape} {values}"
            )
        self._restore(values.copy())

    def _restore(self, state: FloatArray) -> None:  # noqa: B027 - stateless: nothing
        """Set the validated internal state (laws with a state override this)."""

    @abstractmethod
    def velocity_gain(self, x: TrackingState) -> FloatArray:
        """Jacobian ``-d tau / d dq`` near ``x``, shape (nv, nv), in N m s / rad.

        Used to bound the control period: with zero-order hold the loop's
        fastest mode ``M^-1 K`` must satisfy ``T lambda_max < 2``. The linear
        part only: a switching term's gain inside its layer is
        :meth:`layer_gain`.
        """

    def layer_gain(self, x: TrackingState) -> FloatArray:
        """Velocity gain of the switching term inside its layer, (nv,), N m s / rad.

        ``k / phi`` for sat and for tanh (its slope at S = 0): held over a
        period it adds to :meth:`velocity_gain` in the zero-order-hold
        condition. Zero for a law without a switching term and for sgn (a
        relay has no layer: it chatters at the period, a bounded limit cycle
        that the total-variation metric shows).
        """
        return np.zeros(self.nv)

    @property
    def layer_bounded(self) -> bool:
        """Whether :meth:`layer_gain` stays bounded as the internal state moves.

        False for a law whose layer gain grows with an unbounded estimate
        (the adaptive switching-gain reading without ``rho_max``): a check at
        its initial state says nothing about the run.
        """
        return True

    def sliding_variable(self, x: TrackingState) -> FloatArray:
        """``S = gamma e + de`` (eq. 13), shape (nv,), in rad / s."""
        return self.gamma * x.e + x.de


def check_ratio_condition(kp: FloatArray, kd: FloatArray, gamma: FloatArray) -> None:
    """Warn when ``kd^-1 kp = gamma`` (eq. 36) does not hold.

    Raises:
        GainConditionWarning: (as a warning) naming the joints that break it.
    """
    ratio = kp / kd
    bad = ~np.isclose(ratio, gamma, rtol=1e-9, atol=0.0)
    if np.any(bad):
        warnings.warn(
            f"gains break eq. (36) kd^-1 kp = gamma at joints {np.flatnonzero(bad)}: "
            f"kp/kd = {ratio[bad]}, gamma = {gamma[bad]}; the stability proof "
            "of Theorems 1-2 does not apply",
            GainConditionWarning,
            stacklevel=3,
        )
