"""Worst-case search over the declared uncertainty of a nonlinear arm.

Monte Carlo samples a box; its corners, where a controller breaks, are
rarely drawn once the box has a dozen dimensions. :func:`worst_case`
*maximises* a run's metric over the box instead: it starts from the box's
vertices that matter (all heavy, all light, payload at either end) and a
Latin hypercube, then looks past them (:mod:`robust_ctrl.robustness.phases`:
CMA-ES with restarts of growing population, each run followed by a pattern
search around the worst member, the budget going on to the next phase once
one stops finding worse members) in the box's unit coordinates. Each
generation or poll is one batch of runs
(:func:`~robust_ctrl.campaign.draw.run_task`: one
:func:`~robust_ctrl.closed_loop.simulation.simulate_many`, each member on its own plant,
all plants stepped in one native call), so a search costs what its
simulations cost; with ``workers=`` or ``executor=`` a generation is split
into tasks run by the campaign's own machinery
(:func:`~robust_ctrl.campaign.pool.run_draws`: pools whose workers ignore
Ctrl-C and end with their owner, a killed worker's members run again, a
lost Dask scheduler given up on after ``scheduler_timeout``). A member whose
run was lost is never scored: the search stops with
:class:`~robust_ctrl.errors.CampaignIncomplete`, its evaluated members kept
when a :class:`~robust_ctrl.robustness.record.SearchRecord` holds them. A
member that diverges scores +inf and ends the search: nothing is worse.

Every phase is a deterministic function of the seed and the members
evaluated so far (CMA-ES included: its state is the replay of its
generations' values), so a search resumed from its record asks for the
same members, finds their rows there, and goes on as if never stopped.

Beside its worst, a search reports the runs it took and how much its worst
grew over the last quarter of its budget (:func:`last_quarter_gain`: a gain
there says more budget would likely find worse); ``on_progress`` sees the
worst so far after each batch, and Ctrl-C raises
:class:`~robust_ctrl.errors.SearchInterrupted` carrying the worst member
evaluated before it.

With ``reference_box=`` (:mod:`robust_ctrl.robustness.reference_box`) the
reference's amplitude and frequency are searched too, as coordinates after
the plant's: each member then runs on its own reference (a task of its own),
checked for feasibility first, on the nominal design's gains and the spec
given.

The members are the campaign's draws (:class:`~robust_ctrl.campaign.draw.Draw`)
and their rows the campaign table's, so a worst member is re-run by the
same code as any campaign row, and :attr:`WorstCase.problem` gives its
value again to the last bit.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Literal

import numpy as np

from robust_ctrl._validation import (
    FloatArray,
    as_count,
    as_finite,
    as_positive,
    as_vector,
    at_most,
    check_type,
)
from robust_ctrl.campaign.draw import (
    draw_conditions,
)
from robust_ctrl.campaign.scheduler import SCHEDULER_TIMEOUT
from robust_ctrl.campaign.table import Row
from robust_ctrl.caps import MAX_BUDGET, MAX_DRAWS, MAX_TASK_SIZE, MAX_WORKERS
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.registry import controller_names
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import (
    ConfigurationError,
    SearchInterrupted,
)
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.robustness.box import UncertaintyBox
from robust_ctrl.robustness.evaluator import Evaluation, Evaluator
from robust_ctrl.robustness.phases import maximise
from robust_ctrl.robustness.record import SearchRecord
from robust_ctrl.robustness.reference_box import ReferenceBox

Metric = Literal["settled_max_error", "iae", "violation"]
METRICS: tuple[str, ...] = ("settled_max_error", "iae", "violation")
#: Label of the Monte Carlo baseline's rows in a search record.
MONTE_CARLO = "monte_carlo"
#: Share of the budget at the end of a search whose gain on the worst is
#: reported (:func:`last_quarter_gain`).
LAST_SHARE = 0.25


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
        budget: Runs it was allowed.
        improvement_last_quarter: How much the worst grew over the last
            quarter of the budget (:func:`last_quarter_gain`), in the
            metric's unit: a gain there says more budget would likely find
            worse.
        relative_improvement_last_quarter: That gain over the worst before
            it, |.| (0 when nothing grew; inf from a worst of 0 or to a
            diverged member).
        reference: The worst member's reference factors by name
            (``reference_amplitude``, ``reference_frequency``: factors of
            the nominal reference's values); empty without a reference box.
        reference_box: The reference box searched, or None.
        refused: Candidate references the feasibility check refused (each
            moved towards the nominal reference and run there: no run
            was spent on a refused one).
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
    budget: int
    improvement_last_quarter: float
    relative_improvement_last_quarter: float
    reference: dict[str, float] = dataclasses.field(default_factory=dict)
    reference_box: ReferenceBox | None = None
    refused: int = 0

    def describe(self) -> str:
        """The searched parameters of the member, ``name=value, ...``."""
        return ", ".join(
            [
                f"{name}={float(self.parameters[name]):.4g}"  # type: ignore[arg-type]
                for name in self.box.names
            ]
            + [f"{name}={value:.4g}" for name, value in self.reference.items()]
        )


def last_quarter_gain(values: Sequence[float], budget: int) -> tuple[float, float]:
    """How much the running worst of ``values`` grew over the budget's last quarter.

    The worst before the last quarter is the largest of the first
    ``ceil((1 - LAST_SHARE) * budget)`` values (at least one); the gain is
    the worst of all minus it, and its relative size the gain over |that
    worst|. A search that ended early (a diverged member) gains nothing
    after its end.

    Args:
        values: The metric of each evaluation, in order; at least one.
        budget: Runs the search was allowed; >= 1.

    Returns:
        (absolute gain in the metric's unit, relative gain): (0, 0) when the
        worst did not grow; the relative gain is inf from a worst of 0, and
        both are inf when the worst became a diverged member (inf).
    """
    cut = max(1, math.ceil((1.0 - LAST_SHARE) * budget))
    before, after = max(values[:cut]), max(values)
    if after <= before:
        return 0.0, 0.0
    gain = after - before
    return gain, math.inf if before == 0.0 else gain / abs(before)


def _check(
    problem: TrackingProblem,
    law: str,
    metric: str,
    budget: int,
    seed: int,
    uncertainty: UncertaintyDistribution | None,
    workers: int,
    scheduler_timeout: float,
    task_size: int | None,
    cap: tuple[str, str, int] = ("budget", "MAX_BUDGET", MAX_BUDGET),
) -> int:
    """Refuse bad search input by name; the budget (or ``cap``'s count) as an int.

    ``cap`` names the count, its cap's name in :mod:`robust_ctrl.caps` and
    its value: a count above it is refused before anything is allocated.
    """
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
    at_most("workers", as_count("workers", workers, 1), "MAX_WORKERS", MAX_WORKERS)
    if task_size is not None:
        size = as_count("task_size", task_size, 1)
        at_most("task_size", size, "MAX_TASK_SIZE", MAX_TASK_SIZE)
    as_positive("scheduler_timeout", scheduler_timeout)
    name, cap_name, most = cap
    return at_most(name, as_count(name, budget, 1), cap_name, most)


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
    workers: int = 1,
    task_size: int | None = None,
    scheduler_timeout: float = SCHEDULER_TIMEOUT,
    start: Sequence[FloatArray] = (),
    record: SearchRecord | None = None,
    on_progress: Callable[[int, float], object] | None = None,
    reference_box: Mapping[str, tuple[float, float]] | ReferenceBox | None = None,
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
        executor: Where each generation's tasks run (a Dask client's
            executor, ``connect_scheduler(address).get_executor()``); the
            campaign's process pools of ``workers`` when None.
        workers: Process-pool size when ``executor`` is None; 1 (the
            default): in this process, one batch per generation.
        task_size: Members per task with workers or an executor.
        scheduler_timeout: How long a lost Dask scheduler is waited for
            before the members it had are lost, in s; > 0 (as
            ``montecarlo``'s,
            :data:`~robust_ctrl.campaign.scheduler.SCHEDULER_TIMEOUT`).
        start: Unit coordinates to evaluate first (e.g. the worst member
            of a smaller box), each shape (d,): the plant box's
            coordinates, then the reference box's.
        record: Where the evaluated members are kept as they finish and
            found again (a resumed search), labelled by ``alpha``; see
            :func:`~robust_ctrl.robustness.study.run_study`'s ``out``.
        on_progress: Called after each batch of runs with the members
            evaluated so far and the worst value among them (e.g. to show
            it on a progress bar).
        reference_box: The reference's parameters searched beside the
            plant's, as factors of the nominal reference's values, e.g.
            ``{"amplitude": (0.5, 1.5), "frequency": (0.5, 2.0)}`` (a
            joint-space sinusoid's; every joint scaled together), or a
            :class:`~robust_ctrl.robustness.reference_box.ReferenceBox`.
            The gains stay the nominal design's and ``spec`` is held as
            given (pass one fixed in absolute units: the design's default
            spec of the nominal motion, not one per candidate). A
            candidate the design's feasibility check refuses runs at the
            feasible point nearest it towards the nominal reference
            (counted in ``refused``, no run spent on it). None: the
            problem's reference only.

    Returns:
        The worst member found, with the runs it took and how much its
        worst grew over the last quarter of the budget.

    Raises:
        ConfigurationError: On an unknown law or metric, a budget < 1 or
            above :data:`~robust_ctrl.caps.MAX_BUDGET`, an alpha out of
            range, ``metric="violation"`` without a spec, a record that
            holds another search of this label, or a bad reference box
            (:meth:`ReferenceBox.of`).
        CampaignIncomplete: If a member's run was lost (see
            :class:`Evaluator`); the members evaluated are in ``record``.
        SearchInterrupted: On Ctrl-C (``KeyboardInterrupt``, SIGINT) during
            the search, after the workers are ended; its ``partial`` is the
            worst of the members evaluated so far (None before the first),
            as this function would return it.
    """
    metric = metric or ("violation" if spec is not None else "settled_max_error")
    budget = _check(
        problem,
        law,
        metric,
        budget,
        seed,
        uncertainty,
        workers,
        scheduler_timeout,
        task_size,
    )
    if metric == "violation" and spec is None:
        raise ConfigurationError('metric="violation" needs a spec')
    declared = problem.design.basis.uncertainty if uncertainty is None else uncertainty
    box = UncertaintyBox.of(
        declared,
        problem.nominal,
        as_finite("alpha", alpha),
        int(np.random.default_rng([seed, 1]).integers(2**31)),
    )
    references = (
        reference_box
        if reference_box is None or isinstance(reference_box, ReferenceBox)
        else ReferenceBox.of(reference_box, problem)
    )
    evaluate = Evaluator(
        problem,
        law,
        box,
        metric,
        spec,
        executor,
        task_size,
        workers,
        scheduler_timeout,
        record,
        f"alpha={float(box.alpha)!r}",
        on_progress,
        references,
    )
    starts = [as_vector("start[i]", s, evaluate.dimension) for s in start]
    try:
        _search(evaluate, box, budget, seed, starts)
    except KeyboardInterrupt:
        judged = spec is not None
        partial = _result(evaluate, budget, judged) if evaluate.trace else None
        if partial is None:
            found = "before any member was evaluated"
        else:
            found = (
                f"with its worst so far {partial.value:.6g} ({metric}) after "
                f"{partial.evaluations} of {budget} members"
            )
        raise SearchInterrupted(
            f"interrupted the {law} search ({evaluate.search}) {found}", partial
        ) from None
    return _result(evaluate, budget, spec is not None)


def _result(evaluate: Evaluator, budget: int, judged: bool) -> WorstCase:
    """The worst member evaluated so far, as :func:`worst_case` gives it.

    ``judged``: whether a spec was given (the worst's ``passed`` is None
    without one).
    """
    trace = evaluate.trace
    box = evaluate.box
    worst = max(trace, key=lambda e: e.value)
    member = evaluate.member(worst)
    gain, relative = last_quarter_gain([e.value for e in trace], budget)
    references = evaluate.reference_box
    return WorstCase(
        law=evaluate.law,
        metric=evaluate.metric,
        value=worst.value,
        parameters=box.parameters(worst.unit[: box.dimension]),
        model=member.true,
        problem=member,
        row=worst.row,
        box=box,
        evaluations=len(trace),
        trace=tuple(trace),
        passed=worst.value <= 1.0 if judged else None,
        budget=budget,
        improvement_last_quarter=gain,
        relative_improvement_last_quarter=relative,
        reference={}
        if references is None
        else references.factors(worst.unit[box.dimension :]),
        reference_box=references,
        refused=evaluate.refused,
    )


def _search(
    evaluate: Evaluator,
    box: UncertaintyBox,
    budget: int,
    seed: int,
    start: list[FloatArray],
) -> None:
    """The box's vertices, then the phases of :func:`.phases.maximise`.

    With a reference box, each plant vertex is run on the nominal reference
    (the fixed-reference search's first members) and the first vertex (all
    heavy) on each corner of the reference box too; the hypercube and the
    global phase move in the plant's and the reference's coordinates at
    once.
    """
    vertices = box.vertices()
    if evaluate.reference_box is not None:
        references = evaluate.reference_box
        nominal = [np.concatenate([v, references.anchor()]) for v in vertices]
        corners = [np.concatenate([vertices[0], c]) for c in references.corners()]
        vertices = [*nominal, *corners]
    maximise(evaluate, evaluate.dimension, budget, seed, [*start, *vertices])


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
    workers: int = 1,
    task_size: int | None = None,
    scheduler_timeout: float = SCHEDULER_TIMEOUT,
    record: SearchRecord | None = None,
) -> tuple[Evaluation, ...]:
    """``runs`` campaign draws of the box, scored: the baseline a search beats.

    The draws are a campaign's (:func:`~robust_ctrl.campaign.draw.draw_conditions`:
    the same seed gives the same draws, and the first n of a larger sample
    are the sample of n), run by the same batches as :func:`worst_case`, and
    scored by the same metric. The worst of the first n is the worst of a
    campaign of n draws. ``executor``, ``workers``, ``task_size``,
    ``scheduler_timeout`` and ``record`` (label :data:`MONTE_CARLO`) are as
    for :func:`worst_case`.

    Returns:
        Every draw's evaluation, in draw order (``unit`` is NaN: a draw is
        not placed in the box's coordinates).

    Raises:
        CampaignIncomplete: If a draw's run was lost, as for :func:`worst_case`.
    """
    metric = metric or ("violation" if spec is not None else "settled_max_error")
    runs = _check(
        problem,
        law,
        metric,
        runs,
        seed,
        uncertainty,
        workers,
        scheduler_timeout,
        task_size,
        ("runs", "MAX_DRAWS", MAX_DRAWS),
    )
    declared = problem.design.basis.uncertainty if uncertainty is None else uncertainty
    box = UncertaintyBox.of(declared, problem.nominal)
    evaluate = Evaluator(
        problem,
        law,
        box,
        metric,
        spec,
        executor,
        task_size,
        workers,
        scheduler_timeout,
        record,
        MONTE_CARLO,
    )
    evaluate.run(draw_conditions(declared, problem.nominal, runs, seed))
    return tuple(evaluate.trace)
