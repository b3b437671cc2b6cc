"""The one closed-loop simulator: zero-order-hold control, fixed-step physics.

:func:`simulate` runs one closed loop and :func:`simulate_many` a batch of
them in lockstep; both take their options as one validated
:class:`~robust_ctrl.options.RunOptions` (or its field names as keywords).
The batch walks the run in chunks of :data:`CHUNK` control instants: the
physics state, the reference samples and the controller states live in
chunk-sized buffers, and each run's recorder (:mod:`robust_ctrl.log`) takes
every chunk as it completes, so with ``record="metrics"`` memory does not
grow with the duration.
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np

from robust_ctrl._validation import FloatArray, IntArray, as_vector, check_type, floats
from robust_ctrl.controllers.base import (
    BatchState,
    Controller,
    LawBatch,
    TrackingState,
    batchable,
    law_batch,
)
from robust_ctrl.design.zoh import (
    check_control_period,
    held_mode,
    largest_stable_period,
    zoh_limit,
)
from robust_ctrl.errors import (
    ArgumentTypeError,
    CompiledLoopNotice,
    ConfigurationError,
    ControllerFailed,
    ControlPeriodWarning,
    RunFailed,
    SimulationDiverged,
)
from robust_ctrl.log import LogRecorder, RunSummary, SimulationLog, SummaryRecorder
from robust_ctrl.native import compiled_loop, native_available
from robust_ctrl.options import (
    DEFAULT_COULOMB_SIGN,
    DEFAULT_DIVERGENCE_SPEED,
    DEFAULT_PERIOD,
    MULTIPLE_TOLERANCE,
    RunOptions,
)
from robust_ctrl.physics import (
    BatchLog,
    NativePhysics,
    make_physics,
    native_unsupported,
    rows_of,
)
from robust_ctrl.plant import Plant
from robust_ctrl.reference import Reference, ReferencePoint

# held_mode, largest_stable_period and zoh_limit live in design/zoh.py (the
# zero-order-hold analysis); they stay importable from here
__all__ = [
    "DEFAULT_COULOMB_SIGN",
    "DEFAULT_DIVERGENCE_SPEED",
    "DEFAULT_PERIOD",
    "ControlPeriodWarning",
    "ControllerFailed",
    "Outcome",
    "RunSummary",
    "SimulationDiverged",
    "SimulationLog",
    "held_mode",
    "largest_stable_period",
    "simulate",
    "simulate_many",
    "zoh_limit",
]

#: Control instants per chunk of a run: the physics state, reference samples
#: and controller states are held for this many instants at a time.
CHUNK = 4096
#: Most control instants in a run: beyond 2^53 the instant count k, and so
#: the time k T, is no longer exact in float64.
MAX_INSTANTS = 2**53
#: Reference samples the encoder-resolution check reads over a run.
ENCODER_CHECK_SAMPLES = 4097

#: Events of the compiled loop's ``run`` (see native.compiled_loop).
_CHUNK_WALKED, _NON_FINITE_TORQUE, _DIVERGED, _LAST_INSTANT = range(4)

#: What a run of a batch ends with: its log (``record="full"``), its summary
#: (``record="metrics"``), or the failure that ended it (carrying either).
Outcome = SimulationLog | RunSummary | RunFailed


def simulate(
    plant: Plant,
    controller: Controller,
    reference: Reference,
    duration: float,
    *,
    q0: FloatArray | None = None,
    dq0: FloatArray | None = None,
    options: RunOptions | None = None,
    **overrides: Any,
) -> SimulationLog | RunSummary:
    """Run one closed loop from t = 0 to ``duration``.

    At every control instant the sensor measures the true state, the
    controller computes a torque from the measurement (``delay`` periods old),
    the plant's effort limits clip it, and the torque is held while the
    physics takes ``control_period / physics_step`` fixed steps (or, with
    ``physics_step="auto"``, the substeps its tolerance needs).

    Args:
        plant: The true robot.
        controller: The law under test; :meth:`Controller.reset` is called first.
        reference: Desired trajectory.
        duration: Simulated time, in s: a whole number of control periods
            (see :func:`simulate_many`).
        q0: Initial configuration, shape (nq,); the reference's when None.
        dq0: Initial velocity, shape (nv,); the reference's when None.
        options: How to simulate; :class:`RunOptions` defaults when None.
        **overrides: :class:`RunOptions` fields that replace those of
            ``options`` (e.g. ``control_period=1e-3``).

    Returns:
        The log, or with ``record="metrics"`` the :class:`RunSummary`.

    Raises:
        TypeError: If an argument is not of its type (see
            :func:`simulate_many`).
        ConfigurationError: On inconsistent arguments (sizes, periods,
            durations, names, unknown options, a ``delay`` as long as the run).
        SimulationDiverged: If the state becomes non-finite or faster than
            ``divergence_speed``; carries the time, joint and partial log.
        ControllerFailed: If the controller raised; the exception is its
            ``__cause__`` and it carries the partial log.

    Warns:
        ControlPeriodWarning: If the control period is likely unstable.
    """
    (outcome,) = simulate_many(
        plant,
        [controller],
        reference,
        duration,
        q0=q0,
        dq0=dq0,
        options=options,
        **overrides,
    )
    if isinstance(outcome, RunFailed):
        raise outcome
    return outcome


def simulate_many(
    plant: Plant | Sequence[Plant],
    controllers: Sequence[Controller],
    reference: Reference,
    duration: float,
    *,
    q0: FloatArray | None = None,
    dq0: FloatArray | None = None,
    options: RunOptions | None = None,
    **overrides: Any,
) -> list[Outcome]:
    """Run several controllers, each in its own closed loop, on its plant.

    The runs advance in lockstep: the physics of all of them is one batched
    step (:mod:`robust_ctrl.physics`; natively one call per period for every
    plant, spread over the cores the process may use), and the runs of each law
    compute in one call (:class:`~robust_ctrl.controllers.base.LawBatch`,
    arrays (B, nv); laws without a batch, and subclasses that do not define
    their own, compute run by run). On the native engine (Euclidean
    joints) the loop runs compiled between events
    (:func:`robust_ctrl.native.compiled_loop`): every law with a compiled
    twin (the built-in laws, any switching) computes there, a law without
    one (a user's) is called back in Python for its runs only, and sensed
    or delayed runs are measured in Python row by row (numpy's noise, the
    same bits). Each outcome says which engine stepped it and whether its
    law ran compiled (``engine``, ``compiled``); a part that runs in Python
    is said once (:class:`~robust_ctrl.errors.CompiledLoopNotice`), as is
    a batch that ``engine="auto"`` puts on the Python engine (a plant with
    a disturbance callback). Each run is bit for bit what :func:`simulate`
    gives for it alone, on either path (tanh switching: to libm's rounding
    of tanh, within 1e-12). A run that diverges, or whose
    controller raises, stops there and does not disturb the others.

    A ``duration`` that is not a whole number of control periods (relative
    tolerance 1e-9) is refused, not shortened: the error gives the two
    nearest durations that are. So is a run whose full log would not fit
    in the memory available, before anything is allocated.

    Args:
        plant: The true robot of every run, or one per run (a sequence as
            long as ``controllers``, all on the same joints; runs that share
            a plant may pass the same object).
        controllers: One law per run; each is reset first.
        reference: Desired trajectory, shared.
        duration: Simulated time, in s; a whole number >= 1 of control periods.
        q0: Initial configuration, shape (nq,) for every run or (B, nq), one
            per run; the reference's at t = 0 when None.
        dq0: Initial velocity, shape (nv,) or (B, nv); the reference's at
            t = 0 when None.
        options: How to simulate (periods, integrator, sensor, recording, ...);
            :class:`RunOptions` defaults when None.
        **overrides: :class:`RunOptions` fields that replace those of
            ``options``.

    Returns:
        Per controller, its :class:`SimulationLog` (``record="full"``) or
        :class:`RunSummary` (``record="metrics"``), or the
        :class:`SimulationDiverged` or :class:`ControllerFailed` that ended
        it, which carries the log or summary up to the failure.

    Raises:
        TypeError: If ``plant``, a controller, ``reference`` or ``options``
            is not of its type (the message names it).
        ConfigurationError: On inconsistent arguments (sizes, periods,
            durations, names, unknown options, plants on other joints), the
            same controller instance twice in ``controllers`` (the runs
            would share its state), a
            ``delay`` of as many control periods as the run has, sensor
            options that cannot apply to the run, or a full log larger than
            the memory available.

    Warns:
        ControlPeriodWarning: If the control period is likely unstable.
    """
    check_type(
        "options",
        options,
        RunOptions,
        "robust_ctrl.RunOptions or None",
        optional=True,
        hint=" (pass single options as keywords, e.g. delay=1, or "
        "options=RunOptions(delay=1))",
    )
    run_options = (RunOptions() if options is None else options).replace(**overrides)
    return _Batch(plant, controllers, reference, duration, q0, dq0, run_options).run()


def instants_of(duration: float, period: float) -> int:
    """Control periods in ``duration``: a whole number, >= 1.

    Raises:
        ConfigurationError: If ``duration`` is not finite and positive, is
            shorter than one period, is more than :data:`MAX_INSTANTS`
            periods, or is not a whole number of periods (relative tolerance
            1e-9); the message gives the nearest valid ones.
    """
    try:
        value = float(duration)
    except (TypeError, ValueError):
        value = math.nan
    if isinstance(duration, bool) or not math.isfinite(value) or value <= 0.0:
        raise ConfigurationError(
            f"duration must be a finite number > 0, in s, got {duration!r}"
        )
    duration = value
    ratio = duration / period
    # not ``ratio > MAX_INSTANTS``: that is False for NaN
    if not ratio <= MAX_INSTANTS:
        raise ConfigurationError(
            f"duration ({duration:g} s) must be at most {MAX_INSTANTS} control "
            f"periods ({period:g} s), got {ratio:.3g} periods"
        )
    n = round(ratio)
    if n < 1:
        raise ConfigurationError(
            f"duration ({duration:g} s) is shorter than one control period "
            f"({period:g} s)"
        )
    if abs(n * period - duration) > MULTIPLE_TOLERANCE * duration:
        below, above = math.floor(ratio), math.ceil(ratio)
        nearest = " or ".join(
            f"{count * period:.12g} s" for count in (below, above) if count >= 1
        )
        raise ConfigurationError(
            f"duration ({duration:.12g} s) is not a whole number of control "
            f"periods ({period:g} s); use {nearest} (it is refused, not "
            "shortened)"
        )
    return n


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation, or None if unknown."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _check_types(
    plant: Plant | Sequence[Plant],
    controllers: Sequence[Controller],
    reference: Reference,
) -> list[Plant]:
    """Refuse arguments of the wrong type, and a controller given twice.

    Returns:
        The plant of each run.

    Raises:
        TypeError: Naming the argument (``controllers[i]`` for a law,
            ``plant[i]`` for a plant) and the type it expects.
        ConfigurationError: If ``controllers`` is empty or holds one
            instance twice (the runs would share, and each advance, its
            state), or ``plant`` holds another number of plants or plants on
            other joints than the first.
    """
    if isinstance(plant, Plant | str) or not isinstance(plant, Sequence):
        check_type("plant", plant, Plant, "robust_ctrl.Plant or a sequence of them")
    check_type("reference", reference, Reference, "robust_ctrl.reference.Reference")
    if isinstance(controllers, Controller) or not isinstance(controllers, Sequence):
        raise ArgumentTypeError(
            f"controllers must be a sequence of Controller, got "
            f"{type(controllers).__name__}"
        )
    if not controllers:
        raise ConfigurationError("controllers must hold at least one controller")
    first: dict[int, int] = {}
    for i, controller in enumerate(controllers):
        check_type(
            f"controllers[{i}]", controller, Controller, "robust_ctrl.Controller"
        )
        j = first.setdefault(id(controller), i)
        if j != i:
            raise ConfigurationError(
                f"controllers[{i}] is the same instance as controllers[{j}] "
                f"({type(controller).__name__}): each run needs its own "
                "controller, or the runs share its state; build one per run"
            )
    if isinstance(plant, Plant):
        return [plant] * len(controllers)
    if len(plant) != len(controllers):
        raise ConfigurationError(
            f"plant must be one Plant or one per controller ({len(controllers)}), "
            f"got {len(plant)} plants"
        )
    for i, each in enumerate(plant):
        check_type(f"plant[{i}]", each, Plant, "robust_ctrl.Plant")
        if _joints(each) != _joints(plant[0]):
            raise ConfigurationError(
                f"plant[{i}] has joints {_joints(each)}, plant[0] has "
                f"{_joints(plant[0])}: the runs of a batch share one reference "
                "and one configuration space"
            )
    return list(plant)


def _joints(plant: Plant) -> list[tuple[str, str]]:
    """A plant's degrees of freedom by name, with their joint type where known."""
    model = getattr(plant.dynamics, "model", None)
    kinds = (
        [model.joints[j].shortname() for j in range(1, model.njoints)]
        if model is not None and len(model.joints) - 1 == len(plant.dynamics.dof_names)
        else ["?"] * len(plant.dynamics.dof_names)
    )
    return list(zip(plant.dynamics.dof_names, kinds, strict=True))


def _per_run(
    name: str, value: FloatArray | None, default: FloatArray, runs: int, size: int
) -> FloatArray:
    """An initial state as one row per run, shape (B, size).

    Raises:
        ConfigurationError: Unless ``value`` is None, shape (size,) or
            (B, size), and finite.
    """
    if value is None:
        return np.tile(default, (runs, 1))
    expected = f"shape ({size},) or ({runs}, {size}) (one row per run)"
    array = floats(name, value, expected)
    if array.ndim <= 1:
        return np.tile(as_vector(name, array, size), (runs, 1))
    if array.shape != (runs, size):
        raise ConfigurationError(
            f"{name} must have {expected}, got shape {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        b, j = (int(i[0]) for i in np.nonzero(~np.isfinite(array)))
        raise ConfigurationError(
            f"{name} must be finite, got {array[b, j]} at row {b}, index {j}"
        )
    return array


#: An unbatched run in the hot loop: its index, its law's bound compute and
#: advance, its state log (None when stateless) and the law.
_Lane = tuple[
    int,
    Callable[[TrackingState], FloatArray],
    Callable[[TrackingState, float], None],
    FloatArray | None,
    Controller,
]


class _Group:
    """The runs of one law that compute in one call (a :class:`LawBatch`).

    Attributes:
        runs: The batch's run indices, in order.
        law: Their :class:`LawBatch`.
        rows: ``runs`` as an index into the logs' run axis (a slice where
            evenly spaced, so no copy is taken).
        states: Logged law states of the chunk, shape (C + 1, B0, k), for
            the B0 runs the group started with (None for a stateless law).
        slots: Where the current runs sit among those B0.
    """

    def __init__(
        self, runs: list[int], law: LawBatch, states: FloatArray | None
    ) -> None:
        self.runs, self.law, self.rows = runs, law, rows_of(runs)
        self.states = states
        # a run's column in ``states``, and its controller
        self.slot = {b: i for i, b in enumerate(runs)}
        self.controllers = dict(zip(runs, law.controllers, strict=True))
        self.slots: slice | IntArray = slice(None)

    def without(self, b: int) -> None:
        """Drop run ``b`` (stopped): the rest go on in a rebuilt batch."""
        self.runs = [r for r in self.runs if r != b]
        if self.runs:
            law = law_batch([self.controllers[r] for r in self.runs])
            assert law is not None  # the same controllers batched before
            self.law = law
            self.rows = rows_of(self.runs)
            self.slots = rows_of([self.slot[r] for r in self.runs])

    def state(
        self,
        Q: FloatArray,
        V: FloatArray,
        t: float,
        r: ReferencePoint,
        E: FloatArray,
        DE: FloatArray,
    ) -> BatchState:
        """The group's rows of the period's true states."""
        rows = self.rows
        return BatchState(t, Q[rows], V[rows], r, E[rows], DE[rows])


class _Batch:
    """A batch of closed loops, one plant each, walked in lockstep.

    Set up (:meth:`__init__`: checks, warnings, buffers, engine), then
    :meth:`run`: chunk after chunk, each control instant computes every
    active run's torque (one call per law batch, then the unbatched laws
    run by run), advances the physics one period and checks for
    divergence; a run that fails is stopped (:meth:`_stop`) and its
    recorder closed at that instant; the outcomes are assembled last.
    """

    def __init__(
        self,
        plant: Plant | Sequence[Plant],
        controllers: Sequence[Controller],
        reference: Reference,
        duration: float,
        q0: FloatArray | None,
        dq0: FloatArray | None,
        options: RunOptions,
    ) -> None:
        plants = _check_types(plant, controllers, reference)
        first = plants[0]
        nq, nv = first.nq, first.nv
        period = options.control_period
        for controller in controllers:
            if controller.nv != nv:
                raise ConfigurationError(
                    f"controller has nv = {controller.nv}, plant has nv = {nv} "
                    f"({type(controller).__name__})"
                )
        if reference.nq != nq or reference.nv != nv:
            raise ConfigurationError(
                f"reference has (nq, nv) = ({reference.nq}, {reference.nv}), "
                f"plant has ({nq}, {nv})"
            )
        n = instants_of(duration, period)
        if options.delay >= n:
            raise ConfigurationError(
                f"delay ({options.delay} control periods = "
                f"{options.delay * period:g} s) must be shorter than the run "
                f"({n} periods = {n * period:g} s): the controller would only ever "
                "see the measurement at t = 0"
            )
        self.plants, self.reference, self.options = plants, reference, options
        self.dynamics = dynamics = first.dynamics
        self.n, self.nv, self.period = n, nv, period
        # chunk rows 0..C-1 are control instants base..base+C-1; the engine
        # writes row C, which becomes row 0 of the next chunk
        # one chunk length whatever the batch: the on-the-fly metrics add a
        # chunk's integral at a time, so their last bits follow the chunks
        self.chunk = min(CHUNK, n + 1)
        self.base = 0
        self._sample()
        runs = len(controllers)
        self.start = _per_run("q0", q0, self.q_ref[0], runs, nq)
        start_velocity = _per_run("dq0", dq0, self.dq_ref[0], runs, nv)
        if options.sensor is not None:
            # a first pipeline checks the sensor's sizes against the plant
            probe = options.sensor.start(dynamics, period)
            self._check_encoder(probe.resolution)
        sizes = [c.state.shape[0] for c in controllers]
        self._check_memory(runs, nq, nv, sizes)
        if options.check_period:
            check_control_period(plants, controllers, reference, n, period)
        # every run starts from its law's initial state (the check above
        # reads the laws, it does not advance them)
        for controller in controllers:
            controller.reset()
        self.controllers = list(controllers)
        gammas = [c.gamma.copy() for c in controllers]
        names = tuple(dynamics.dof_names)
        settle = options.settle_time_of(n * period)
        if settle > n * period * (1.0 + MULTIPLE_TOLERANCE):
            raise ConfigurationError(
                f"settle_time ({settle:g} s) must not be past the end of the run "
                f"({n * period:g} s): no instant would count as settled"
            )
        self.recorders: list[LogRecorder | SummaryRecorder] = [
            LogRecorder(
                n + 1, options.record_every, nq, nv, k, gamma, names, p.limits, settle
            )
            if options.record == "full"
            else SummaryRecorder(nq, nv, k, gamma, names, p.limits, settle)
            for k, gamma, p in zip(sizes, gammas, plants, strict=True)
        ]
        self.buffer = BatchLog.empty(self.chunk + 1, runs, nq, nv)
        self.buffer.q[0], self.buffer.dq[0] = self.start, start_velocity
        self.states = [np.empty((self.chunk + 1, k)) for k in sizes]
        self.physics = make_physics(
            plants,
            self.buffer,
            options.step,
            options.substeps,
            options.integrator,
            options.coulomb_sign,
            options.engine,
            options.threads,
            options.step_tolerance if options.auto_step else None,
            options.max_substeps,
        )
        self.advance_physics: Callable[[int, float], float] = self.physics.advance
        native = isinstance(self.physics, NativePhysics)
        self.engine = "native" if native else "python"
        if not native and options.engine == "auto" and native_available():
            reason = next(filter(None, map(native_unsupported, plants)), None)
            warnings.warn(
                f"this batch runs on the Python engine, about 10x slower: {reason}",
                CompiledLoopNotice,
                stacklevel=4,
            )
        # per run: whether its law ever computed in Python (SimulationLog.compiled)
        self.in_python = [not native] * runs
        limits = [p.effort_limit for p in plants]
        self.limits = (
            None
            if all(limit is None for limit in limits)
            else np.array([np.full(nv, np.inf) if x is None else x for x in limits])
        )
        sensor = options.sensor
        self.sensors = (
            [sensor.start(p.dynamics, period) for p in plants] if sensor else None
        )
        self.queued = self.sensors is not None or options.delay > 0
        # what the laws see of each run at a row of the compiled loop when
        # sensed or delayed (written by _measure_row): q, dq, the reference
        self.seen = (np.empty((runs, nq)), np.empty((runs, nv)), np.empty((3, nv)))
        self.seen_states: list[TrackingState | None] = [None] * runs
        self.pending: list[deque[TrackingState]] = [
            deque(maxlen=options.delay + 1) for _ in controllers
        ]
        self.groups = self._groups(sizes)
        grouped = {b for group in self.groups for b in group.runs}
        # per unbatched run, what the hot loop touches, bound once
        self.lanes: list[_Lane] = [
            (b, c.compute, c.advance, self.states[b] if sizes[b] else None, c)
            for b, c in enumerate(controllers)
            if b not in grouped
        ]
        self.active = list(range(runs))
        self.rows = [n + 1] * runs
        self.failures: list[RunFailed | None] = [None] * runs
        # the compiled loop, made again whenever a run stops (its laws change),
        # and the laws it calls back to Python
        self.loop: Any = None
        self.stale = True
        self.python_groups: list[_Group] = []
        self.python_lanes: list[_Lane] = []

    def _groups(self, sizes: list[int]) -> list[_Group]:
        """Batch the runs whose laws share a class and a batch key."""
        keys: dict[Any, list[int]] = {}
        for b, controller in enumerate(self.controllers):
            # a probe only: building a batch would rebind the law's state
            if batchable(controller):
                keys.setdefault((type(controller), controller.batch_key()), []).append(
                    b
                )
        groups = []
        for runs in keys.values():
            law = law_batch([self.controllers[b] for b in runs])
            assert law is not None  # each of them batches alone
            k = sizes[runs[0]]
            states = np.empty((self.chunk + 1, len(runs), k)) if k else None
            for i, b in enumerate(runs):
                if states is not None:
                    # the run's recorder reads its column of the group's states
                    self.states[b] = states[:, i]
            groups.append(_Group(runs, law, states))
        return groups

    def _difference(self, Q: FloatArray, targets: FloatArray) -> FloatArray:
        """Targets ⊖ Q row by row; ``targets`` is one row or one per row of Q."""
        dynamics = self.dynamics
        if dynamics.euclidean:
            return targets - Q
        rows = np.broadcast_to(targets, Q.shape)
        return np.array(
            [dynamics.difference(q, z) for q, z in zip(Q, rows, strict=True)]
        ).reshape(Q.shape[0], self.nv)

    def _check_encoder(self, steps: FloatArray) -> None:
        """Refuse an encoder step (nv,) coarser than the reference's motion on a joint.

        The motion is read at up to :data:`ENCODER_CHECK_SAMPLES` instants
        spread over the run, before it starts.
        """
        if not np.any(steps > 0.0):
            return
        count = min(self.n + 1, ENCODER_CHECK_SAMPLES)
        instants = np.unique(np.linspace(0, self.n, count).round().astype(np.int64))
        q_ref = self.reference.sample_many(instants * self.period)[0]
        motion = q_ref.max(axis=0) - q_ref.min(axis=0)
        coarse = (steps > 0.0) & (steps > motion)
        if np.any(coarse):
            j = int(np.flatnonzero(coarse)[0])
            raise ConfigurationError(
                f"sensor.encoder_resolution ({steps[j]:g}) on "
                f"{self.dynamics.dof_names[j]!r} exceeds the reference's motion "
                f"on that joint over the run ({motion[j]:.3g}): every reading "
                "would round to the same few counts"
            )

    def _check_memory(self, runs: int, nq: int, nv: int, sizes: list[int]) -> None:
        """Refuse a full log that cannot fit, before allocating it."""
        if self.options.record != "full":
            return
        every = self.options.record_every
        needed = sum(
            LogRecorder.bytes_needed(self.n + 1, every, nq, nv, k) for k in sizes
        )
        available = available_memory()
        if available is None or needed <= available:
            return
        gib = 2.0**30
        raise ConfigurationError(
            f"the full logs of these {runs} run(s) need {needed / gib:.3g} GiB, "
            f"more than the {available / gib:.3g} GiB of memory available; "
            "pass record='metrics' (--record metrics) to keep only metrics and "
            "final states, or record_every=k (--record-every K) to keep every "
            "k-th instant"
        )

    def _sample(self) -> None:
        """The reference over the chunk that starts at ``self.base``."""
        count = min(self.chunk, self.n + 1 - self.base)
        self.times = np.arange(self.base, self.base + count) * self.period
        self.t_list = self.times.tolist()
        self.q_ref, self.dq_ref, self.ddq_ref = self.reference.sample_many(self.times)

    def run(self) -> list[Outcome]:
        """Every run to its end; per run its log, summary or failure."""
        while not self._chunk():
            for b in self.active:
                self._record(b, self.base + self.chunk)
            q, dq = self.buffer.q, self.buffer.dq
            q[0], dq[0] = q[self.chunk], dq[self.chunk]
            self.base += self.chunk
            self._sample()
        outcomes: list[Outcome] = []
        for b, failure in enumerate(self.failures):
            if failure is None:
                self._record(b, self.rows[b])
                outcomes.append(self._result(b, self.rows[b]))
            else:
                outcomes.append(failure)
        return outcomes

    def _result(self, b: int, count: int) -> SimulationLog | RunSummary:
        """Run b's log or summary of its first ``count`` instants.

        It says what ran and, with the automatic step, the substeps taken.
        """
        result = self.recorders[b].result(
            count, engine=self.engine, compiled=not self.in_python[b]
        )
        counts = self.physics.substep_counts(b)
        return (
            result if counts is None else dataclasses.replace(result, substeps=counts)
        )

    def _record(self, b: int, end: int) -> None:
        """Give run b's recorder its instants from the chunk's start to ``end``."""
        rows = end - self.base
        if rows <= 0:
            return
        q, dq, tau = (
            x[:rows, b] for x in (self.buffer.q, self.buffer.dq, self.buffer.tau)
        )
        q_ref, dq_ref, ddq_ref = (
            self.q_ref[:rows],
            self.dq_ref[:rows],
            self.ddq_ref[:rows],
        )
        self.recorders[b].take(
            self.base,
            self.times[:rows],
            q,
            dq,
            q_ref,
            dq_ref,
            ddq_ref,
            self._difference(q, q_ref),
            dq_ref - dq,
            tau,
            self.states[b][:rows],
        )

    def _stop(
        self,
        b: int,
        count: int,
        failure: type[RunFailed],
        message: str,
        t: float,
        joint: int,
    ) -> RunFailed:
        """End run b after its first ``count`` instants with ``failure``."""
        self.active.remove(b)
        self.stale = True
        self.lanes = [lane for lane in self.lanes if lane[0] != b]
        for group in self.groups:
            if b in group.runs:
                group.without(b)
        self.groups = [group for group in self.groups if group.runs]
        self.rows[b] = count
        self._record(b, count)
        # nothing writes a stopped run's torques again: zero them, so its
        # parked row is not driven by what is left in the buffer
        self.buffer.tau[:, b] = 0.0
        outcome = failure(message, t, joint, self._result(b, count))
        self.failures[b] = outcome
        return outcome

    def _controller_failed(
        self, b: int, k: int, t: float, stage: str, error: Exception
    ) -> None:
        controller = self.controllers[b]
        failure = self._stop(
            b,
            k,
            ControllerFailed,
            f"{type(controller).__name__}.{stage} raised "
            f"{type(error).__name__}: {error} at t = {t:.6g} s",
            t,
            -1,
        )
        # as ``raise failure from error`` would, for a failure returned
        failure.__cause__, failure.__suppress_context__ = error, True

    def _non_finite_torques(self, k: int, t: float, tau: FloatArray) -> None:
        for b in tuple(self.active):
            bad = ~np.isfinite(tau[b])
            if bad.any():
                self._stop(
                    b,
                    k,
                    SimulationDiverged,
                    f"controller returned a non-finite torque {tau[b]} at "
                    f"t = {t:.6g} s",
                    t,
                    int(np.flatnonzero(bad)[0]),
                )

    def _measure(
        self, b: int, x: TrackingState, q_d: FloatArray, dq_d: FloatArray
    ) -> TrackingState:
        """What run b's controller sees of true state ``x``: sensed, delayed."""
        sensors = self.sensors
        # x.q and x.dq are rows of the chunk buffer, rewritten a chunk later:
        # a state held back by a delay that long would read the new ones
        q, dq = x.q.copy(), x.dq.copy()
        if sensors is not None:
            q_m, dq_m = sensors[b].measure(q, dq)
            x = TrackingState(
                x.t,
                q_m,
                dq_m,
                x.reference,
                self.dynamics.difference(q_m, q_d),
                dq_d - dq_m,
            )
        else:
            x = x._replace(q=q, dq=dq)
        pending = self.pending[b]
        pending.append(x)
        return pending[0]

    def _grouped_state(
        self,
        group: _Group,
        t: float,
        r: ReferencePoint,
        Q,
        V,
        E,
        DE,
        q_d,
        dq_d,
        measured: bool = False,
    ) -> BatchState:
        """A group's states at this instant, as its laws see them.

        With ``measured``, the compiled loop measured the row already
        (:meth:`_measure_row`): each run is measured once per instant.
        """
        if not self.queued:
            return group.state(Q, V, t, r, E, DE)
        seen = [
            cast(TrackingState, self.seen_states[b])
            if measured
            else self._measure(
                b, TrackingState(t, Q[b], V[b], r, E[b], DE[b]), q_d, dq_d
            )
            for b in group.runs
        ]
        # every run of a batch is delayed alike: one time, one reference
        return BatchState(
            seen[0].t,
            np.array([x.q for x in seen]),
            np.array([x.dq for x in seen]),
            seen[0].reference,
            np.array([x.e for x in seen]),
            np.array([x.de for x in seen]),
        )

    def _ungroup(
        self,
        group: _Group,
        x: BatchState,
        j: int,
        k: int,
        t: float,
        tau,
        advance_only: bool = False,
    ) -> None:
        """Run a group's laws one by one from instant k on (its batch raised).

        At instant k each run takes its row of ``x``, the states its batch
        saw (only to advance, with ``advance_only``: the batch computed its
        torques); the lanes start with the next instant.
        """
        self.groups.remove(group)
        # the compiled loop's groups change: it is built again
        self.stale = True
        lanes: list[_Lane] = []
        for b in group.runs:
            c = self.controllers[b]
            state_log = self.states[b] if self.states[b].shape[1] else None
            lanes.append((b, c.compute, c.advance, state_log, c))
        self.lanes = self.lanes + lanes
        for i, lane in enumerate(lanes):
            seen = TrackingState(x.t, x.q[i], x.dq[i], x.reference, x.e[i], x.de[i])
            if not advance_only:
                self._lane_step(lane, seen, j, k, t, tau)
                continue
            try:
                lane[2](seen, self.period)
            except Exception as error:
                self._controller_failed(lane[0], k, t, "advance", error)

    def _compute_groups(
        self,
        j: int,
        k: int,
        t: float,
        r: ReferencePoint,
        Q,
        V,
        E,
        DE,
        q_d,
        dq_d,
        tau,
        groups: Sequence[_Group] | None = None,
        measured: bool = False,
    ) -> None:
        """The groups' torques at instant k (chunk row j), and their advance.

        Every group, or ``groups``; ``measured`` as for :meth:`_grouped_state`.
        """
        last = k >= self.n
        for group in tuple(self.groups if groups is None else groups):
            x = self._grouped_state(group, t, r, Q, V, E, DE, q_d, dq_d, measured)
            law = group.law
            try:
                torques = law.compute(x)
            except Exception:
                # a batch raised: the laws, run by run, say which of them
                self._ungroup(group, x, j, k, t, tau)
                continue
            tau[group.rows] = torques
            if group.states is not None:
                group.states[j, group.slots] = law.state
            if not last:
                state = law.state
                saved = None if state is None else state.copy()
                try:
                    law.advance(x, self.period)
                except Exception:
                    # back to where the batch was, then the laws one by one
                    # say which of them raises
                    if state is not None:
                        state[...] = saved
                    self._ungroup(group, x, j, k, t, tau, advance_only=True)

    def _lane_step(
        self, lane: _Lane, measured: TrackingState, j: int, k: int, t: float, tau
    ) -> None:
        """One unbatched run's torque at instant k (chunk row j), and its advance."""
        b, compute, advance, state_log, controller = lane
        nv = self.nv
        try:
            torque = compute(measured)
        except Exception as error:
            self._controller_failed(b, k, t, "compute", error)
            return
        if getattr(torque, "shape", None) != (nv,):
            # a law's bug, not the plant's: no joint to blame
            self._stop(
                b,
                k,
                ControllerFailed,
                f"{type(controller).__name__}.compute returned a torque of shape "
                f"{getattr(torque, 'shape', type(torque).__name__)}, "
                f"expected ({nv},), at t = {t:.6g} s",
                t,
                -1,
            )
            return
        tau[b] = torque
        if state_log is not None:
            state_log[j] = controller.state
        if k < self.n:
            try:
                advance(measured, self.period)
            except Exception as error:
                self._controller_failed(b, k, t, "advance", error)

    def _chunk(self) -> bool:
        """Walk the chunk at ``self.base``; True when every run has ended.

        Row by row in Python, or, on the native engine, in the compiled
        loop until an event (a non-finite torque, a run stopped by a Python
        law, a divergence), which the Python rows' own code then takes.
        """
        count = len(self.times)
        j = 0
        while j < count:
            if self.stale:
                self.loop, self.stale = self._compiled_loop(), False
            if self.loop is not None:
                j, event, peak = self.loop.run(
                    j, count, self.base, self.q_ref, self.dq_ref, self.ddq_ref
                )
                if event == _CHUNK_WALKED:
                    return False
                if event == _LAST_INSTANT:
                    return True
                ended = (
                    self._rest_of_row(j)
                    if event == _NON_FINITE_TORQUE
                    else self._after_step(j, peak)
                )
            else:
                self._control_row(j)
                ended = self._rest_of_row(j)
            if ended:
                return True
            j += 1
        return False

    def _compiled_loop(self) -> Any:
        """The compiled loop of this batch, or None where the Python rows run.

        On the native engine with Euclidean joints: every law batch with a
        compiled twin (:meth:`LawBatch.native`) computes there; the other
        laws (a batch without a twin, the runs that compute one by one) are
        called back for their runs only (:meth:`_python_row`), and a sensed
        or delayed batch is measured row by row in Python
        (:meth:`_measure_row`). A run whose law computes in Python is
        recorded so (``SimulationLog.compiled``), and said once.
        """
        if not isinstance(self.physics, NativePhysics):
            return None
        if not self.dynamics.euclidean:
            self._in_python(
                self.active,
                "the compiled loop takes Euclidean joints only (a continuous "
                "joint's configuration is a circle)",
                "the physics stays compiled, every law runs in Python",
            )
            return None
        laws, python = [], []
        for group in self.groups:
            native = group.law.native()
            if native is None:
                python.append(group)
                continue
            slots = [group.slot[b] for b in group.runs]
            laws.append((native, group.runs, slots, group.states))
        self.python_groups = python
        self.python_lanes = list(self.lanes)
        for group in python:
            name = type(group.law).__name__
            self._in_python(group.runs, f"{name} has no compiled twin")
        for lane in self.python_lanes:
            self._in_python(
                [lane[0]],
                f"{type(lane[4]).__name__} computes run by run (no batch, so no "
                "compiled twin)",
            )
        return compiled_loop(
            self.physics.stepper,
            laws,
            self.limits,
            self.options.divergence_speed,
            self.period,
            self.n,
            python=self._python_row if python or self.python_lanes else None,
            measure=self._measure_row if self.queued else None,
            seen=self.seen,
        )

    def _in_python(
        self,
        runs: Sequence[int],
        why: str,
        rest: str = "the physics and the other laws stay compiled",
    ) -> None:
        """Record that ``runs``' laws compute in Python, and say why (once).

        Args:
            runs: The runs, indices in the batch.
            why: What keeps their laws out of the compiled loop.
            rest: What still runs compiled.
        """
        fresh = [b for b in runs if not self.in_python[b]]
        if not fresh:
            return
        for b in fresh:
            self.in_python[b] = True
        warnings.warn(
            f"{why}: its runs' torques are computed in Python; {rest}",
            CompiledLoopNotice,
            stacklevel=2,
        )

    def _measure_row(self, j: int) -> float:
        """What every active run's law sees at chunk row j, for the compiled loop.

        Each run is measured once (its sensor's noise drawn from its own
        stream by numpy, its delay queue advanced); the seen states go into
        :attr:`seen` for the compiled laws and :attr:`seen_states` for the
        Python ones. Returns the time of what the laws see (earlier under a
        delay), in s.
        """
        t = self.t_list[j]
        q_d, dq_d = self.q_ref[j], self.dq_ref[j]
        r = ReferencePoint(q_d, dq_d, self.ddq_ref[j])
        Q, V = self.buffer.q[j], self.buffer.dq[j]
        # Euclidean joints (the compiled loop's): q_d ⊖ q is q_d - q
        E, DE = q_d - Q, dq_d - V
        seen_q, seen_dq, reference = self.seen
        x = None
        for b in self.active:
            x = self._measure(
                b, TrackingState(t, Q[b], V[b], r, E[b], DE[b]), q_d, dq_d
            )
            seen_q[b], seen_dq[b] = x.q, x.dq
            self.seen_states[b] = x
        if x is None:
            return t
        # every run is delayed alike: one time, one reference
        reference[0], reference[1], reference[2] = x.reference
        return x.t

    def _python_row(self, j: int) -> bool:
        """The torques at chunk row j of the laws without a compiled twin.

        Called back by the compiled loop for those runs only (the others
        compute there). Returns True when a run stopped or a batch gave up:
        the loop then hands the row back and is built again.
        """
        k, t = self.base + j, self.t_list[j]
        q_d, dq_d = self.q_ref[j], self.dq_ref[j]
        r = ReferencePoint(q_d, dq_d, self.ddq_ref[j])
        log = self.buffer
        Q, V, tau = log.q[j], log.dq[j], log.tau[j]
        E, DE = q_d - Q, dq_d - V  # Euclidean joints, as in _measure_row
        queued = self.queued
        self._compute_groups(
            j, k, t, r, Q, V, E, DE, q_d, dq_d, tau, self.python_groups, queued
        )
        for lane in self.python_lanes:
            b = lane[0]
            measured = (
                cast(TrackingState, self.seen_states[b])
                if queued
                else TrackingState(t, Q[b], V[b], r, E[b], DE[b])
            )
            self._lane_step(lane, measured, j, k, t, tau)
        return self.stale

    def _control_row(self, j: int) -> None:
        """Every active run's torque at chunk row j (and its law advanced)."""
        k = self.base + j
        t = self.t_list[j]
        q_d, dq_d = self.q_ref[j], self.dq_ref[j]
        r = ReferencePoint(q_d, dq_d, self.ddq_ref[j])
        log = self.buffer
        Q, V, tau = log.q[j], log.dq[j], log.tau[j]
        E = self._difference(Q, q_d)
        DE = dq_d - V
        # the lanes as they stand: a group that gives up computes its
        # runs' torques for this instant itself
        lanes = self.lanes
        if self.groups:
            self._compute_groups(j, k, t, r, Q, V, E, DE, q_d, dq_d, tau)
        queued, measure, lane_step = self.queued, self._measure, self._lane_step
        for lane in lanes:
            b = lane[0]
            measured = TrackingState(t, Q[b], V[b], r, E[b], DE[b])
            if queued:
                measured = measure(b, measured, q_d, dq_d)
            lane_step(lane, measured, j, k, t, tau)

    def _rest_of_row(self, j: int) -> bool:
        """Row j's torques clipped, then one physics step; True when all ended."""
        k, t = self.base + j, self.t_list[j]
        tau = self.buffer.tau[j]
        limits = self.limits
        # clipping would hide an infinite torque; unclipped, a non-finite
        # torque reaches the velocities and the divergence check after the step
        if limits is not None or k == self.n:
            if not math.isfinite(tau.sum()):
                self._non_finite_torques(k, t, tau)
            if limits is not None:
                np.clip(tau, -limits, limits, out=tau)
        if not self.active or k == self.n:
            return True
        peak = self.advance_physics(j, t)
        # NaN fails every comparison, so the peak catches both; a finite V
        # after a step implies finite stages, hence a finite Q
        if peak <= self.options.divergence_speed:
            return False
        return self._after_step(j, peak)

    def _after_step(self, j: int, peak: float) -> bool:
        """Stop the runs row j's step took past the limit; True when all ended."""
        k, t = self.base + j, self.t_list[j]
        period, speed = self.period, self.options.divergence_speed
        log_q, log_dq, tau = self.buffer.q, self.buffer.dq, self.buffer.tau[j]
        if self.limits is None and not math.isfinite(tau.sum()):
            self._non_finite_torques(k, t, tau)
        for b in tuple(self.active):
            fine = np.abs(log_dq[j + 1, b]) <= speed
            if fine.all():
                continue
            joint = int(np.flatnonzero(~fine)[0])
            self._stop(
                b,
                k + 1,
                SimulationDiverged,
                f"simulation diverged at t = {t + period:.6g} s on "
                f"{self.dynamics.dof_names[joint]!r} (index {joint}, "
                f"dq = {log_dq[j + 1, b, joint]:.3g}, limit {speed:g})",
                t + period,
                joint,
            )
        if not self.active:
            return True
        # a stopped run's row would go on diverging: park it at the start
        for b, failure in enumerate(self.failures):
            if failure is not None:
                log_q[j + 1, b], log_dq[j + 1, b] = self.start[b], 0.0
        return False
