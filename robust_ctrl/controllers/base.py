"""The controller interface shared by every law in robust_ctrl.

A law computes for one run (:meth:`Controller.compute` on a
:class:`TrackingState`, the reference semantics) and, where it defines
:meth:`Controller.batch`, for many runs at once (:class:`LawBatch` on a
:class:`BatchState`, arrays (B, nv)): the simulator then makes one call per
law per control period instead of one per run. A batch gives each run what
its controller alone gives, to the last bit (tests hold them together).

A law declares its gains once (:attr:`Controller.GAINS`, each a
:class:`Gain`): its batch stacks them (B, nv) and hands them by name to the
law's compiled twin (:attr:`LawBatch.TWIN`), which refuses a gain it does
not read. A batch keeps its model (the stacked gains, the nominal model)
apart from its data (the runs' states, its own (B, k) array), as
crocoddyl's Model/Data: the controllers are read when the batch is built and
given their final states back (:meth:`LawBatch.write_back`).
"""

from __future__ import annotations

import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable, Hashable, Mapping, Sequence
from typing import TYPE_CHECKING, ClassVar, NamedTuple, Protocol

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.errors import ConfigurationError, GainConditionWarning
from robust_ctrl.model.friction import friction_torque
from robust_ctrl.native.extension import NativeLaw
from robust_ctrl.reference.base import ReferencePoint

if TYPE_CHECKING:
    from robust_ctrl.model.nominal import NominalModel


class Gain(NamedTuple):
    """One gain of a law, declared once on its class (:attr:`Controller.GAINS`).

    Attributes:
        name: The controller's attribute, the batch's stacked array and the
            compiled twin's key, e.g. ``"kp"``.
        optional: The law may hold None (e.g. an unbounded estimate's
            ``rho_max``): then the batch and its twin go without it.
        shape: Per run: ``"nv"`` for the degrees of freedom, or a whole
            number; ``("nv",)``, one value per degree of freedom, is the only
            shape a compiled twin reads (as ``Rows`` (B, nv)).
    """

    name: str
    optional: bool = False
    shape: tuple[str | int, ...] = ("nv",)


def gains(*names: str) -> tuple[Gain, ...]:
    """Required (nv,) gains by name, e.g. ``gains("kp", "kd")``."""
    return tuple(Gain(name) for name in names)


