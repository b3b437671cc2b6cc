"""The one door to the compiled engine ``robust_ctrl.native._stepper``.

Everything that touches the extension goes through here: whether it was
built (:func:`native_available`), a Pinocchio model rebuilt in it
(:func:`native_body`, :func:`model_unsupported`), the compiled plant step
(:func:`native_stepper`) and its motors (:func:`native_motor`), the
descriptors of the laws' compiled twins (:class:`NativeLaw`) and the
compiled closed loop (:func:`compiled_loop`). The C++ sources are
``robust_ctrl/native/*`` (bindings, physics, the motor, loop, the
law interface ``law.hpp``) and each law's twin beside its Python module
(``robust_ctrl/controllers/<law>.hpp``), registered there under the key a
:class:`NativeLaw` names (:func:`compiled_laws`).

This module sits below the engines and the controllers: it imports neither.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from robust_ctrl._validation import FloatArray
from robust_ctrl.errors import ConfigurationError

try:
    import robust_ctrl.native._stepper as _stepper
except ImportError:  # built without a compiler: the Python engine runs
    _stepper = None  # type: ignore[assignment]


class NativeLaw(NamedTuple):
    """What the compiled loop needs of a law batch (its compiled twin's input).

    Attributes:
        kind: The twin's key in the extension's law registry
            (:func:`compiled_laws`), e.g. ``"pd_smc"``.
        gains: Per-run gains by name, each (B, nv), read once when the loop
            is built.
        switching: ``"sign"``, ``"sat"``, ``"tanh"``, or ``""`` for none.
        state: The batch's own state array (B, nv), updated in place, or None.
        nominal: The nominal model rebuilt natively (:func:`native_body`),
            for model-based laws.
        flags: The law's own readings by name (e.g. ``{"additive": True}``).
    """

    kind: str
    gains: dict[str, FloatArray]
    switching: str = ""
    state: FloatArray | None = None
    nominal: Any = None
    flags: Mapping[str, bool] = {}


def native_available() -> bool:
    """Whether the compiled engine was built at install."""
    return _stepper is not None


def compiled_laws() -> tuple[str, ...]:
    """The keys of every law with a compiled twin in the extension (none unbuilt)."""
    return () if _stepper is None else tuple(_stepper.LAWS)


def law_rows() -> dict[str, int]:
    """Run-instants each compiled twin has computed in this process, by key.

    A count, not a timing: a test reads it before and after a run to know
    that a law's twin ran. Empty when the extension was not built.
    """
    return {} if _stepper is None else dict(_stepper.law_rows())


def model_unsupported(model: pin.Model) -> str | None:
    """Why the compiled engine cannot rebuild ``model``, or None when it can."""
    if _stepper is None:
        return (
            "the extension robust_ctrl.native._stepper was not built (no C++17 "
            "compiler at install time?); reinstall with one, or from the wheel "
            "(docs/building.md), to enable it"
        )
    for j in range(1, model.njoints):
        kind = model.joints[j].shortname()
        if kind not in _stepper.JOINT_TYPES:
            return (
                f"joint {model.names[j]!r} is a {kind}; the native engine "
                f"rebuilds {', '.join(_stepper.JOINT_TYPES)}"
            )
    return None


def native_body(model: pin.Model) -> Any:
    """``model`` rebuilt in the compiled engine (``_stepper.Body``).

    Its ``rnea(Q, V, A)`` evaluates RNEA on a batch of rows, (B, n) each,
    in one call; its ``aba(q, v, tau)`` is frictionless ABA and
    ``time_aba(q, v, tau, repeats)`` the seconds one such call takes, timed
    inside the extension.

    Raises:
        ConfigurationError: If the engine was not built or cannot rebuild a
            joint (see :func:`model_unsupported`).
    """
    reason = model_unsupported(model)
    if reason is not None:
        raise ConfigurationError(
            f"the native engine cannot rebuild this model: {reason}"
        )
    joints = range(1, model.njoints)
    models = [model.joints[j] for j in joints]
    return _stepper.Body(
        kinds=[m.shortname() for m in models],
        parents=[int(model.parents[j]) for j in joints],
        axes=[_axis(m) for m in models],
        rotations=[model.jointPlacements[j].rotation for j in joints],
        translations=[model.jointPlacements[j].translation for j in joints],
        masses=[model.inertias[j].mass for j in joints],
        levers=[model.inertias[j].lever for j in joints],
        inertias=[model.inertias[j].inertia for j in joints],
        gravity_linear=model.gravity.linear,
        gravity_angular=model.gravity.angular,
        armature=np.asarray(model.armature, dtype=float),
    )


def native_motor(**arguments: Any) -> Any:
    """A plant's motor in the compiled engine (``_stepper.Motor``).

    Its constants as :class:`robust_ctrl.engine.motor_step.MotorTiming`
    computed them (keywords as the signature: ``lag``, ``rate``,
    ``resolution``, ``whole``, ``ends``, ``weights``, ``newer`` and the
    fixed steps' ``offsets``, ``lengths``, ``piece``, ``half``, ``full``,
    ``gain``), handed over as they are: both engines step on the same
    doubles.
    """
    return _stepper.Motor(**arguments)


def native_stepper(**arguments: Any) -> Any:
    """The compiled plant step ``_stepper.Stepper`` (keywords as its signature).

    Called by :class:`robust_ctrl.engine.physics.NativePhysics`, which documents
    and checks the arguments; it holds the batch's logs and its ``advance``
    is called every control period.
    """
    return _stepper.Stepper(**arguments)


def compiled_loop(
    stepper: Any,
    laws: Sequence[tuple[NativeLaw, Sequence[int], Sequence[int], FloatArray | None]],
    limits: FloatArray | None,
    speed: float,
    period: float,
    instants: int,
    python: Callable[[int], bool] | None = None,
    measure: Callable[[int], float] | None = None,
    seen: tuple[FloatArray, FloatArray, FloatArray] | None = None,
    errors: FloatArray | None = None,
) -> Any:
    """The compiled closed loop (``_stepper.ControlLoop``) of a native batch.

    Its ``run(j0, j1, base, q_ref, dq_ref, ddq_ref)`` walks chunk rows j0 to
    j1 - 1: every law's torques (operation for operation its law batch's),
    the effort limits, one physics step; it returns ``(row, event, peak)``
    at the first event, event 0 when row j1 is reached, 1 for a non-finite
    torque at ``row`` (not yet clipped) or a run stopped by a Python law
    (the row's torques in, the rest of the row the caller's), 2 for ``row`` stepped past
    ``speed`` (or to NaN), 3 when the last instant's torques are in.

    Args:
        stepper: The batch's compiled step (:func:`native_stepper`).
        laws: Per law batch: its :class:`NativeLaw`, its runs (indices in
            the batch), their columns in its state log, and that log
            (C + 1, B0, k), or None for a stateless law.
        limits: Effort limits per run, (B, nv), in N m, or None.
        speed: The divergence speed, in rad / s (m / s).
        period: The control period, in s.
        instants: Control periods in the run.
        python: Computes, at chunk row j, the torques of the runs whose laws
            have no twin (writing them into the logs, advancing their
            states); returns True when it stopped a run. None: every law has
            a twin.
        measure: For sensed or delayed runs: writes what the laws see at
            chunk row j into ``seen`` and returns its time, in s. None: the
            laws see the true state.
        seen: With ``measure``: the seen configurations (B, nq), velocities
            (B, nv) and reference (1, nq + 2 nv: q_d, dq_d, ddq_d end to
            end), C-contiguous float64, read by the compiled laws.
        errors: A (2, B, nv) C-contiguous float64 array the loop writes each
            row's errors into before any law computes: ``errors[0]`` the
            position errors q_d ⊖ q (``pinocchio::difference`` on continuous
            joints), ``errors[1]`` the velocity errors dq_d - dq, of what the
            laws see (the seen states under ``measure``). None: kept inside.

    Raises:
        ConfigurationError: If a law's twin refuses its batch, e.g. a gain or
            flag the twin does not read (named), or gains of another shape.
    """
    groups: list[Any] = []
    for law, runs, slots, log in laws:
        try:
            group = _stepper.LawGroup(
                kind=law.kind,
                switching=law.switching,
                runs=list(runs),
                slots=list(slots),
                gains=law.gains,
                state=law.state,
                state_log=log,
                nominal=law.nominal,
                flags=dict(law.flags),
            )
        except ValueError as error:
            # e.g. a gain the twin does not read: law and twin disagree
            raise ConfigurationError(
                f"the compiled twin {law.kind!r} refuses its batch: {error}"
            ) from error
        groups.append(group)
    if python is not None:
        groups.append(_stepper.CallbackGroup(python))
    seen_q, seen_dq, seen_reference = (None, None, None) if seen is None else seen
    return SlicedLoop(
        _stepper.ControlLoop(
            stepper,
            groups,
            limits,
            speed,
            period,
            instants,
            measure=measure,
            seen_q=seen_q,
            seen_dq=seen_dq,
            seen_reference=seen_reference,
            errors=errors,
        )
    )


#: Events of the compiled loop's ``run`` (loop.hpp's ``Event``): row j1
#: reached, a non-finite torque (or a run a Python law stopped), a row
#: stepped past the divergence speed, the last instant's torques in.
CHUNK_WALKED, NON_FINITE_TORQUE, DIVERGED, LAST_INSTANT = range(4)

#: Wall time the compiled loop walks before it hands back to Python, in s.
#: Python acts on a signal (Ctrl-C) only between calls into the extension,
#: and a chunk of a heavy batch takes seconds; slices this long keep the
#: promise of a Ctrl-C acted on within 0.2 s with room for a loaded machine.
SLICE_SECONDS = 0.05


class SlicedLoop:
    """The compiled loop, walked in slices of about :data:`SLICE_SECONDS`.

    The same ``run`` as ``_stepper.ControlLoop`` (see :func:`compiled_loop`):
    a slice ends only between two rows, where the loop would go on with the
    next row anyway, so the arithmetic is the unsliced loop's to the bit.
    The rows per slice follow the measured time of the last slice.

    Args:
        loop: The extension's ``ControlLoop``.
    """

    def __init__(self, loop: Any) -> None:
        self._loop = loop
        self._rows = 16

    def run(
        self,
        j0: int,
        j1: int,
        base: int,
        q_ref: FloatArray,
        dq_ref: FloatArray,
        ddq_ref: FloatArray,
    ) -> tuple[int, int, float]:
        """Walk chunk rows ``j0`` to ``j1 - 1`` until an event, in slices.

        Returns:
            ``(row, event, peak)`` as ``ControlLoop.run`` returns them.
        """
        j = j0
        while True:
            stop = min(j1, j + self._rows)
            started = time.perf_counter()
            j, event, peak = self._loop.run(j, stop, base, q_ref, dq_ref, ddq_ref)
            if event != CHUNK_WALKED or j >= j1:
                return j, event, peak
            elapsed = time.perf_counter() - started
            wanted = self._rows * SLICE_SECONDS / max(elapsed, 1e-9)
            self._rows = max(1, min(2 * self._rows, int(wanted)))


def _axis(joint) -> FloatArray:
    """A joint's axis where it has a free one, else a placeholder."""
    axis = getattr(joint.extract(), "axis", None)
    return np.zeros(3) if axis is None else np.asarray(axis, dtype=float)
