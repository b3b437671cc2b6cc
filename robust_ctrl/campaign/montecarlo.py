"""Monte Carlo robustness campaigns over plants, disturbances and noise.

One seed fixes every draw. The draws are grouped into tasks of
``task_size`` (:data:`TASK_SIZE` at most by default); a task simulates
every controller on each of its draws in one batch
(:func:`~robust_ctrl.closed_loop.simulation.simulate_many`: each run on its draw's
plant, the runs of each law computed together, every plant stepped in one
native call), on any ``concurrent.futures.Executor`` (a process pool by
default, a Dask ``distributed`` client's executor for clusters, see
:func:`~robust_ctrl.campaign.scheduler.connect_scheduler`). The table does not depend
on the grouping: a run in a task of 16 draws is bit for bit the run alone.

Nothing is lost to a fault:

* a run that diverges or fails is a row saying so;
* a process-pool worker that dies (OOM killer, ``kill -9``) costs only the
  task it was running, whose draws become failed rows (``worker died:
  signal 9``; rerun first ``worker_retries`` times, none by default); the
  tasks lost with it (the pool ends every worker) run again on a fresh
  pool (:mod:`robust_ctrl.campaign.pool`);
* a draw an executor never ran or whose result it lost (cancelled, the
  Dask scheduler gone) is no row: once the finished rows are saved,
  :func:`run_campaign` raises :class:`~robust_ctrl.errors.CampaignIncomplete`
  and ``resume=True`` runs exactly the missing draws;
* SIGTERM and SIGINT end every worker, keep the finished rows and leave
  :func:`run_campaign` with ``SystemExit(143)`` / ``KeyboardInterrupt``;
* rows are appended to a sidecar beside the output as each draw finishes
  (flushed to disk), and the finished table, sorted by (draw, controller),
  replaces the output atomically at the end; an existing output is never
  replaced unless asked, nor by a campaign that finished no draw, and
  ``resume=True`` runs only the draws it lacks
  (:mod:`robust_ctrl.campaign.table`).

The table holds every condition of the base study that changes a row's
numbers (duration, periods and step, integrator, Coulomb sign and model,
delay, divergence speed, effort limits and feasibility, spec, digests of
the gains, sensor, reference, initial state and nominal model:
:func:`~robust_ctrl.campaign.draw.study_conditions`; the other fields of the
study cannot change a row, :data:`~robust_ctrl.campaign.draw.NOT_CONDITIONS`)
and every drawn parameter beside the results, and no timings, so the same
seed gives the same table whatever the executor and worker count, and a
resumed campaign is refused under other conditions, or from rows that are
no results, before anything is written.

With a spec, each controller's failure rate is stated with its exact
Clopper-Pearson interval (:meth:`CampaignResult.failure_rates`), and
``target_failure`` stops the campaign once every rate is shown below a target
(:mod:`robust_ctrl.campaign.failure`).
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robust_ctrl._validation import FloatArray, as_positive, at_most
from robust_ctrl.campaign.draw import (
    TASK_SIZE,
    check_study,
    draw_conditions,
    draw_parameters,
    lean_problem,
    require_whole,
    rows_of_failure,
    run_task,
    study_conditions,
    tasks_of,
)
from robust_ctrl.campaign.failure import (
    CONFIDENCE,
    FailureRate,
    FailureTarget,
    TargetOutcome,
    failure_rate,
)
from robust_ctrl.campaign.pool import run_draws
from robust_ctrl.campaign.scheduler import SCHEDULER_TIMEOUT
from robust_ctrl.campaign.table import (
    Row,
    campaign_columns,
    check_table,
    finished_rows,
    open_output,
    read_table,
    table_shape,
)
from robust_ctrl.caps import MAX_WORKERS
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.registry import controller_names, registration
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import (
    CampaignIncomplete,
    ConfigurationError,
)
from robust_ctrl.model.uncertainty import (
    UncertaintyDistribution,
)
from robust_ctrl.model.units import DofUnits


@dataclass(frozen=True)
class CampaignResult:
    """The table of a campaign: one row per (draw, controller).

    Attributes:
        rows: Rows sorted by (draw, controller order).
        controllers: Controller keys, in order.
        nv: Degrees of freedom.
        target: How a campaign run with ``target_failure`` ended (None
            without one).
    """

    rows: list[Row]
    controllers: tuple[str, ...]
    nv: int
    target: TargetOutcome | None = None

    def values(self, controller: str, metric: str = "iae") -> FloatArray:
        """A metric over the runs that finished, shape (runs_ok, nv)."""
        rows = [
            r
            for r in self.rows
            if r["controller"] == controller and r["status"] == "ok"
        ]
        table = [
            [float(str(r[f"{metric}_{j + 1}"])) for j in range(self.nv)] for r in rows
        ]
        return np.array(table, dtype=float).reshape(len(rows), self.nv)

    def failures(self) -> list[Row]:
        """Rows whose run diverged or failed."""
        return [r for r in self.rows if r["status"] != "ok"]

    def failure_rates(self, confidence: float = CONFIDENCE) -> dict[str, FailureRate]:
        """Per controller, the fraction of its draws that fail, with its interval.

        A draw fails when its row's verdict is ``fail`` or its run diverged
        or failed; a missing draw is no draw. Only a judged table has them:
        empty when the rows carry no verdict (a campaign without a spec).

        Args:
            confidence: Of the two-sided Clopper-Pearson interval, in (0, 1).

        Returns:
            Per controller key with rows, its :class:`FailureRate`.
        """
        if not any(r["verdict"] for r in self.rows):
            return {}
        out = {}
        for name in self.controllers:
            mine = [r for r in self.rows if r["controller"] == name]
            if mine:
                failed = sum(1 for r in mine if _failed(r))
                out[name] = failure_rate(failed, len(mine), confidence)
        return out

    def summary(self, metric: str = "iae") -> dict[str, RunStatistics]:
        """Statistics of ``metric`` per controller over the runs that finished."""
        out = {}
        for name in self.controllers:
            failed = sum(
                1 for r in self.rows if r["controller"] == name and r["status"] != "ok"
            )
            out[name] = RunStatistics.of(self.values(name, metric), failed)
        return out

    def format_summary(
        self,
        metric: str = "iae",
        dof_names: Sequence[str] | None = None,
        units: Sequence[DofUnits] | None = None,
    ) -> str:
        """The summary as a text table: a row per statistic, a column per joint.

        Args:
            metric: A metric of the rows, e.g. ``"iae"``.
            dof_names: Column names, length nv ("joint 1", ... by default).
            units: Units of the joints, length nv, for the column headers
                (none claimed by default).

        Returns:
            The table, each controller under its registry name, with its
            failure rate when the rows are judged (:meth:`failure_rates`),
            then how a ``target_failure`` ended.

        Raises:
            ConfigurationError: If a length is not nv, or ``metric`` has no
                unit while ``units`` are given.
        """
        names = [f"joint {j + 1}" for j in range(self.nv)]
        names = list(names if dof_names is None else dof_names)
        if len(names) != self.nv or (units is not None and len(units) != self.nv):
            raise ConfigurationError(
                f"dof_names and units must have {self.nv} entries each"
            )
        headers = [
            name if units is None else f"{name} ({units[j].metric(metric)})"
            for j, name in enumerate(names)
        ]
        widths = [max(len(h), 10) + 2 for h in headers]
        columns = list(zip(headers, widths, strict=True))
        lines = [
            f"{metric.upper()} per joint over the finished runs of each controller",
            f"  {'statistic':<9}" + "".join(f"{h:>{w}}" for h, w in columns),
        ]
        rates = self.failure_rates()
        for name, stats in self.summary(metric).items():
            lines.append(
                f"{registration(name).label}: {stats.runs} runs finished, "
                f"{stats.failed} diverged or failed"
            )
            if stats.runs:
                for key in ("mean", "median", "p95", "worst"):
                    cells = zip(getattr(stats, key), widths, strict=True)
                    values = "".join(f"{v:>{w}.4g}" for v, w in cells)
                    lines.append(f"  {key:<9}{values}")
            if name in rates:
                lines.append(f"  spec: {rates[name].describe()}")
        if self.target is not None:
            lines.append(self.target.describe())
        return "\n".join(lines)


@dataclass(frozen=True)
class RunStatistics:
    """Distribution of one metric for one controller, each array shape (nv,).

    Attributes:
        runs: Runs that finished.
        failed: Runs that diverged or failed.
        mean: Mean over finished runs (NaN when none finished).
        median: Median.
        p95: 95th percentile.
        worst: Largest value.
    """

    runs: int
    failed: int
    mean: FloatArray
    median: FloatArray
    p95: FloatArray
    worst: FloatArray

    @classmethod
    def of(cls, values: FloatArray, failed: int) -> RunStatistics:
        """Statistics of ``values``, shape (runs, nv)."""
        if values.shape[0] == 0:
            nan = np.full(values.shape[1], np.nan)
            return cls(0, failed, nan, nan, nan, nan)
        return cls(
            values.shape[0],
            failed,
            values.mean(axis=0),
            np.median(values, axis=0),
            np.percentile(values, 95, axis=0),
            values.max(axis=0),
        )


def run_campaign(
    base: TrackingProblem,
    distribution: UncertaintyDistribution,
    controllers: Sequence[str],
    runs: int,
    seed: int = 0,
    *,
    executor: Executor | None = None,
    workers: int | None = None,
    task_size: int | None = None,
    worker_retries: int = 0,
    out: str | Path | None = None,
    overwrite: bool = False,
    resume: bool = False,
    progress: bool = False,
    on_result: Callable[[list[Row]], None] | None = None,
    spec: TrackingSpec | None = None,
    scheduler_timeout: float | None = SCHEDULER_TIMEOUT,
    target_failure: float | FailureTarget | None = None,
) -> CampaignResult:
    """Run a campaign and return (and optionally save) its table.

    Args:
        base: The study every draw perturbs (nominal model, reference, gains,
            timing). Its ``true`` model is replaced by each draw's.
        distribution: What is drawn.
        controllers: Controller keys (see ``controller_names()``).
        runs: Number of draws; >= 1.
        seed: Seed of all draws.
        executor: Where to run; process pools of ``workers`` when None.
            Pass ``connect_scheduler(address).get_executor()`` for Dask.
        workers: Process-pool size when ``executor`` is None; >= 1
            (``os.cpu_count()`` when None).
        task_size: Draws per task, simulated in one batch; >= 1. When None,
            :data:`TASK_SIZE`, or fewer so that every worker (``workers``,
            or the CPU count with an ``executor``) gets a task. The table is
            the same whatever the size; a larger task is faster per draw and
            loses more to a dead worker.
        worker_retries: How many times a task whose process-pool worker
            died (``kill -9``, the OOM killer) is run again on a fresh pool
            before its draws become failed rows (``worker died: signal
            9``); >= 0. With the default 0, the first death fails the task.
            Tasks the broken pool took down with it are not to blame and
            always run again. Only for the pools ``run_campaign`` makes: a caller's
            ``executor`` retries by its own rules (Dask:
            ``distributed.scheduler.allowed-failures``).
        out: Table to write, ``.csv`` or ``.parquet`` (needs pyarrow). Rows
            are appended as draws finish, flushed to disk each time, to the
            sidecar ``<out>.partial.csv``; ``out`` is not touched until the
            end, or an interruption, when the sorted table of the finished
            draws replaces it atomically and the sidecar is removed. If no
            draw finished, ``out`` is left as it was.
        overwrite: Replace an existing ``out`` (once a draw has finished)
            and discard a stale sidecar.
        resume: Keep the draws an existing ``out`` and its sidecar (left by
            a crash) hold for every controller and run only the others; the
            result is the table an uninterrupted campaign gives. The stored
            rows must be of this table format, valid
            (:func:`~robust_ctrl.campaign.table.check_table`), run under
            ``base``'s conditions (:func:`study_conditions`, the reference,
            initial state, sensor and nominal model by digest) and drawn
            with the parameters ``seed`` and ``distribution`` give.
        progress: Show a tqdm progress bar.
        on_result: Called with each draw's rows as they arrive.
        spec: Judge every row against it (``verdict``, ``spec_value``,
            ``spec_reason``); ``base.spec`` when None (``for_robot``
            problems carry their design's default spec).
        scheduler_timeout: On a Dask client's executor, how long a lost
            scheduler is waited for before the draws it had are missing, in
            s (None: until the client gives up).
        target_failure: Stop once every controller's failure rate is shown
            below this, in (0, 1), at 95 % confidence
            (:meth:`FailureTarget.planned`: a one-sided Clopper-Pearson bound
            with Bonferroni's correction over looks planned up to ``runs``,
            which stays the cap). Each look is at a draw count n fixed in
            advance, checked as tasks finish on draws 0..n-1 once they have
            all finished, so the table (those n draws) does not depend on the
            workers, the executor or the task size. Needs a spec. A resume
            recomputes the stop from the stored rows (they do not depend on
            the target), so it gives the table a fresh campaign under this
            target and cap gives; the result's ``target`` says how it ended.
            A :class:`FailureTarget` sets the looks and confidence itself
            (its last look must be ``runs``).

    Returns:
        The sorted table.

    Raises:
        ConfigurationError: On ``runs``, ``workers`` or ``task_size`` < 1,
            ``seed`` < 0, ``worker_retries`` < 0 (or > 0 with an
            ``executor``), an unknown controller, or an
            ``out`` that cannot be written, has another suffix, needs a
            missing pyarrow, exists or has a sidecar (without ``overwrite``
            or ``resume``), or (with ``resume``) holds another campaign, was
            run under other conditions (the condition named, with both
            values) or records none (written before tables held their
            conditions), or ``target_failure`` out of (0, 1) or without a
            spec — all before any run starts.
        CampaignIncomplete: If draws are missing on an ``executor``
            (cancelled, lost with the scheduler, never submitted), after the
            finished rows are saved; ``resume=True`` runs exactly those.
        KeyboardInterrupt: On SIGINT (or from ``on_result``), after the
            workers are ended and the finished rows saved.
        SystemExit: With code 143 on SIGTERM, after the same.
    """
    known = controller_names()
    unknown = [c for c in controllers if c not in known]
    if unknown or not controllers or len(set(controllers)) != len(controllers):
        raise ConfigurationError(
            f"controllers must be among {known}, each once, got {list(controllers)}"
        )
    if workers is not None:
        require_whole("workers", workers, 1)
        at_most("workers", workers, "MAX_WORKERS", MAX_WORKERS)
    if task_size is not None:
        require_whole("task_size", task_size, 1)
    require_whole("worker_retries", worker_retries, 0)
    if scheduler_timeout is not None:
        as_positive("scheduler_timeout", scheduler_timeout)
    if executor is not None and worker_retries:
        raise ConfigurationError(
            "worker_retries applies to run_campaign's own process pools, not to "
            "an executor: set its retries there (Dask: "
            "distributed.scheduler.allowed-failures)"
        )
    if out is None and (overwrite or resume):
        raise ConfigurationError("overwrite and resume need an out file")
    if spec is not None:
        base = dataclasses.replace(base, spec=spec)
    controllers = tuple(controllers)
    check_study(base)
    draws = draw_conditions(distribution, base.nominal, runs, seed)
    rule = None
    if target_failure is not None:
        if base.spec is None:
            raise ConfigurationError(
                "target_failure needs a spec (spec=, --spec): a failure is a run "
                "that fails it"
            )
        if isinstance(target_failure, FailureTarget):
            rule = target_failure
            if rule.looks[-1] != runs:
                raise ConfigurationError(
                    f"target_failure's last look must be the cap, runs = {runs}, "
                    f"got {rule.looks[-1]}"
                )
        else:
            rule = FailureTarget.planned(target_failure, runs)
    nv, n_links = base.nominal.nv, len(base.nominal.joint_names)
    columns = campaign_columns(nv, n_links)
    table = None if out is None else open_output(out, columns, overwrite, resume)
    rows: list[Row] = []
    conditions = study_conditions(base, controllers)
    if table is not None:
        try:
            if resume:
                parameters = [draw_parameters(d, distribution) for d in draws]
                rows = finished_rows(table, parameters, conditions, controllers)
            table.start(rows)
        except BaseException:
            table.release()
            raise
    done = {int(str(r["draw"])) for r in rows}
    watch = None if rule is None else _TargetWatch(rule, controllers)
    if watch is not None:
        watch.add(rows)
    todo = [d for d in draws if d.index not in done]
    if watch is not None and watch.outcome is not None:
        todo = []
    lean = lean_problem(base)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=runs, initial=len(done), unit="draw")

    def accept(task_rows: list[Row]) -> None:
        for draw_rows in _by_draw(task_rows):
            rows.extend(draw_rows)
            if watch is not None:
                watch.add(draw_rows)
            if table is not None:
                table.append(draw_rows)
            if bar is not None:
                bar.update()
            if on_result is not None:
                on_result(draw_rows)

    def finish() -> None:
        if bar is not None:
            bar.close()
        if watch is not None and watch.outcome is not None and watch.outcome.stopped:
            # the draws past the stop ran on other workers meanwhile: they
            # are no part of the table a single worker would have written
            rows[:] = [r for r in rows if int(str(r["draw"])) < watch.outcome.draws]
        order = {name: i for i, name in enumerate(controllers)}
        rows.sort(key=lambda r: (int(str(r["draw"])), order[str(r["controller"])]))
        if table is not None:
            table.finish(rows)

    pool_size = workers or os.cpu_count() or 1
    if task_size is None:
        # every worker gets a task, none more than TASK_SIZE draws
        task_size = max(1, min(TASK_SIZE, -(-len(todo) // pool_size)))
    missing = run_draws(
        functools.partial(run_task, lean, distribution, controllers=controllers),
        tasks_of(todo, task_size),
        functools.partial(rows_of_failure, base, distribution, controllers),
        accept,
        finish,
        executor=executor,
        workers=pool_size,
        worker_retries=worker_retries,
        scheduler_timeout=scheduler_timeout,
        stop=None if watch is None else watch.stopped,
    )
    if watch is not None and watch.stopped():
        # the stop needed every draw before it: those missing were past it
        missing = []
    lost = sum(len(task.draws) for task in missing)
    if lost:
        kept = "" if out is None else f"; the finished draws are in {str(out)!r}"
        raise CampaignIncomplete(
            f"{lost} of {runs} draws are missing: they never ran or their results "
            f"were lost on the executor{kept}; resume=True (--resume) runs them",
            lost,
            runs,
        )
    return CampaignResult(
        rows, controllers, nv, None if watch is None else watch.outcome
    )


def _failed(row: Row) -> bool:
    """Whether a judged row is a failure: a fail verdict, a diverged or failed run."""
    return row["verdict"] == "fail" or row["status"] != "ok"


class _TargetWatch:
    """Checks a :class:`FailureTarget` at its looks as draws finish.

    A look at n is taken once draws 0..n-1 have all finished (whatever the
    order they came in), so where it stops depends only on the rows.

    Args:
        rule: The rule.
        controllers: The campaign's controller keys.
    """

    def __init__(self, rule: FailureTarget, controllers: Sequence[str]) -> None:
        self.rule = rule
        self.controllers = tuple(controllers)
        self.failed: dict[int, dict[str, bool]] = {}
        self.prefix = 0
        self.look = 0
        self.outcome: TargetOutcome | None = None

    def stopped(self) -> bool:
        """Whether the rule stopped the campaign."""
        return self.outcome is not None and self.outcome.stopped

    def add(self, rows: Sequence[Row]) -> None:
        """Take finished rows; look at every planned count they complete."""
        for row in rows:
            draw = self.failed.setdefault(int(str(row["draw"])), {})
            draw[str(row["controller"])] = _failed(row)
        while len(self.failed.get(self.prefix, ())) == len(self.controllers):
            self.prefix += 1
        looks = self.rule.looks
        while self.outcome is None and self.look < len(looks):
            n = looks[self.look]
            if n > self.prefix:
                return
            bounds = {
                name: self.rule.bound(sum(self.failed[i][name] for i in range(n)), n)
                for name in self.controllers
            }
            met = all(b < self.rule.target for b in bounds.values())
            if met or self.look == len(looks) - 1:
                self.outcome = TargetOutcome(self.rule, n, met, bounds)
            self.look += 1


def _by_draw(rows: Sequence[Row]) -> list[list[Row]]:
    """A task's rows split by draw, in order."""
    draws: dict[object, list[Row]] = {}
    for row in rows:
        draws.setdefault(row["draw"], []).append(row)
    return list(draws.values())


def read_campaign(
    path: str | Path,
    controllers: Sequence[str] | None = None,
    nv: int | None = None,
) -> CampaignResult:
    """Load a table written by :func:`run_campaign`, with its types.

    Whole-number columns (``draw``, ``diverged_joint``, ``sensor_seed``,
    ``delay``) are ints, text columns (``controller``, ``status``,
    ``message``, ``integrator``, ``coulomb_sign``, ``gains``, ...) str, the
    others (``duration``, ``control_period``, ``physics_step``, the drawn
    parameters and metrics) floats; an empty cell is None (see
    :func:`~robust_ctrl.campaign.table.read_table`).

    Args:
        path: A ``.csv`` or ``.parquet`` table.
        controllers: Controller keys in order; those of the table, in order
            of appearance, when None.
        nv: Degrees of freedom; counted from the per-joint columns when None.

    Returns:
        The table, rows as stored.

    Raises:
        ConfigurationError: If ``path`` has another suffix, lacks a column
            of :func:`campaign_columns`, holds a non-number where a number
            belongs or a row that is no result
            (:func:`~robust_ctrl.campaign.table.check_table`; the file, the
            column and the row named), or (Parquet) pyarrow is missing.
        OSError: If it cannot be read.
    """
    columns, rows = read_table(path)
    counted, n_links = table_shape(columns)
    nv = counted if nv is None else nv
    check_table(path, columns, rows, nv, n_links)
    if controllers is None:
        controllers = list(dict.fromkeys(str(r["controller"]) for r in rows))
    return CampaignResult(rows, tuple(controllers), nv)
