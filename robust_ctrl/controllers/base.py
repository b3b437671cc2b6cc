"""The controller interface shared by every law in robust_ctrl.

A law computes for one run (:meth:`Controller.compute` on a
:class:`TrackingState`, the reference semantics) and, where it defines
:meth:`Controller.batch`, for many runs at once (:class:`LawBatch` on a
:class:`BatchState`, arrays (B, nv)): the simulator then makes one call per
law per control period instead of one per run. A batch gives each run what
its controller alone gives, to the last bit (tests hold them together).
"""

from __future__ import annotations

import warnings
from abc import ABC, abstractmethod
from collections.abc import Hashable, Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.errors import ConfigurationError, GainConditionWarning
from robust_ctrl.reference import ReferencePoint

if TYPE_CHECKING:
    from robust_ctrl.native import NativeLaw
    from robust_ctrl.nominal import NominalModel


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


class BatchState(NamedTuple):
    """What B runs of one law see at one control instant.

    Attributes:
        t: Time, in s (the same for every run of a batch).
        q: Measured configurations, shape (B, nq).
        dq: Measured velocities, shape (B, nv).
        reference: Desired state at ``t``, shared, each array (nv,).
        e: Position errors ``q_d ⊖ q``, shape (B, nv).
        de: Velocity errors ``dq_d - dq``, shape (B, nv).
    """

    t: float
    q: FloatArray
    dq: FloatArray
    reference: ReferencePoint
    e: FloatArray
    de: FloatArray


class LawBatch(ABC):
    """B controllers of one law computing together on (B, nv) arrays.

    Built by :meth:`Controller.batch` from controllers that share a
    :meth:`Controller.batch_key`; their per-run gains are stacked into
    (B, nv) arrays. A stateful law's batch holds the runs' states in one
    (B, k) array and rebinds each controller's state to its row (a view), so
    that :attr:`Controller.state` and a single :meth:`Controller.compute`
    read what the batch advances.

    Args:
        controllers: The runs' controllers, in batch order.
    """

    def __init__(self, controllers: Sequence[Controller]) -> None:
        self.controllers = list(controllers)

    @abstractmethod
    def compute(self, x: BatchState) -> FloatArray:
        """Joint torques, shape (B, nv), in N m: row b is ``controllers[b].compute``."""

    def advance(self, x: BatchState, dt: float) -> None:  # noqa: B027 - stateless
        """Move every run's state forward by one control period ``dt`` (s)."""

    @property
    def state(self) -> FloatArray | None:
        """The runs' logged states, shape (B, k), or None for a stateless law."""
        return None

    def native(self) -> NativeLaw | None:
        """This batch for the compiled loop, or None where it has no such law.

        The compiled twin (``robust_ctrl/controllers/<law>.hpp``, built
        through :func:`robust_ctrl.native.compiled_loop`) repeats
        :meth:`compute` and :meth:`advance` operation for operation.
        """
        return None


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

    def batch_key(self) -> Hashable:
        """What controllers of this class must share to compute in one batch.

        The choices that change the arithmetic (switching function, reading,
        nominal model); gains may differ, they are stacked per run.
        """
        return ()

    @classmethod
    def batch(cls, controllers: Sequence[Controller]) -> LawBatch | None:
        """A :class:`LawBatch` of ``controllers``, or None where the law has none.

        The controllers are all of exactly this class, with one
        :meth:`batch_key`. Only a class that defines ``batch`` itself is
        batched: a subclass that does not (its ``compute`` may differ) runs
        per run.
        """
        return None


def batchable(controller: Controller) -> bool:
    """Whether ``controller`` computes in a :class:`LawBatch` of its class.

    Its exact class must define ``batch`` itself (a subclass that does not
    may compute otherwise), and the instance must not have its own
    ``compute`` or ``advance``.
    """
    own = vars(controller)
    return "batch" in vars(type(controller)) and not (
        "compute" in own or "advance" in own
    )


def law_batch(controllers: Sequence[Controller]) -> LawBatch | None:
    """The batch of ``controllers`` (one class, one key), or None if unbatched."""
    if not all(batchable(c) for c in controllers):
        return None
    return type(controllers[0]).batch(controllers)


def stacked(controllers: Sequence[Controller], name: str) -> FloatArray:
    """Attribute ``name`` (a gain, (nv,)) of every controller, shape (B, nv)."""
    return np.array([getattr(c, name) for c in controllers], dtype=float)


class NominalFriction:
    """The nominal friction F_o of B runs' laws, coefficients shape (B, nv).

    The runs share one Coulomb model (part of their laws' batch key).
    """

    def __init__(self, nominals: Sequence[NominalModel]) -> None:
        frictions = [nominal.friction for nominal in nominals]
        self.viscous = np.array([f.viscous for f in frictions])
        self.coulomb = np.array([f.coulomb for f in frictions])
        self.direction = frictions[0].coulomb_direction
        self.sign = frictions[0].coulomb_model == "sign"
        # the compiled twins' reading of the model: 0 for sgn, else eps
        eps = 0.0 if self.sign else frictions[0].smoothing_velocity
        self.smoothing = np.full(self.viscous.shape, eps)

    def torque(self, V: FloatArray) -> FloatArray:
        """``v dq + h sgn(dq)`` (or tanh) per run, as JointFriction.torque; (B, nv)."""
        return self.viscous * V + self.coulomb * self.direction(V)


def nominal_key(nominal: NominalModel) -> Hashable:
    """What laws on ``nominal`` must share to batch: its model and Coulomb model."""
    friction = nominal.friction
    return (
        id(nominal.model),
        friction.coulomb_model,
        friction.smoothing_velocity,
    )


def shared_state(controllers: Sequence[Controller], name: str) -> FloatArray:
    """Stack the (nv,) state ``name`` of every controller into one (B, nv) array.

    Each controller's attribute is rebound to its row (a view), so an
    in-place update of the array is each controller's update.
    """
    rows = stacked(controllers, name)
    for i, controller in enumerate(controllers):
        setattr(controller, name, rows[i])
    return rows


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
