"""Robustness margin: how far past the declared box a design still holds.

:func:`robustness_margin` scales the declared box by alpha (alpha = 1 is
what the user declared) and finds, by bisection with a worst-case search at
each alpha, the largest alpha whose worst member found still meets the
spec. A search can miss the true worst case, so the margin *found* is an
upper estimate of the true one, never a guarantee; beside it
:func:`sufficient_margin` gives what the continuous-time theory guarantees
where it has a condition to check (SMC: the switching gain above the model
mismatch, eq. 24-25; PD-SMC: k above |rho|, Theorem 1), computed from the
design's bounds over the scaled box along the reference, and says when
sampling already breaks the theory's premise (a loop past its
zero-order-hold limit).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from robust_ctrl._validation import (
    FloatArray,
    as_count,
    as_positive,
    at_most,
    check_type,
)
from robust_ctrl.campaign.scheduler import SCHEDULER_TIMEOUT
from robust_ctrl.caps import MAX_BUDGET
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.registry import registration
from robust_ctrl.design.basis import ZOH_LIMIT
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.robustness.box import UncertaintyBox, scaled_distribution
from robust_ctrl.robustness.record import SearchRecord
from robust_ctrl.robustness.reference_box import ReferenceBox
from robust_ctrl.robustness.search import WorstCase, worst_case

#: Largest alpha tried when the box has no relative half-width (only a
#: payload, a disturbance or an initial error), which could grow forever.
ALPHA_CAP = 16.0
#: Bisection steps of the sufficient margin (on the design's bounds: cheap).
SUFFICIENT_STEPS = 40


@dataclass(frozen=True)
class Sufficient:
    """The margin the continuous-time theory guarantees, where it has one.

    Attributes:
        law: The controller key.
        alpha: Largest alpha at which the law's switching gain exceeds its
            bound on every joint along the reference (None: the theory
            states no such condition for this law).
        bound: The design bound the gain is held to (``"mismatch"``,
            ``"required_torque"``), or None.
        joint: The joint that binds it (None where there is no bound).
        at_limit: Whether alpha is the box's largest (no joint binds before).
        premise: None, or why sampling already breaks the theory's premise
            (the held loop past its zero-order-hold limit).
    """

    law: str
    alpha: float | None
    bound: str | None
    joint: str | None
    at_limit: bool
    premise: str | None

    def __str__(self) -> str:
        """``sufficient (continuous time) >= a`` or why there is none."""
        if self.alpha is None:
            return "no sufficient condition (continuous time) for this law"
        text = f"sufficient (continuous time) >= {self.alpha:.3g}"
        if self.joint is not None and not self.at_limit:
            text += f" ({self.bound} on {self.joint})"
        if self.premise is not None:
            text += f"; {self.premise}"
        return text


def _largest(declared: UncertaintyDistribution) -> float:
    largest = UncertaintyBox.largest_alpha_of(declared)
    return ALPHA_CAP if math.isinf(largest) else largest


def sufficient_margin(
    problem: TrackingProblem,
    law: str,
    uncertainty: UncertaintyDistribution | None = None,
) -> Sufficient:
    """The continuous-time theory's margin of ``law`` in ``problem``'s design.

    The law's registration names the bound its switching gain ``k`` must
    exceed (``Registration.bound``); the bound over the box scaled by alpha
    is the design's (:class:`~robust_ctrl.design.basis.DesignBasis`, exact at
    each reference sample), so the margin is the largest alpha with
    k > bound(alpha) on every joint, found by bisection (the bound grows
    with alpha). On the reference only: the theory's condition holds along
    the states the arm visits, which stay near it once tracking.

    Args:
        problem: The study; its design holds the gains.
        law: Controller key.
        uncertainty: The box; the design's declared one when None.

    Returns:
        The margin, or a :class:`Sufficient` with ``alpha=None`` for a law
        whose theory has no such condition.
    """
    report = problem.design.laws.get(law)
    if report is None:
        raise ConfigurationError(
            f"law {law!r} is not in the problem's design ({tuple(problem.design.laws)})"
        )
    premise = (
        f"sampling breaks its premise: T lambda_max = {report.zoh:.3g} >= "
        f"{ZOH_LIMIT:g} (the held loop is unstable under zero-order hold)"
        if report.zoh >= ZOH_LIMIT
        else None
    )
    bound = registration(law).bound
    gain = report.parameters.get("k")
    if bound is None or gain is None:
        return Sufficient(law, None, None, None, False, premise)
    k = np.abs(np.asarray(gain, dtype=float))
    basis = problem.design.basis
    declared = basis.uncertainty if uncertainty is None else uncertainty
    names = basis.nominal.dof_names

    def margin_left(alpha: float) -> FloatArray:
        scaled = basis.rebuilt(
            problem.reference, scaled_distribution(declared, alpha, basis.nominal)
        )
        return np.asarray(k - getattr(scaled, bound))

    largest = _largest(declared)
    left = margin_left(largest)
    if np.all(left > 0.0):
        return Sufficient(law, largest, bound, None, True, premise)
    low, high = 0.0, largest
    nominal = margin_left(0.0)
    if not np.all(nominal > 0.0):
        joint = names[int(np.argmin(nominal))]
        return Sufficient(law, 0.0, bound, joint, False, premise)
    for _ in range(SUFFICIENT_STEPS):
        middle = 0.5 * (low + high)
        if np.all(margin_left(middle) > 0.0):
            low = middle
        else:
            high = middle
    joint = names[int(np.argmin(margin_left(high)))]
    return Sufficient(law, low, bound, joint, False, premise)


@dataclass(frozen=True)
class Margin:
    """How far past the declared box a law meets the spec.

    Attributes:
        law: The controller key.
        alpha: Largest scale of the box found to meet the spec (0 when even
            the nominal arm fails it).
        passing: The worst member found at ``alpha`` (meets the spec), or
            None when ``alpha`` is 0 and the nominal arm fails.
        breaking: The worst member at the lowest alpha found to fail (the
            top of the final bracket), or None if none failed up to the
            largest alpha tried.
        largest_alpha: The largest alpha the box allows (just under 1 / the
            largest relative half-width; :data:`ALPHA_CAP` without one).
        at_limit: ``alpha`` is the largest alpha: nothing failed.
        sufficient: The continuous-time margin (:func:`sufficient_margin`).
        steps: Every alpha searched, with its worst value and whether it met
            the spec, in order.
        searches: The worst member found at each alpha of ``steps``.
        evaluations: Runs, over every search.
        spec: The spec judged.
    """

    law: str
    alpha: float
    passing: WorstCase | None
    breaking: WorstCase | None
    largest_alpha: float
    at_limit: bool
    sufficient: Sufficient
    steps: tuple[tuple[float, float, bool], ...]
    searches: tuple[WorstCase, ...]
    evaluations: int
    spec: TrackingSpec

    def at(self, alpha: float) -> WorstCase | None:
        """The worst member found at ``alpha``, if that alpha was searched."""
        for worst in self.searches:
            if worst.box.alpha == alpha:
                return worst
        return None

    def __str__(self) -> str:
        """One line: the margin found, the sufficient one, what breaks it."""
        found = f"{self.alpha:.3g}" + (
            f" (the largest alpha, {self.largest_alpha:.3g}: nothing failed)"
            if self.at_limit
            else ""
        )
        text = f"{self.law}: alpha found {found}; {self.sufficient}"
        if self.breaking is not None:
            failed = self.breaking.row.get("spec_reason") or self.breaking.row.get(
                "message"
            )
            text += f"; breaks at alpha {self.breaking.box.alpha:.3g}: {failed}"
        return text


def robustness_margin(
    problem: TrackingProblem,
    law: str,
    uncertainty: UncertaintyDistribution | None = None,
    spec: TrackingSpec | None = None,
    budget: int = 64,
    seed: int = 0,
    *,
    steps: int = 6,
    tolerance: float = 0.05,
    executor: Executor | None = None,
    workers: int = 1,
    task_size: int | None = None,
    scheduler_timeout: float = SCHEDULER_TIMEOUT,
    record: SearchRecord | None = None,
    on_progress: Callable[[float, int, float], object] | None = None,
    reference_box: Mapping[str, tuple[float, float]] | ReferenceBox | None = None,
) -> Margin:
    """The largest scale alpha of the box whose worst case found meets ``spec``.

    alpha = 1 first; while it holds, alpha doubles up to the largest the box
    allows; then bisection between the last alpha that held and the first
    that failed, for at most ``steps`` searches or until the bracket is
    within ``tolerance`` (relative). Each search (:func:`worst_case`,
    ``budget`` runs, the same ``seed``) starts from the worst members of the
    searches before it, so a member that broke a smaller box is tried again.

    Args:
        problem: The study.
        law: Controller key.
        uncertainty: The box at alpha = 1; the design's declared one when None.
        spec: What a run must achieve; the problem's when None.
        budget: Runs per search; >= 1.
        seed: Seed of every search.
        steps: Most bisection searches after the bracket is found; >= 0.
        tolerance: Relative width of the final bracket; > 0.
        executor: As for :func:`worst_case`.
        workers: As for :func:`worst_case`.
        task_size: As for :func:`worst_case`.
        scheduler_timeout: As for :func:`worst_case`.
        record: As for :func:`worst_case`: each search's members are
            labelled by its alpha.
        on_progress: Called after each batch of a search with its alpha,
            the members it evaluated so far and the worst value among them.
        reference_box: As for :func:`worst_case`: searched at every alpha
            (alpha scales the plant's box only).

    Returns:
        The margin; ``passing`` meets the spec at ``alpha`` and ``breaking``
        fails it at the alpha above.

    Raises:
        ConfigurationError: Without a spec, or on a bad law, budget (above
            :data:`~robust_ctrl.caps.MAX_BUDGET` too), steps or tolerance.
        CampaignIncomplete: If a search's member was lost (see
            :func:`worst_case`).
        SearchInterrupted: On Ctrl-C, with the interrupted search's worst so
            far (see :func:`worst_case`).
    """
    check_type("problem", problem, TrackingProblem, "robust_ctrl.TrackingProblem")
    spec = problem.spec if spec is None else spec
    if spec is None:
        raise ConfigurationError(
            "robustness_margin needs a spec: pass spec=TrackingSpec(...) or a "
            "problem that carries one (TrackingProblem.for_robot does)"
        )
    check_type("spec", spec, TrackingSpec, "robust_ctrl.TrackingSpec")
    budget = at_most("budget", as_count("budget", budget, 1), "MAX_BUDGET", MAX_BUDGET)
    as_count("seed", seed, 0)
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise ConfigurationError(f"steps must be a whole number >= 0, got {steps!r}")
    tolerance = as_positive("tolerance", tolerance)
    declared = problem.design.basis.uncertainty if uncertainty is None else uncertainty
    largest = _largest(declared)
    found: dict[float, WorstCase] = {}
    starts: list[FloatArray] = []
    references = (
        reference_box
        if reference_box is None or isinstance(reference_box, ReferenceBox)
        else ReferenceBox.of(reference_box, problem)
    )

    def search(alpha: float) -> WorstCase:
        worst = worst_case(
            problem,
            law,
            declared,
            spec,
            "violation",
            # at alpha = 0 every member is the nominal arm (on the nominal
            # reference, unless the reference is searched too)
            budget if alpha > 0.0 or references is not None else 1,
            seed,
            alpha=alpha,
            executor=executor,
            workers=workers,
            task_size=task_size,
            scheduler_timeout=scheduler_timeout,
            start=_fresh(starts),
            record=record,
            reference_box=references,
            on_progress=None
            if on_progress is None
            else lambda n, value: on_progress(alpha, n, value),
        )
        found[alpha] = worst
        starts.append(worst.trace[int(np.argmax([e.value for e in worst.trace]))].unit)
        return worst

    nominal = search(0.0)
    low, high = 0.0, math.inf
    if nominal.value <= 1.0:
        alpha = min(1.0, largest)
        while True:
            if search(alpha).value <= 1.0:
                low = alpha
                if alpha >= largest:
                    break
                alpha = min(2.0 * alpha, largest)
            else:
                high = alpha
                break
        for _ in range(steps if math.isfinite(high) else 0):
            if high - low <= tolerance * high:
                break
            middle = 0.5 * (low + high)
            if search(middle).value <= 1.0:
                low = middle
            else:
                high = middle
    else:
        high = 0.0
    return Margin(
        law=law,
        alpha=low,
        passing=found[low] if found[low].value <= 1.0 else None,
        breaking=found.get(high),
        largest_alpha=largest,
        at_limit=low >= largest,
        sufficient=sufficient_margin(problem, law, declared),
        steps=tuple((a, w.value, w.value <= 1.0) for a, w in found.items()),
        searches=tuple(found.values()),
        evaluations=sum(w.evaluations for w in found.values()),
        spec=spec,
    )


def _fresh(starts: Sequence[FloatArray]) -> list[FloatArray]:
    """The distinct start points, newest first."""
    out: list[FloatArray] = []
    for unit in reversed(starts):
        if not any(np.array_equal(unit, other) for other in out):
            out.append(unit)
    return out
