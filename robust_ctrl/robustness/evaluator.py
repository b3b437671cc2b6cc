"""The members of a worst-case search run as campaign rows, and scored.

:class:`Evaluator` runs the members a search asks for, a batch at a time,
as the campaign's draws (:func:`~robust_ctrl.campaign.pool.run_draws`
with ``workers=`` or an executor, else one
:func:`~robust_ctrl.campaign.draw.run_task` in this process), looks up the
members a :class:`~robust_ctrl.robustness.record.SearchRecord` already
holds, writes the new rows there as they finish, and keeps every
:class:`Evaluation`; :func:`score` is the number a row gives the search.
:mod:`robust_ctrl.robustness.search` drives it (vertices, a Latin
hypercube, CMA-ES).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from robust_ctrl._validation import (
    FloatArray,
)
from robust_ctrl.campaign.draw import (
    TASK_SIZE,
    Draw,
    Task,
    check_study,
    lean_problem,
    problem_for,
    reference_fingerprint,
    run_task,
    tasks_of,
)
from robust_ctrl.campaign.pool import run_draws
from robust_ctrl.campaign.scheduler import SCHEDULER_TIMEOUT
from robust_ctrl.campaign.table import Row
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import (
    CampaignIncomplete,
)
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.reference.base import Reference
from robust_ctrl.robustness.box import UncertaintyBox
from robust_ctrl.robustness.record import SearchRecord
from robust_ctrl.robustness.reference_box import ReferenceBox

#: Reruns of a member whose pool worker died (``kill -9``, the OOM killer)
#: before it is lost: the death is rarely the member's.
WORKER_RETRIES = 1


@dataclass(frozen=True)
class Evaluation:
    """One member run.

    Attributes:
        unit: Its unit coordinates in the box, shape (d,): the plant's, then
            the reference box's when there is one.
        value: The metric (inf for a run that did not finish).
        row: Its campaign-table row (parameters, metrics, status, verdict).
    """

    unit: FloatArray
    value: float
    row: Row


def score(row: Row, metric: str, nv: int) -> float:
    """A campaign row's value of ``metric`` (inf for a run that did not finish).

    ``settled_max_error``: the largest settled |e_j| over joints, each in its
    own unit (rad, or m for a prismatic joint); ``iae``: the summed IAE;
    ``violation``: the row's spec violation (``spec_value``).
    """
    if row["status"] != "ok":
        return math.inf
    if metric == "violation":
        value = row["spec_value"]
        return math.inf if value is None else float(value)  # type: ignore[arg-type]
    prefix = "settled_max_error" if metric == "settled_max_error" else "iae"
    values = np.array([row[f"{prefix}_{j + 1}"] for j in range(nv)], dtype=float)
    if np.any(np.isnan(values)):
        return math.inf
    return float(values.max() if metric == "settled_max_error" else values.sum())


class Evaluator:
    """Runs members of a box in batches and scores them.

    Args:
        problem: The study (its nominal model, reference, gains and options).
        law: Controller key.
        box: The box the members come from.
        metric: What to score.
        spec: Judges every row (``metric="violation"`` needs one).
        executor: Where a batch's tasks run (a Dask client's executor);
            process pools of ``workers`` when None.
        task_size: Members per task with workers or an executor: at most
            :data:`TASK_SIZE`, fewer so that every worker gets one, when None
            (an executor does not say how many workers it has: its tasks are
            sized for this machine's cores). Results do not depend on it.
        workers: Process-pool size when ``executor`` is None; 1: in this
            process, as one batch.
        scheduler_timeout: How long a lost Dask scheduler is waited for, in
            s, before the members it had are lost.
        record: Where evaluated members are kept and found again, or None.
        search: This search's label in ``record`` (e.g. ``"alpha=1.0"``).
        on_progress: Called after each batch with the members evaluated and
            the worst value so far, or None.
        reference_box: The reference's coordinates after the plant's, or
            None (every member on the problem's reference). A member's
            reference is checked before it runs (:meth:`ReferenceBox.repair`);
            the refused ones are counted in ``refused``.
    """

    def __init__(
        self,
        problem: TrackingProblem,
        law: str,
        box: UncertaintyBox,
        metric: str,
        spec: TrackingSpec | None,
        executor: Executor | None,
        task_size: int | None,
        workers: int = 1,
        scheduler_timeout: float = SCHEDULER_TIMEOUT,
        record: SearchRecord | None = None,
        search: str = "",
        on_progress: Callable[[int, float], object] | None = None,
        reference_box: ReferenceBox | None = None,
    ) -> None:
        self.base = lean_problem(
            problem if spec is None else dataclasses.replace(problem, spec=spec)
        )
        check_study(self.base)
        self.law, self.box, self.metric = law, box, metric
        self.executor = executor
        self.task_size = task_size
        self.workers = workers
        self.scheduler_timeout = scheduler_timeout
        self.record, self.search = record, search
        self.on_progress = on_progress
        self.reference_box = reference_box
        self.refused = 0
        self.trace: list[Evaluation] = []

    @property
    def dimension(self) -> int:
        """The search's coordinates: the plant box's and the reference box's."""
        extra = 0 if self.reference_box is None else self.reference_box.dimension
        return self.box.dimension + extra

    def __call__(self, units: FloatArray) -> FloatArray:
        """Run the members at ``units`` (n, d); their values, (n,).

        With a reference box, a member whose reference is refused runs at the
        feasible point :meth:`ReferenceBox.repair` moves it to (its unit in
        the trace is that point's).
        """
        units = np.array(np.atleast_2d(np.asarray(units, dtype=float)))
        if self.reference_box is not None:
            d = self.box.dimension
            for unit in units:
                unit[d:], refused = self.reference_box.repair(unit[d:])
                self.refused += refused
        first = len(self.trace)
        draws = [
            self.box.draw(u[: self.box.dimension], first + i)
            for i, u in enumerate(units)
        ]
        return self.run(draws, units)

    def reference_of(self, unit: FloatArray) -> Reference | None:
        """The reference of the member at ``unit``; None: the problem's."""
        if self.reference_box is None:
            return None
        return self.reference_box.reference(unit[self.box.dimension :])

    def _base_of(self, unit: FloatArray | None) -> TrackingProblem:
        """The study a member runs in: the base, on its own reference."""
        reference = None if unit is None else self.reference_of(unit)
        if reference is None:
            return self.base
        return dataclasses.replace(self.base, reference=reference)

    def run(self, draws: list[Draw], units: FloatArray | None = None) -> FloatArray:
        """Run ``draws`` (indexed from the trace's length on); their values.

        A member the record holds is not run again: its stored row is its
        result.

        Raises:
            CampaignIncomplete: If a member's run was lost (its worker died
                again on its rerun, or the executor lost it), after the rows
                that came back are recorded.
        """
        distribution = self.box.distribution()
        bases = {
            draw.index: self._base_of(units[i])
            for i, draw in enumerate(draws)
            if units is not None and self.reference_box is not None
        }
        by_draw: dict[int, Row] = {}
        if self.record is not None:
            for draw in draws:
                own = bases.get(draw.index)
                row = self.record.lookup(
                    self.law,
                    self.search,
                    draw,
                    distribution,
                    None if own is None else reference_fingerprint(own),
                )
                if row is not None:
                    by_draw[draw.index] = row
        todo = [d for d in draws if d.index not in by_draw]
        if todo:
            own_references = {
                d.index: bases[d.index].reference for d in todo if d.index in bases
            }
            by_draw.update(
                {int(str(r["draw"])): r for r in self._rows(todo, own_references)}
            )
        lost = [d.index for d in draws if d.index not in by_draw]
        if lost:
            raise CampaignIncomplete(
                self._lost(len(lost), len(draws)), len(lost), len(draws)
            )
        if self.record is not None:
            # the stored copies (keyed): a resumed search's rows are a fresh one's
            by_draw = self.record.keep(self.law, self.search, [d.index for d in draws])
        values = []
        for i, draw in enumerate(draws):
            row = by_draw[draw.index]
            value = score(row, self.metric, self.box.nv)
            unit = np.full(self.box.dimension, np.nan) if units is None else units[i]
            self.trace.append(Evaluation(np.array(unit, dtype=float), value, row))
            values.append(value)
        if self.on_progress is not None:
            self.on_progress(len(self.trace), max(e.value for e in self.trace))
        return np.array(values)

    def _lost(self, lost: int, total: int) -> str:
        kept = (
            "; pass out= (--out) to keep the evaluated members for a resume"
            if self.record is None
            else f"; the evaluated members are in {str(self.record.path)!r}, "
            "resume=True (--resume) continues the search"
        )
        return (
            f"{lost} of {total} members of the {self.law} search "
            f"({self.search or 'alone'}) "
            "are missing: their runs were lost (a worker died twice, or the "
            f"executor lost them){kept}"
        )

    def _rows(self, draws: list[Draw], references: dict[int, Reference]) -> list[Row]:
        """The rows of ``draws`` that came back, each recorded as it arrives.

        ``references``: each draw's own reference, by index (a task of such
        draws holds one: a batch shares its reference).
        """
        distribution = self.box.distribution()
        controllers = (self.law,)
        rows: list[Row] = []
        runner = _TaskRunner(self.base, distribution, controllers, references)

        def accept(task_rows: list[Row]) -> None:
            rows.extend(task_rows)
            if self.record is not None and task_rows:
                self.record.append(task_rows, self.search)

        if self.executor is None and self.workers == 1:
            if references:
                for draw in draws:
                    accept(runner(Task((draw,))))
            else:
                accept(runner(Task(tuple(draws))))
            return rows
        pool_size = self.workers if self.executor is None else os.cpu_count() or 1
        size = self.task_size or max(1, min(TASK_SIZE, -(-len(draws) // pool_size)))
        run_draws(
            runner,
            tasks_of(draws, 1 if references else size),
            # a member whose run was lost is no result: it is missing
            lambda task, message: [],
            accept,
            lambda: None,
            executor=self.executor,
            workers=self.workers,
            worker_retries=WORKER_RETRIES if self.executor is None else 0,
            scheduler_timeout=self.scheduler_timeout,
        )
        return rows

    def member(self, evaluation: Evaluation) -> TrackingProblem:
        """The study of an evaluated member (what its run simulated)."""
        unit = evaluation.unit
        draw = self.box.draw(
            unit[: self.box.dimension], int(str(evaluation.row["draw"]))
        )
        return problem_for(self._base_of(unit), self.box.distribution(), draw)


@dataclass(frozen=True)
class _TaskRunner:
    """run_task of one study and law, picklable for process pools.

    A task whose draw has its own reference (``references``, by draw index;
    such a task holds that draw alone) runs on it.
    """

    base: TrackingProblem
    distribution: UncertaintyDistribution
    controllers: tuple[str, ...]
    references: dict[int, Reference] = dataclasses.field(default_factory=dict)

    def __call__(self, task: Task) -> list[Row]:
        reference = self.references.get(task.index)
        base = (
            self.base
            if reference is None
            else dataclasses.replace(self.base, reference=reference)
        )
        return run_task(base, self.distribution, task, self.controllers)