class TwinInputs(NamedTuple):
    """What a batch's compiled twin needs beyond the declared gains.

    Attributes:
        arrays: More per-run arrays by name, each (B, nv), e.g. the nominal
            friction coefficients a model-based law adds.
        nominal: The nominal model rebuilt natively
            (:func:`~robust_ctrl.native.extension.native_body`), or None.
        flags: The law's readings by name, e.g. ``{"additive": True}``.
        switching: The law's switching function (``"sign"``, ``"sat"``,
            ``"tanh"``), or "" for none.
    """

    arrays: Mapping[str, FloatArray] = {}
    nominal: object = None
    flags: Mapping[str, bool] = {}
    switching: str = ""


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
    :meth:`Controller.batch_key`. Its model is read from them once: every
    gain the law declares (:attr:`Controller.GAINS`) stacked into a (B, nv)
    array, kept in :attr:`stacked_gains` and as the attribute of its name
    (what the law's arithmetic reads, as it reads one controller's). Its data
    is its own: the runs' states in one (B, k) array, the batch's attribute
    named by :attr:`Controller.STATE` (stacked from the controllers' own,
    and :attr:`state`). The controllers are not touched while the batch
    runs: :meth:`write_back` gives each its final state.

    Args:
        controllers: The runs' controllers, in batch order.

    Raises:
        ConfigurationError: If a declared gain is not of its shape on every
            controller, or is None on some and not on others; if a law's
            ``STATE`` attribute is not of the shape of its ``state``; or if a
            stateful law declares no ``STATE`` and its batch no ``state``.
    """

    #: The key of the compiled twin that repeats this batch's arithmetic
    #: (``REGISTER_LAW`` in the law's ``<law>.hpp``), or "" for none. Read
    #: from the batch's own class, never inherited: a subclass that changes
    #: the arithmetic runs in Python until it names its twin.
    TWIN: ClassVar[str] = ""

    def __init__(self, controllers: Sequence[Controller]) -> None:
        self.controllers = list(controllers)
        law = type(self.controllers[0])
        nv = self.controllers[0].nv
        self.stacked_gains: dict[str, FloatArray] = {}
        for gain in law.GAINS:
            values = [getattr(c, gain.name) for c in self.controllers]
            absent = [v is None for v in values]
            if gain.optional and all(absent):
                setattr(self, gain.name, None)
                continue
            if gain.optional and any(absent):
                raise ConfigurationError(
                    f"{law.__name__}.{gain.name} is None on some controllers of "
                    "a batch and not on others; its batch_key must tell them apart"
                )
            shape = tuple(nv if size == "nv" else int(size) for size in gain.shape)
            if any(np.shape(v) != shape for v in values):
                raise ConfigurationError(
                    f"{law.__name__}.{gain.name} must have shape {shape} on every "
                    f"controller, got {[np.shape(v) for v in values]}"
                )
            rows = np.array(values, dtype=float)
            self.stacked_gains[gain.name] = rows
            setattr(self, gain.name, rows)
        size = self.controllers[0].state.shape
        if law.STATE:
            states = np.array(
                [getattr(c, law.STATE) for c in self.controllers], dtype=float
            )
            if states.shape[1:] != size:
                raise ConfigurationError(
                    f"{law.__name__}.{law.STATE} must be its state, shape {size}, "
                    f"got {states.shape[1:]}"
                )
            setattr(self, law.STATE, states)
        elif size != (0,) and type(self).state is LawBatch.state:
            raise ConfigurationError(
                f"{law.__name__} has a state but declares no STATE: name the "
                "attribute that holds it, so that its batch can take it"
            )

    @abstractmethod
    def compute(self, x: BatchState) -> FloatArray:
        """Joint torques, shape (B, nv), in N m: row b is ``controllers[b].compute``."""

    def advance(self, x: BatchState, dt: float) -> None:  # noqa: B027 - stateless
        """Move every run's state forward by one control period ``dt`` (s)."""

    @property
    def state(self) -> FloatArray | None:
        """The runs' states, shape (B, k): the batch's own array, or None."""
        name = type(self.controllers[0]).STATE
        return getattr(self, name) if name else None

    def write_back(self) -> None:
        """Give each controller its row of the batch's state, in place.

        What a run alone would have left in its controller: called when a
        batch ends, hands its runs over to their controllers, or drops one.
        A batch that keeps its state without a ``STATE`` gives nothing back.
        """
        name = type(self.controllers[0]).STATE
        if not name:
            return
        for controller, row in zip(self.controllers, getattr(self, name), strict=True):
            getattr(controller, name)[...] = row

    def twin_inputs(self) -> TwinInputs | None:
        """What this batch's twin needs beyond its gains, or None where it cannot run.

        The default: nothing more. A model-based law adds its nominal model
        and friction, a law with readings its flags; None keeps the batch in
        Python (e.g. a nominal model the native engine cannot rebuild).
        """
        return TwinInputs()

    def native(self) -> NativeLaw | None:
        """This batch for the compiled loop, or None where it has no such law.

        The compiled twin (``robust_ctrl/controllers/<law>.hpp``, registered
        under :attr:`TWIN`) repeats :meth:`compute` and
        :meth:`advance` operation for operation, on the declared gains (and
        :meth:`twin_inputs`) and on this batch's own state array.
        """
        kind = vars(type(self)).get("TWIN", "")
        inputs = self.twin_inputs() if kind else None
        if inputs is None:
            return None
        return NativeLaw(
            kind,
            {**self.stacked_gains, **inputs.arrays},
            inputs.switching,
            self.state,
            inputs.nominal,
            inputs.flags,
        )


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

    #: The law's gains, declared once: each the attribute of its name, shape
    #: (nv,), stacked (B, nv) by the law's batch and handed by name to its
    #: compiled twin.
    GAINS: ClassVar[tuple[Gain, ...]] = ()
    #: The attribute that holds a stateful law's state, one (k,) array that
    #: :meth:`reset` and :meth:`restore` write in place (e.g. ``"rho_hat"``);
    #: "" for a stateless law.
    STATE: ClassVar[str] = ""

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
        """Set the validated internal state in place, as :meth:`reset` does.

        Laws with a state override this.
        """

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


#: Inverse dynamics ``(q, dq, ddq) -> tau`` on a nominal model, in N m: one
#: run's (nv,) arrays or B runs' (B, nv).
InverseDynamics = Callable[[FloatArray, FloatArray, FloatArray], FloatArray]


class Friction(Protocol):
    """Nominal friction F_o as a law adds it: one run's or B runs'.

    :class:`~robust_ctrl.model.friction.JointFriction` for one run,
    :class:`NominalFriction` for a batch: both by
    :func:`~robust_ctrl.model.friction.friction_torque`.
    """

    def torque(self, dq: FloatArray) -> FloatArray:
        """F_o(dq), the shape of ``dq`` ((nv,) or (B, nv)), in N m."""
        ...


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
        return friction_torque(self.viscous, self.coulomb, V, self.direction(V))

    def arrays(self, smoothing: bool = True) -> dict[str, FloatArray]:
        """The coefficients for a compiled twin: viscous, coulomb (and smoothing)."""
        arrays = {"viscous": self.viscous, "coulomb": self.coulomb}
        if smoothing:
            arrays["smoothing"] = self.smoothing
        return arrays


def nominal_key(nominal: NominalModel) -> Hashable:
    """What laws on ``nominal`` must share to batch: its model and Coulomb model."""
    friction = nominal.friction
    return (
        id(nominal.model),
        friction.coulomb_model,
        friction.smoothing_velocity,
    )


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
