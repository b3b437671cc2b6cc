"""The simulator's one loop: a batch of closed loops walked in lockstep.

:class:`Batch` (behind :func:`~robust_ctrl.closed_loop.simulate_many`) runs
chunks of :data:`CHUNK` control instants: zero-order-hold control of its law
groups and lanes (:mod:`.lanes`), the sensor and delay, the effort limits,
one physics period, the divergence check; natively, the rows between events
run in the compiled loop (:func:`robust_ctrl.native.compiled_loop`).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.analysis.zoh import check_control_period
from robust_ctrl.closed_loop.inputs import (
    check_encoder,
    check_memory,
    check_types,
    instants_of,
    per_run,
)
from robust_ctrl.closed_loop.lanes import Lane, LawGroup
from robust_ctrl.controllers.base import (
    BatchState,
    Controller,
    TrackingState,
    batchable,
    law_batch,
)
from robust_ctrl.engine.log import (
    LogRecorder,
    RunSummary,
    SimulationLog,
    SummaryRecorder,
)
from robust_ctrl.engine.options import MULTIPLE_TOLERANCE, RunOptions
from robust_ctrl.engine.physics import (
    BatchLog,
    NativePhysics,
    make_physics,
    native_unsupported,
)
from robust_ctrl.errors import (
    CompiledLoopNotice,
    ConfigurationError,
    ControllerFailed,
    RunFailed,
    SimulationDiverged,
)
from robust_ctrl.model.plant import Plant
from robust_ctrl.native import extension
from robust_ctrl.native.extension import compiled_loop, native_available
from robust_ctrl.reference.base import Reference, ReferencePoint

#: Control instants per chunk: physics, reference and law states held at a time.
CHUNK = 4096


#: What a run of a batch ends with: its log (``record="full"``), its summary
#: (``record="metrics"``), or the failure that ended it (carrying either).
Outcome = SimulationLog | RunSummary | RunFailed


class Batch:
    """A batch of closed loops, one plant each, walked in lockstep.

    Set up (:meth:`__init__`: checks, warnings, buffers, engine), then
    :meth:`run`: each control instant computes every active run's torque
    (one call per law batch, then the lanes run by run), advances the
    physics one period and checks for divergence; a run that fails is
    stopped (:meth:`_stop`), its recorder closed at that instant.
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
        plants = check_types(plant, controllers, reference)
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
        self.start = per_run("q0", q0, self.q_ref[0], runs, nq)
        start_velocity = per_run("dq0", dq0, self.dq_ref[0], runs, nv)
        if options.sensor is not None:
            # a first pipeline checks the sensor's sizes against the plant
            probe = options.sensor.start(dynamics, period)
            check_encoder(probe.resolution, reference, n, period, dynamics.dof_names)
        sizes = [c.state.shape[0] for c in controllers]
        # a plant's motor logs its applied torque too: nv more per row
        motors = [p.motor is not None and not p.motor.is_ideal for p in plants]
        widths = [k + nv * m for k, m in zip(sizes, motors, strict=True)]
        check_memory(options, n, runs, nq, nv, widths)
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
        every = options.record_every
        self.recorders: list[LogRecorder | SummaryRecorder] = [
            LogRecorder(n + 1, every, nq, nv, k, gamma, names, p.limits, settle, m)
            if options.record == "full"
            else SummaryRecorder(nq, nv, k, gamma, names, p.limits, settle)
            for k, gamma, p, m in zip(sizes, gammas, plants, motors, strict=True)
        ]
        self.buffer = BatchLog.empty(self.chunk + 1, runs, nq, nv, any(motors))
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
        # what the laws see of each run at a row of the compiled loop when sensed
        # or delayed (written by _measure_row): q, dq, and q_d, dq_d, ddq_d end to end
        self.seen = (
            np.empty((runs, nq)),
            np.empty((runs, nv)),
            np.empty((1, nq + 2 * nv)),
        )
        # each row's errors E, DE, written by the compiled loop (see _python_row)
        self.errors = np.empty((2, runs, nv))
        self.seen_states: list[TrackingState | None] = [None] * runs
        self.pending: list[deque[TrackingState]] = [
            deque(maxlen=options.delay + 1) for _ in controllers
        ]
        self.groups = self._groups(sizes)
        grouped = {b for group in self.groups for b in group.runs}
        # per unbatched run, what the hot loop touches, bound once
        self.lanes: list[Lane] = [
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
        self.python_groups: list[LawGroup] = []
        self.python_lanes: list[Lane] = []

    def _groups(self, sizes: list[int]) -> list[LawGroup]:
        """Batch the runs whose laws share a class and a batch key."""
        keys: dict[Any, list[int]] = {}
        for b, controller in enumerate(self.controllers):
            # a probe only: building a batch stacks the laws' gains and states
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
            groups.append(LawGroup(runs, law, states))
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

    def _sample(self) -> None:
        """The reference over the chunk that starts at ``self.base``."""
        count = min(self.chunk, self.n + 1 - self.base)
        self.times = np.arange(self.base, self.base + count) * self.period
        self.q_ref, self.dq_ref, self.ddq_ref = self.reference.sample_many(self.times)

    def run(self) -> list[Outcome]:
        """Every run to its end; per run its log, summary or failure.

        However the walk ends (Ctrl-C included), each law gets its state back.
        """
        try:
            while not self._chunk():
                for b in self.active:
                    self._record(b, self.base + self.chunk)
                q, dq = self.buffer.q, self.buffer.dq
                q[0], dq[0] = q[self.chunk], dq[self.chunk]
                self.base += self.chunk
                self._sample()
        finally:
            for group in self.groups:
                group.law.write_back()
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
        applied = self.buffer.tau_applied
        references = (self.q_ref, self.dq_ref, self.ddq_ref)
        q_ref, dq_ref, ddq_ref = (x[:rows] for x in references)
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
            applied=None if applied is None else applied[:rows, b],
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
        group: LawGroup,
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
            return group.true_state(Q, V, t, r, E, DE)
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
        group: LawGroup,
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
        # the controllers go on from where the batch was
        group.law.write_back()
        self.groups.remove(group)
        # the compiled loop's groups change: it is built again
        self.stale = True
        lanes: list[Lane] = []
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
        groups: Sequence[LawGroup] | None = None,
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
        self, lane: Lane, measured: TrackingState, j: int, k: int, t: float, tau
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
                if event == extension.CHUNK_WALKED:
                    return False
                if event == extension.LAST_INSTANT:
                    self.physics.finish(j)
                    return True
                ended = (
                    self._rest_of_row(j)
                    if event == extension.NON_FINITE_TORQUE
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

        On the native engine (continuous joints too: the loop takes each
        run's q_d ⊖ q by ``pinocchio::difference``, as :meth:`_difference`):
        every law batch with a compiled twin (:meth:`LawBatch.native`)
        computes there; the other laws (a batch without a twin, the runs
        that compute one by one) are called back for their runs only
        (:meth:`_python_row`), and a sensed or delayed batch is measured row
        by row in Python (:meth:`_measure_row`). A run whose law computes in
        Python is recorded so (``SimulationLog.compiled``), and said once.
        """
        if not isinstance(self.physics, NativePhysics):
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
            errors=self.errors,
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
        t = float(self.times[j])
        q_d, dq_d = self.q_ref[j], self.dq_ref[j]
        r = ReferencePoint(q_d, dq_d, self.ddq_ref[j])
        Q, V = self.buffer.q[j], self.buffer.dq[j]
        E, DE = self._difference(Q, q_d), dq_d - V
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
        np.concatenate(x.reference, out=reference[0])
        return x.t

    def _python_row(self, j: int) -> bool:
        """The torques at chunk row j of the laws without a compiled twin.

        Called back by the compiled loop for those runs only (the others
        compute there). Returns True when a run stopped or a batch gave up:
        the loop then hands the row back and is built again.
        """
        k, t = self.base + j, float(self.times[j])
        q_d, dq_d = self.q_ref[j], self.dq_ref[j]
        r = ReferencePoint(q_d, dq_d, self.ddq_ref[j])
        log = self.buffer
        Q, V, tau = log.q[j], log.dq[j], log.tau[j]
        # the loop's errors of row j (unread when queued: seen states have theirs)
        E, DE = self.errors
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
        t = float(self.times[j])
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
        k, t = self.base + j, float(self.times[j])
        tau = self.buffer.tau[j]
        limits = self.limits
        # clipping would hide an infinite torque; unclipped, a non-finite
        # torque reaches the velocities and the divergence check after the step
        if limits is not None or k == self.n:
            if not math.isfinite(tau.sum()):
                self._non_finite_torques(k, t, tau)
            if limits is not None:
                np.clip(tau, -limits, limits, out=tau)
        if k == self.n:
            self.physics.finish(j)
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
        k, t = self.base + j, float(self.times[j])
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
