"""Worst-case search over the declared uncertainty of a nonlinear arm.

Monte Carlo samples a box; its corners, where a controller breaks, are
rarely drawn once the box has a dozen dimensions. :func:`worst_case`
*maximises* a run's metric over the box instead: it starts from the box's
vertices that matter (all heavy, all light, payload at either end) and a
Latin hypercube, then refines with CMA-ES (the ``cma`` package, ask/tell) in
the box's unit coordinates. Each generation is one batch of runs
(:func:`~robust_ctrl.campaign.draw.run_task`: one
:func:`~robust_ctrl.closed_loop.simulation.simulate_many`, each member on its own plant,
all plants stepped in one native call), so a search costs what its
simulations cost; with ``executor=`` a generation is split into tasks over
the workers, as a campaign is. A member that diverges scores +inf and ends
the search: nothing is worse.

The members are the campaign's draws (:class:`~robust_ctrl.campaign.draw.Draw`)
and their rows the campaign table's, so a worst member is re-run by the
same code as any campaign row, and :attr:`WorstCase.problem` gives its
value again to the last bit.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Literal

import numpy as np

from robust_ctrl._validation import (
    FloatArray,
    as_count,
    as_finite,
    as_vector,
    check_type,
)
from robust_ctrl.campaign.draw import (
    TASK_SIZE,
    Draw,
    Task,
    check_study,
    draw_conditions,
    lean_problem,
    problem_for,
    rows_of_failure,
    run_task,
    tasks_of,
)
from robust_ctrl.campaign.pool import run_draws
from robust_ctrl.campaign.table import Row
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.registry import controller_names
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.robustness.box import UncertaintyBox

Metric = Literal["settled_max_error", "iae", "violation"]
METRICS: tuple[str, ...] = ("settled_max_error", "iae", "violation")
#: Step size of CMA-ES in unit coordinates (a third of the box's width).
CMA_SIGMA = 0.3
#: Smallest population of a CMA-ES generation: a batch this large keeps the
#: per-period work of the batch thin.
MIN_POPULATION = 16
#: Share of the budget spent on the Latin hypercube before CMA-ES.
SPACE_FILLING_SHARE = 0.25
#: Unit coordinates this close to a face are moved onto it when the worst
#: member found is snapped to the box's boundary, the search's last run.
SNAP = 0.2
#: What CMA-ES is told for a diverged member (it cannot take inf).
_DIVERGED = 1e300


@dataclass(frozen=True)
class Evaluation:
    """One member run.

    Attributes:
        unit: Its unit coordinates in the box, shape (d,).
        value: The metric (inf for a run that did not finish).
        row: Its campaign-table row (parameters, metrics, status, verdict).
    """

    unit: FloatArray
    value: float
    row: Row


@dataclass(frozen=True)
class WorstCase:
    """The worst member a search found.

    Attributes:
        law: The controller key.
        metric: What was maximised (``"settled_max_error"``, ``"iae"`` or
            ``"violation"``).
        value: Its value on the worst member (rad or m, rad s, or the spec
            violation: <= 1 passes; inf when the member's run diverged).
        parameters: The member: every drawn parameter by campaign-table
            column (``mass_i``, ``viscous_j``, ``coulomb_j``, ``payload``,
            ``disturbance_*_j``, ``initial_error_j``, ...).
        model: The member's robot (pass it as ``true=``).
        problem: The study with the member's true model, disturbance and
            initial state (metrics recorded on the fly, as in the search):
            ``problem.run(law)`` gives ``value`` again to the last bit.
        row: The member's campaign row (status, metrics per joint, verdict).
        box: The box searched.
        evaluations: Runs the search took.
        trace: Every evaluation, in order.
        passed: Whether the worst member meets the spec (None without one).
    """

    law: str
    metric: str
    value: float
    parameters: dict[str, object]
    model: RobotModel
    problem: TrackingProblem
    row: Row
    box: UncertaintyBox
    evaluations: int
    trace: tuple[Evaluation, ...]
    passed: bool | None

    def describe(self) -> str:
        """The searched parameters of the member, ``name=value, ...``."""
        return ", ".join(
            f"{name}={float(self.parameters[name]):.4g}"  # type: ignore[arg-type]
            for name in self.box.names
        )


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


def _check(
    problem: TrackingProblem,
    law: str,
    metric: str,
    budget: int,
    seed: int,
    uncertainty: UncertaintyDistribution | None,
) -> int:
    """Refuse bad search input by name; the budget as an int."""
    check_type("problem", problem, TrackingProblem, "robust_ctrl.TrackingProblem")
    check_type(
        "uncertainty",
        uncertainty,
        UncertaintyDistribution,
        "robust_ctrl.model.UncertaintyDistribution or None",
        optional=True,
    )
    as_count("seed", seed, 0)
    if law not in controller_names():
        raise ConfigurationError(
            f"law must be one of {controller_names()}, got {law!r}"
        )
    if law not in problem.design.laws:
        raise ConfigurationError(
            f"law {law!r} is not in the problem's design ({tuple(problem.design.laws)})"
        )
    if metric not in METRICS:
        raise ConfigurationError(f"metric must be one of {METRICS}, got {metric!r}")
    return as_count("budget", budget, 1)


class Evaluator:
    """Runs members of a box in batches and scores them.

    Args:
        problem: The study (its nominal model, reference, gains and options).
        law: Controller key.
        box: The box the members come from.
        metric: What to score.
        spec: Judges every row (``metric="violation"`` needs one).
        executor: Where a batch's tasks run; in this process, as one batch,
            when None.
        task_size: Members per task with an executor (:data:`TASK_SIZE`).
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
    ) -> None:
        self.base = lean_problem(
            problem if spec is None else dataclasses.replace(problem, spec=spec)
        )
        check_study(self.base)
        self.law, self.box, self.metric = law, box, metric
        self.executor = executor
        self.task_size = TASK_SIZE if task_size is None else task_size
        self.trace: list[Evaluation] = []

    def __call__(self, units: FloatArray) -> FloatArray:
        """Run the members at ``units`` (n, d); their values, (n,)."""
        units = np.atleast_2d(np.asarray(units, dtype=float))
        first = len(self.trace)
        draws = [self.box.draw(u, first + i) for i, u in enumerate(units)]
        return self.run(draws, units)

    def run(self, draws: list[Draw], units: FloatArray | None = None) -> FloatArray:
        """Run ``draws`` (indexed from the trace's length on); their values."""
        by_draw = {int(str(r["draw"])): r for r in self._rows(draws)}
        values = []
        for i, draw in enumerate(draws):
            row = by_draw[draw.index]
            value = score(row, self.metric, self.box.nv)
            unit = np.full(self.box.dimension, np.nan) if units is None else units[i]
            self.trace.append(Evaluation(np.array(unit, dtype=float), value, row))
            values.append(value)
        return np.array(values)

    def _rows(self, draws: list[Draw]) -> list[Row]:
        distribution = self.box.distribution()
        controllers = (self.law,)
        if self.executor is None:
            return run_task(self.base, distribution, Task(tuple(draws)), controllers)
        rows: list[Row] = []
        run_draws(
            _TaskRunner(self.base, distribution, controllers),
            tasks_of(draws, self.task_size),
            lambda task, message: rows_of_failure(
                self.base, distribution, controllers, task, message
            ),
            rows.extend,
            lambda: None,
            executor=self.executor,
            workers=1,
            worker_retries=0,
        )
        return rows

    def member(self, evaluation: Evaluation) -> TrackingProblem:
        """The study of an evaluated member (what its run simulated)."""
        draw = self.box.draw(evaluation.unit, int(str(evaluation.row["draw"])))
        return problem_for(self.base, self.box.distribution(), draw)


