"""What a closed-loop run leaves behind: its full log or its summary.

:class:`SimulationLog` is a run sampled at its recorded control instants
(``record="full"``); :class:`RunSummary` is what a ``record="metrics"`` run
keeps: final state and :class:`~robust_ctrl.engine.metrics.TrackingMetrics`
accumulated on the fly, in memory that does not grow with the duration.
:class:`RunningMetrics` is that accumulation; it applies the same trapezoid,
maximum and total variation as :meth:`TrackingMetrics.from_log`, chunk by
chunk. A log's ``.npz`` file (:meth:`SimulationLog.save` and
:meth:`SimulationLog.load`) is :mod:`robust_ctrl.engine.log_file`'s.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.caps import MAX_LOG_BYTES
from robust_ctrl.engine.log_file import ENGINES, SERIES, read_log_file, write_log_file
from robust_ctrl.engine.metrics import (
    TrackingMetrics,
    at_limit,
    control_energy,
    integral_absolute_error,
    integral_squared_error,
    integral_time_absolute_error,
    settled,
    total_variation,
)
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.limits import JointLimits
from robust_ctrl.outputs import require

if TYPE_CHECKING:
    import pandas

__all__ = [
    "ENGINES",
    "SERIES",
    "LogRecorder",
    "RunSummary",
    "RunningMetrics",
    "SimulationLog",
    "SubstepCounts",
    "SummaryRecorder",
    "engines_of",
    "recorded_rows",
]


@dataclass(frozen=True)
class SubstepCounts:
    """Substeps an automatic-step run took per control period.

    Attributes:
        periods: Control periods integrated.
        min: Fewest substeps in one period.
        mean: Substeps per period on average.
        max: Most substeps in one period.
        limit_hits: Periods in which ``max_substeps`` bound the step (its
            error tolerance was not met there).
        rejected: Substeps tried and refused (error or a velocity sign
            change), over the run.
    """

    periods: int
    min: int
    mean: float
    max: int
    limit_hits: int
    rejected: int

    @classmethod
    def from_totals(cls, row: Sequence[float] | FloatArray) -> SubstepCounts | None:
        """From (periods, min, max, total, hits, rejected); None for no period."""
        periods, low, high, total, hits, rejected = (int(x) for x in row)
        if periods == 0:
            return None
        return cls(periods, low, total / periods, high, hits, rejected)


@dataclass(frozen=True)
class SimulationLog:
    """A closed-loop run sampled at its recorded control instants.

    All arrays have T = number of recorded instants rows (``t[0] = 0``, the
    last at the final time); columns are nq for configurations, nv otherwise.
    With ``record_every = k`` the rows are every k-th control instant and the
    last one.

    Attributes:
        t: Times, shape (T,), in s.
        q: True configuration, shape (T, nq).
        dq: True velocity, shape (T, nv).
        q_ref: Desired configuration, shape (T, nq).
        dq_ref: Desired velocity, shape (T, nv).
        ddq_ref: Desired acceleration, shape (T, nv).
        e: True position error ``q_ref ⊖ q``, shape (T, nv).
        de: True velocity error, shape (T, nv).
        tau: Torque commanded over the period that starts at ``t``, after
            the effort limits, (T, nv), in N m: what the joints get when the
            plant's motor is ideal (the paper's), and then the only torque.
        S: Sliding variable ``gamma e + de`` of the true state, (T, nv).
        controller_state: e.g. rho_hat, shape (T, k).
        gamma: The controller's gamma used for S, shape (nv,).
        dof_names: The plant's degree-of-freedom names (nv of them), or None
            when the log was built without them.
        limits: The plant's joint limits (effort: those applied), for the
            saturation and limit metrics; none when None.
        settle_time: From when the settled error is measured, in s; half
            of the last time when None.
        engine: The physics engine the run stepped on, ``"native"`` or
            ``"python"``; None when not known (a log of format 2, or built
            by hand).
        compiled: Whether the run's law computed in the compiled loop at
            every instant; None when not known.
        substeps: With ``physics_step="auto"``, the substeps the run took
            per control period (min / mean / max, hits of ``max_substeps``);
            None for fixed steps. Not saved by :meth:`save`.
        tau_applied: With a plant's motor (:mod:`robust_ctrl.model.motor`),
            the torque the joints got: its mean over the period that starts
            at ``t`` (delayed, rounded, lagged; the last row's over the
            period the last command would start), (T, nv), in N m. None
            when the motor is ideal: the joints got ``tau``.
    """

    t: FloatArray
    q: FloatArray
    dq: FloatArray
    q_ref: FloatArray
    dq_ref: FloatArray
    ddq_ref: FloatArray
    e: FloatArray
    de: FloatArray
    tau: FloatArray
    S: FloatArray
    controller_state: FloatArray
    gamma: FloatArray
    dof_names: tuple[str, ...] | None = None
    limits: JointLimits | None = None
    settle_time: float | None = None
    engine: str | None = None
    compiled: bool | None = None
    substeps: SubstepCounts | None = None
    tau_applied: FloatArray | None = None

    @property
    def applied_torque(self) -> FloatArray:
        """The torque the joints got, in N m; ``tau_applied``, else ``tau``.

        Shape (T, nv), as ``tau``.
        """
        return self.tau if self.tau_applied is None else self.tau_applied

    def truncated(self, rows: int) -> SimulationLog:
        """The first ``rows`` rows of every time series."""
        fields = {name: getattr(self, name)[:rows] for name in SERIES}
        return SimulationLog(
            **fields,
            gamma=self.gamma,
            dof_names=self.dof_names,
            limits=self.limits,
            settle_time=self.settle_time,
            engine=self.engine,
            compiled=self.compiled,
            tau_applied=None if self.tau_applied is None else self.tau_applied[:rows],
        )

    @property
    def t_end(self) -> float:
        """Time of the last recorded instant, in s."""
        return float(self.t[-1])

    @property
    def metrics(self) -> TrackingMetrics:
        """IAE, ISE, peak torque, ... of this log (:meth:`TrackingMetrics.from_log`).

        Raises:
            ValueError: If the log has fewer than two instants.
        """
        return TrackingMetrics.from_log(
            self.t,
            self.e,
            self.tau,
            q=self.q,
            dq=self.dq,
            limits=self.limits,
            settle_time=self.settle_time,
        )

    def to_dataframe(self) -> pandas.DataFrame:
        """The log as a table, one row per recorded instant.

        Columns are ``t`` and, per series, one column per coordinate named
        ``<series>[<dof name>]`` (``q[joint1]``, ``tau[joint1]``, ...) where
        the coordinate is a degree of freedom and the log knows the names,
        else ``<series>[<index>]``; ``controller_state[<index>]``, then
        ``tau_applied[...]`` when the log has it, last. ``gamma`` is in
        ``frame.attrs["gamma"]``.

        Raises:
            ConfigurationError: If pandas is not installed.
        """
        require("pandas", "data", "SimulationLog.to_dataframe")
        import pandas

        nv = self.dq.shape[1]
        names = (
            list(self.dof_names)
            if self.dof_names is not None
            else [str(i) for i in range(nv)]
        )
        columns: dict[str, FloatArray] = {"t": self.t}
        extra = () if self.tau_applied is None else ("tau_applied",)
        for series in (*SERIES[1:], *extra):
            values = getattr(self, series)
            width = values.shape[1]
            labels = (
                names
                if width == nv and series != "controller_state"
                else [str(i) for i in range(width)]
            )
            for label, column in zip(labels, values.T, strict=True):
                columns[f"{series}[{label}]"] = column
        frame = pandas.DataFrame(columns)
        frame.attrs["gamma"] = self.gamma.tolist()
        return frame

    def save(self, path: str | Path) -> None:
        """Write the log to ``path`` as ``.npz``; :meth:`load` reads it back exactly.

        As :func:`~robust_ctrl.engine.log_file.write_log_file`.

        Raises:
            ConfigurationError: If the folder of ``path`` does not exist.
        """
        write_log_file(path, vars(self))

    @classmethod
    def load(cls, path: str | Path) -> SimulationLog:
        """A log written by :meth:`save`, checked before anything is allocated.

        The file may come from anyone: each array's header is read and
        checked first (the dtype the log writes, its number of dimensions,
        no more bytes than the archive holds for it, :data:`MAX_LOG_BYTES`
        in all), then the shapes against each other (every series has the
        rows of ``t``, the widths of ``q`` and ``dq``; ``gamma`` and
        ``dof_names`` have nv entries); only then is it read
        (:func:`~robust_ctrl.engine.log_file.read_log_file`).

        Raises:
            ConfigurationError: If nothing exists at ``path``, it is a folder,
                or it is not a saved log (e.g. an ``.npy`` array or a text
                file, Python objects, an array of another dtype, shape or
                size than a log has); the message names the path and the
                array.
        """
        return cls(**read_log_file(path))


def engines_of(records: Iterable[SimulationLog | RunSummary]) -> str:
    """The engines ``records`` say they ran on: ``"native"``, ``"python"``, or both.

    Both are written ``"native/python"``; records that do not know (None)
    are left out, and "" is returned when none knows.
    """
    return "/".join(sorted({r.engine for r in records if r.engine is not None}))


@dataclass(frozen=True)
class RunSummary:
    """What a ``record="metrics"`` run keeps: final state and metrics.

    Attributes:
        t_end: Time of the last instant recorded, in s.
        q: Configuration there, shape (nq,) (NaN if no instant was recorded:
            a controller that failed at t = 0).
        dq: Velocity there, shape (nv,).
        controller_state: The controller's state there, shape (k,).
        metrics: The metrics of the instants recorded, equal to
            :meth:`TrackingMetrics.from_log` of the full log of the same run
            (to rounding); None when fewer than two instants were recorded.
        gamma: The controller's gamma, shape (nv,).
        instants: Control instants recorded.
        dof_names: The plant's degree-of-freedom names, or None.
        engine: The physics engine, ``"native"`` or ``"python"`` (None: not
            known); as :attr:`SimulationLog.engine`.
        compiled: Whether the law computed in the compiled loop throughout
            (None: not known); as :attr:`SimulationLog.compiled`.
        substeps: With ``physics_step="auto"``, the substeps taken per
            control period; None for fixed steps.
    """

    t_end: float
    q: FloatArray
    dq: FloatArray
    controller_state: FloatArray
    metrics: TrackingMetrics | None
    gamma: FloatArray
    instants: int
    dof_names: tuple[str, ...] | None = None
    engine: str | None = None
    compiled: bool | None = None
    substeps: SubstepCounts | None = None


class RunningMetrics:
    """:class:`TrackingMetrics` of a run fed chunk by chunk, in O(nv) memory.

    Each chunk is joined to the last row of the previous one, so the
    trapezoid and the total variation see every interval exactly once.

    Args:
        nv: Degrees of freedom.
        limits: The plant's joint limits; none when None.
        settle_time: From when the settled error is measured, in s.
    """

    def __init__(
        self, nv: int, limits: JointLimits | None = None, settle_time: float = 0.0
    ) -> None:
        self.instants = 0
        self.last: tuple[float, FloatArray, FloatArray] | None = None
        zero = np.zeros(nv)
        self.iae, self.ise, self.itae = zero.copy(), zero.copy(), zero.copy()
        self.energy, self.tv = zero.copy(), zero.copy()
        self.max_error, self.peak_torque = zero.copy(), zero.copy()
        self.t_start = 0.0
        self.limits = JointLimits.none(nv) if limits is None else limits
        self.settle_time = float(settle_time)
        self.settled_max = np.full(nv, np.nan)
        self.at_limit = np.zeros(nv, dtype=np.int64)
        self.last_at_limit = np.zeros(nv, dtype=np.int64)
        self.excess = [zero.copy(), zero.copy()]
        self.excess_time = [np.full(nv, np.nan), np.full(nv, np.nan)]

    def add(
        self,
        t: FloatArray,
        e: FloatArray,
        tau: FloatArray,
        q: FloatArray | None = None,
        dq: FloatArray | None = None,
    ) -> None:
        """Take instants t (m,), errors e (m, nv), torques tau (m, nv).

        ``q`` (m, nq) and ``dq`` (m, nv), when given, feed the limit metrics.
        """
        if t.shape[0] == 0:
            return
        self._add_verdict_metrics(t, e, tau, q, dq)
        if self.last is None:
            self.t_start = float(t[0])
        else:
            t0, e0, tau0 = self.last
            t = np.concatenate(([t0], t))
            e = np.concatenate((e0[None], e))
            tau = np.concatenate((tau0[None], tau))
        self.instants += t.shape[0] - (self.last is not None)
        self.max_error = np.maximum(self.max_error, np.abs(e).max(axis=0))
        self.peak_torque = np.maximum(self.peak_torque, np.abs(tau).max(axis=0))
        if t.shape[0] > 1:
            # the metrics module's own integrals, over the joined chunk
            self.iae += integral_absolute_error(t, e)
            self.ise += integral_squared_error(t, e)
            self.itae += integral_time_absolute_error(t, e)
            self.energy += control_energy(t, tau)
            self.tv += total_variation(tau)
        self.last = (float(t[-1]), e[-1].copy(), tau[-1].copy())

    def _add_verdict_metrics(
        self,
        t: FloatArray,
        e: FloatArray,
        tau: FloatArray,
        q: FloatArray | None,
        dq: FloatArray | None,
    ) -> None:
        """Settled error, time at the effort limit and limit excess of a chunk."""
        late = settled(t, self.settle_time)
        if np.any(late):
            self.settled_max = np.fmax(self.settled_max, np.abs(e[late]).max(axis=0))
        limited = at_limit(tau, self.limits.effort)
        self.at_limit += limited.sum(axis=0)
        self.last_at_limit = limited[-1].astype(np.int64)
        excesses = (
            None if q is None else self.limits.position_excess(q),
            None if dq is None else self.limits.velocity_excess(dq),
        )
        for i, excess in enumerate(excesses):
            if excess is None:
                continue
            rows = np.argmax(excess, axis=0)
            peak = excess[rows, np.arange(excess.shape[1])]
            # strictly larger: the first time the worst excess is reached
            worse = peak > self.excess[i]
            self.excess[i] = np.where(worse, peak, self.excess[i])
            self.excess_time[i] = np.where(worse, t[rows], self.excess_time[i])

    def result(self) -> TrackingMetrics | None:
        """The metrics so far; None before two instants."""
        if self.instants < 2 or self.last is None:
            return None
        span = self.last[0] - self.t_start
        return TrackingMetrics(
            iae=self.iae.copy(),
            ise=self.ise.copy(),
            itae=self.itae.copy(),
            rms=np.sqrt(self.ise / span),
            max_error=self.max_error.copy(),
            energy=self.energy.copy(),
            peak_torque=self.peak_torque.copy(),
            tv=self.tv.copy(),
            settle_time=self.settle_time,
            settled_max_error=self.settled_max.copy(),
            # the last instant's torque is held after the run: not counted
            saturation=(self.at_limit - self.last_at_limit) / (self.instants - 1),
            position_excess=self.excess[0].copy(),
            position_excess_time=self.excess_time[0].copy(),
            velocity_excess=self.excess[1].copy(),
            velocity_excess_time=self.excess_time[1].copy(),
        )


def recorded_rows(instants: int, every: int) -> int:
    """Rows a log keeps of ``instants`` instants: every k-th and the last."""
    if instants == 0:
        return 0
    last = instants - 1
    return last // every + 1 + (last % every != 0)


class LogRecorder:
    """Builds one run's :class:`SimulationLog` from chunks of instants.

    Rows ``0, k, 2k, ...`` are kept, and the last row taken so far sits in
    the slot after them, where the next kept row overwrites it; so after
    the chunks up to any instant the log ends with that instant.

    Args:
        instants: Control instants of the whole run (T).
        every: k, >= 1.
        nq: Configuration size.
        nv: Velocity size.
        states: Size of the controller's state.
        gamma: The controller's gamma for S, shape (nv,).
        dof_names: The plant's degree-of-freedom names.
        limits: The plant's joint limits, kept with the log.
        settle_time: From when the settled error is measured, in s.

    Raises:
        ConfigurationError: If the log would take more than
            :data:`~robust_ctrl.caps.MAX_LOG_BYTES` (before allocating it):
            such a log could not be loaded again.
    """

    def __init__(
        self,
        instants: int,
        every: int,
        nq: int,
        nv: int,
        states: int,
        gamma: FloatArray,
        dof_names: tuple[str, ...] | None,
        limits: JointLimits | None = None,
        settle_time: float | None = None,
        applied: bool = False,
    ) -> None:
        needed = self.bytes_needed(instants, every, nq, nv, states + nv * applied)
        if needed > MAX_LOG_BYTES:
            raise ConfigurationError(
                f"a full log of {recorded_rows(instants, every)} recorded instants "
                f"takes {needed} bytes, more than MAX_LOG_BYTES = {MAX_LOG_BYTES} "
                "bytes (robust_ctrl.caps); pass record='metrics' (--record "
                "metrics) or record_every=k (--record-every K) with a larger k"
            )
        rows = recorded_rows(instants, every)
        self.every = every
        self.gamma = gamma
        self.dof_names = dof_names
        self.limits, self.settle_time = limits, settle_time
        widths = (nq, nv, nq, nv, nv, nv, nv, nv, states)
        self.t = np.empty(rows)
        self.series = [np.empty((rows, width)) for width in widths]
        self.S = np.empty((rows, nv))
        #: A motor's applied torque (``SimulationLog.tau_applied``), or None.
        self.applied = np.empty((rows, nv)) if applied else None

    @staticmethod
    def bytes_needed(instants: int, every: int, nq: int, nv: int, states: int) -> int:
        """Bytes the arrays of one run's log take."""
        return 8 * recorded_rows(instants, every) * (1 + 2 * nq + 7 * nv + states)

    def take(
        self,
        first: int,
        t: FloatArray,
        *series: FloatArray,
        applied: FloatArray | None = None,
    ) -> None:
        """Take instants ``first, first + 1, ...`` of every series.

        Args:
            first: Index of the chunk's first instant in the run.
            t: Their times, shape (m,).
            *series: q, dq, q_ref, dq_ref, ddq_ref, e, de, tau, controller
                state, each with m rows.
            applied: The motor's applied torque, (m, nv), when the recorder
                keeps it.
        """
        m = t.shape[0]
        if m == 0:
            return
        every, end = self.every, first + m
        start = -(-first // every) * every
        source = slice(start - first, m, every)
        target = slice(start // every, (end - 1) // every + 1)
        kept = list(self.series)
        if self.applied is not None:
            assert applied is not None
            kept.append(self.applied)
            series = (*series, applied)
        self.t[target] = t[source]
        for out, values in zip(kept, series, strict=True):
            out[target] = values[source]
        e, de = series[5], series[6]
        self.S[target] = self.gamma * e[source] + de[source]
        if (end - 1) % every:
            slot = (end - 1) // every + 1
            self.t[slot] = t[-1]
            for out, values in zip(kept, series, strict=True):
                out[slot] = values[-1]
            self.S[slot] = self.gamma * e[-1] + de[-1]

    def result(
        self,
        instants: int,
        engine: str | None = None,
        compiled: bool | None = None,
    ) -> SimulationLog:
        """The log of the first ``instants`` instants (all taken), and what ran."""
        rows = recorded_rows(instants, self.every)
        q, dq, q_ref, dq_ref, ddq_ref, e, de, tau, state = (
            values[:rows] for values in self.series
        )
        return SimulationLog(
            t=self.t[:rows],
            q=q,
            dq=dq,
            q_ref=q_ref,
            dq_ref=dq_ref,
            ddq_ref=ddq_ref,
            e=e,
            de=de,
            tau=tau,
            S=self.S[:rows],
            controller_state=state,
            gamma=self.gamma,
            dof_names=self.dof_names,
            limits=self.limits,
            settle_time=self.settle_time,
            engine=engine,
            compiled=compiled,
            tau_applied=None if self.applied is None else self.applied[:rows],
        )


class SummaryRecorder:
    """Builds one run's :class:`RunSummary` from chunks, in O(nv) memory.

    Args:
        nq: Configuration size.
        nv: Velocity size.
        states: Size of the controller's state.
        gamma: The controller's gamma, shape (nv,).
        dof_names: The plant's degree-of-freedom names.
        limits: The plant's joint limits, for the limit metrics.
        settle_time: From when the settled error is measured, in s.
    """

    def __init__(
        self,
        nq: int,
        nv: int,
        states: int,
        gamma: FloatArray,
        dof_names: tuple[str, ...] | None,
        limits: JointLimits | None = None,
        settle_time: float = 0.0,
    ) -> None:
        self.metrics = RunningMetrics(nv, limits, settle_time)
        self.gamma = gamma
        self.dof_names = dof_names
        self.final = (np.full(nq, np.nan), np.full(nv, np.nan), np.zeros(states))
        self.t_end = 0.0

    def take(
        self,
        first: int,
        t: FloatArray,
        *series: FloatArray,
        applied: FloatArray | None = None,
    ) -> None:
        """Take a chunk of instants; arguments as for :meth:`LogRecorder.take`.

        The metrics read the command ``tau`` (``applied`` is not kept).
        """
        if t.shape[0] == 0:
            return
        q, dq, e, tau, state = (series[i] for i in (0, 1, 5, 7, 8))
        self.metrics.add(t, e, tau, q, dq)
        self.final = (q[-1].copy(), dq[-1].copy(), state[-1].copy())
        self.t_end = float(t[-1])

    def result(
        self,
        instants: int,
        engine: str | None = None,
        compiled: bool | None = None,
    ) -> RunSummary:
        """The summary of the instants taken (``instants`` of them), and what ran."""
        q, dq, state = self.final
        return RunSummary(
            t_end=self.t_end,
            q=q,
            dq=dq,
            controller_state=state,
            metrics=self.metrics.result(),
            gamma=self.gamma,
            instants=instants,
            dof_names=self.dof_names,
            engine=engine,
            compiled=compiled,
        )