@dataclass(frozen=True)
class _TaskRunner:
    """run_task of one study and law, picklable for process pools."""

    base: TrackingProblem
    distribution: UncertaintyDistribution
    controllers: tuple[str, ...]

    def __call__(self, task: Task) -> list[Row]:
        return run_task(self.base, self.distribution, task, self.controllers)


def worst_case(
    problem: TrackingProblem,
    law: str,
    uncertainty: UncertaintyDistribution | None = None,
    spec: TrackingSpec | None = None,
    metric: Metric | None = None,
    budget: int = 256,
    seed: int = 0,
    *,
    alpha: float = 1.0,
    executor: Executor | None = None,
    task_size: int | None = None,
    start: Sequence[FloatArray] = (),
) -> WorstCase:
    """The member of the declared box that maximises ``metric`` for ``law``.

    Args:
        problem: The study: nominal model, reference, designed gains,
            duration and run options (its ``true`` model is replaced by each
            member's).
        law: Controller key.
        uncertainty: The box; the one the design declared
            (``problem.design.basis.uncertainty``) when None.
        spec: What a run must achieve; with it the default metric is the
            spec violation (:meth:`TrackingSpec.violation`: <= 1 passes).
            Its settle time, when it has one, is the runs'.
        metric: ``"settled_max_error"`` (the default without a spec: the
            largest |e_j| over joints at t >= the settle time, each in its
            own unit), ``"iae"`` (summed IAE) or ``"violation"`` (needs a
            spec).
        budget: Most runs to spend; >= 1 (one fewer when the last run, the
            worst member snapped onto the faces it is near, would repeat
            one; fewer when a member diverges: nothing is worse).
        seed: Seed of the space-filling design and of CMA-ES (the same seed
            gives the same search, whatever the executor).
        alpha: Scale of the box (1: as declared).
        executor: Where each generation's tasks run (a process pool, a Dask
            client's executor); in this process, one batch per generation,
            when None.
        task_size: Members per task with an executor.
        start: Unit coordinates to evaluate first (e.g. the worst member
            of a smaller box), each shape (d,).

    Returns:
        The worst member found.

    Raises:
        ConfigurationError: On an unknown law or metric, a budget < 1, an
            alpha out of range, or ``metric="violation"`` without a spec.
    """
    metric = metric or ("violation" if spec is not None else "settled_max_error")
    budget = _check(problem, law, metric, budget, seed, uncertainty)
    if metric == "violation" and spec is None:
        raise ConfigurationError('metric="violation" needs a spec')
    declared = problem.design.basis.uncertainty if uncertainty is None else uncertainty
    box = UncertaintyBox.of(
        declared,
        problem.nominal,
        as_finite("alpha", alpha),
        int(np.random.default_rng([seed, 1]).integers(2**31)),
    )
    evaluate = Evaluator(problem, law, box, metric, spec, executor, task_size)
    starts = [as_vector("start[i]", s, box.dimension) for s in start]
    _search(evaluate, box, budget, seed, starts)
    trace = evaluate.trace
    worst = max(trace, key=lambda e: e.value)
    member = evaluate.member(worst)
    return WorstCase(
        law=law,
        metric=metric,
        value=worst.value,
        parameters=box.parameters(worst.unit),
        model=member.true,
        problem=member,
        row=worst.row,
        box=box,
        evaluations=len(trace),
        trace=tuple(trace),
        passed=None if spec is None else worst.value <= 1.0,
    )


def _search(
    evaluate: Evaluator,
    box: UncertaintyBox,
    budget: int,
    seed: int,
    start: list[FloatArray],
) -> None:
    """Vertices and a Latin hypercube, then CMA-ES, then a snap, in ``budget`` runs."""
    d = box.dimension
    if d == 0:
        evaluate(np.zeros((1, 0)))
        return
    rng = np.random.default_rng(seed)
    first = [*start, *box.vertices()][:budget]
    hypercube = max(0, min(budget - len(first), int(SPACE_FILLING_SHARE * budget)))
    points = np.array(first).reshape(-1, d)
    if hypercube:
        points = np.vstack([points, box.space_filling(hypercube, rng)])
    values = evaluate(points)
    # the last run snaps the worst member onto the faces it is near
    left = budget - len(values) - 1
    if left < 0 or math.isinf(values.max()):
        return
    if d == 1:
        # CMA-ES needs two dimensions: a grid over the inside of the one
        # there is (its two ends are vertices, already run)
        evaluate(np.linspace(0.0, 1.0, left + 3)[1:-1, None])
        return
    if left > 0:
        _cma(evaluate, d, left, int(rng.integers(1, 2**31)))
    _snap(evaluate)


def _snap(evaluate: Evaluator) -> None:
    """Run the worst member moved onto the box's faces it is near.

    Worst cases of robot dynamics often sit on faces and vertices (the
    heaviest arm, the least friction), which CMA-ES nears but does not reach.
    """
    worst = max(evaluate.trace, key=lambda e: e.value)
    if math.isinf(worst.value):
        return
    unit = worst.unit.copy()
    unit[unit < SNAP] = 0.0
    unit[unit > 1.0 - SNAP] = 1.0
    if not any(np.array_equal(unit, e.unit) for e in evaluate.trace):
        evaluate(unit[None])


def _cma(evaluate: Evaluator, d: int, budget: int, seed: int) -> None:
    """CMA-ES from the worst member so far, one batch per generation."""
    import cma

    best = max(evaluate.trace, key=lambda e: e.value).unit
    population = max(MIN_POPULATION, 4 + int(3 * math.log(d)))
    state = np.random.get_state()  # noqa: NPY002
    try:
        # cma seeds numpy's global generator: keep the caller's untouched
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            strategy = cma.CMAEvolutionStrategy(
                np.clip(best, 0.05, 0.95),
                CMA_SIGMA,
                {
                    "bounds": [0.0, 1.0],
                    "popsize": population,
                    "seed": seed,
                    "verbose": -9,
                    "maxfevals": budget,
                },
            )
            left = budget
            while left > 0:
                units = np.array(strategy.ask())[:left]
                values = evaluate(units)
                left -= len(values)
                if math.isinf(values.max()) or len(values) < population:
                    return
                # CMA-ES minimises; inf is out of its arithmetic
                strategy.tell(list(units), list(-np.minimum(values, _DIVERGED)))
                if strategy.stop():
                    fresh = np.random.default_rng(seed + len(evaluate.trace))
                    evaluate(fresh.uniform(size=(left, d)))
                    return
    finally:
        np.random.set_state(state)  # noqa: NPY002


def monte_carlo(
    problem: TrackingProblem,
    law: str,
    uncertainty: UncertaintyDistribution | None = None,
    spec: TrackingSpec | None = None,
    metric: Metric | None = None,
    runs: int = 256,
    seed: int = 0,
    *,
    executor: Executor | None = None,
    task_size: int | None = None,
) -> tuple[Evaluation, ...]:
    """``runs`` campaign draws of the box, scored: the baseline a search beats.

    The draws are a campaign's (:func:`~robust_ctrl.campaign.draw.draw_conditions`:
    the same seed gives the same draws, and the first n of a larger sample
    are the sample of n), run by the same batches as :func:`worst_case`, and
    scored by the same metric. The worst of the first n is the worst of a
    campaign of n draws.

    Returns:
        Every draw's evaluation, in draw order (``unit`` is NaN: a draw is
        not placed in the box's coordinates).
    """
    metric = metric or ("violation" if spec is not None else "settled_max_error")
    runs = _check(problem, law, metric, runs, seed, uncertainty)
    declared = problem.design.basis.uncertainty if uncertainty is None else uncertainty
    box = UncertaintyBox.of(declared, problem.nominal)
    evaluate = Evaluator(problem, law, box, metric, spec, executor, task_size)
    evaluate.run(draw_conditions(declared, problem.nominal, runs, seed))
    return tuple(evaluate.trace)
