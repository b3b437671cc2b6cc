"""A robustness study of several laws: what ``robust-ctrl robustness`` prints.

Per law: the robustness margin found (:func:`robustness_margin`) beside the
sufficient one where the theory gives it, the worst member at alpha = 1 and
its verdict, and Monte Carlo's worst over the same box at the same budget
(and optionally at larger ones), with the runs and the wall time each took.

With ``out`` every run is a campaign row written as it finishes
(:mod:`robust_ctrl.robustness.record`), and ``resume=True`` continues a
study that was stopped (Ctrl-C, ``kill -9``, a lost worker or scheduler):
the study it returns is an uninterrupted one's in every field but the wall
times.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path

from robust_ctrl.campaign.scheduler import SCHEDULER_TIMEOUT
from robust_ctrl.campaign.table import Row
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.registry import label
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import ConfigurationError, SearchInterrupted
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.progress import progress_bar
from robust_ctrl.robustness.box import UncertaintyBox
from robust_ctrl.robustness.margin import Margin, robustness_margin
from robust_ctrl.robustness.phases import PHASES
from robust_ctrl.robustness.record import SearchRecord
from robust_ctrl.robustness.reference_box import ReferenceBox
from robust_ctrl.robustness.search import WorstCase, monte_carlo, worst_case


@dataclass(frozen=True)
class MonteCarloWorst:
    """The worst of a Monte Carlo sample of the box.

    Attributes:
        runs: Draws.
        value: Worst spec violation among them.
        row: Its campaign row.
        seconds: Wall time (its share of the largest sample's, which holds it).
    """

    runs: int
    value: float
    row: Row
    seconds: float


@dataclass(frozen=True)
class LawRobustness:
    """One law's robustness.

    Attributes:
        law: Controller key.
        margin: The margin search (its ``steps`` include alpha = 1).
        worst: The worst member found at alpha = 1 (the declared box).
        monte_carlo: Monte Carlo's worst at the budget and the larger samples.
        seconds: Wall time of the margin search (and of the search at
            alpha = 1 when the margin did not reach it).
        evaluations: Runs of those searches.
    """

    law: str
    margin: Margin
    worst: WorstCase
    monte_carlo: tuple[MonteCarloWorst, ...]
    seconds: float
    evaluations: int


@dataclass(frozen=True)
class RobustnessStudy:
    """Robustness of several laws on one problem.

    Attributes:
        robot: The robot's name.
        box: What was searched at alpha = 1 (:meth:`UncertaintyBox.describe`).
        spec: The spec.
        budget: Runs per worst-case search.
        seed: Seed of the searches and of the Monte Carlo draws.
        laws: Per law, its robustness.
        duration: Of each run, in s.
        reference_box: The reference box searched beside the plant's
            (:meth:`ReferenceBox.describe`); "" when the reference was fixed.
    """

    robot: str
    box: str
    spec: TrackingSpec
    budget: int
    seed: int
    laws: tuple[LawRobustness, ...]
    duration: float
    reference_box: str = ""


def run_study(
    problem: TrackingProblem,
    controllers: Sequence[str],
    spec: TrackingSpec,
    uncertainty: UncertaintyDistribution | None = None,
    budget: int = 64,
    seed: int = 0,
    *,
    steps: int = 4,
    samples_of: Sequence[int] = (),
    executor: Executor | None = None,
    workers: int = 1,
    scheduler_timeout: float = SCHEDULER_TIMEOUT,
    out: str | Path | None = None,
    overwrite: bool = False,
    resume: bool = False,
    progress: bool = False,
    reference_box: Mapping[str, tuple[float, float]] | ReferenceBox | None = None,
) -> RobustnessStudy:
    """Margin, worst case and Monte Carlo baselines of every law.

    Args:
        problem: The study (gains designed or given).
        controllers: Laws.
        spec: What a run must achieve.
        uncertainty: The declared box; the design's when None.
        budget: Runs per worst-case search, and of the first Monte Carlo
            baseline.
        seed: Seed of every search and draw.
        steps: Bisection searches of the margin.
        samples_of: Further Monte Carlo sample sizes (e.g. 1024).
        executor: Where the runs go (see :func:`worst_case`).
        workers: Process-pool size without an executor (1: in this process).
        scheduler_timeout: How long a lost Dask scheduler is waited for, in s.
        out: Table of every run (``.csv`` or ``.parquet``), appended to as
            runs finish (its ``.partial.csv`` log) and written whole at the
            end or on an interruption, keyed by law, search (the margin
            step's alpha, or the Monte Carlo baseline) and member.
        overwrite: Replace an existing ``out``.
        resume: Continue the study ``out`` holds: its runs are not run
            again, the others are, and the study is an uninterrupted one's
            (but the wall times). The stored rows must be of this study
            (conditions, laws, seed, budget and box; each member's drawn
            parameters).
        progress: A progress bar per law (tqdm, on stderr), showing the
            worst value the running search has found so far.
        reference_box: The reference's parameters searched beside the
            plant's (see :func:`worst_case`), e.g. ``{"amplitude": (0.5,
            1.5)}``; part of the study's plan (a resume under another box is
            refused). The Monte Carlo baselines keep the problem's
            reference.

    Returns:
        The study.

    Raises:
        ConfigurationError: On bad input, or an ``out`` that cannot be
            written, exists (without ``overwrite`` or ``resume``) or, with
            ``resume``, holds another study — before any run.
        CampaignIncomplete: If a run was lost (a worker died twice, the
            executor lost it); the runs done are in ``out``.
        SearchInterrupted: On SIGINT, after the workers are ended and the
            runs done written to ``out``; it carries the running law's worst
            so far (its search's, when the search was done and its Monte Carlo
            baseline was running).
    """
    declared = problem.design.basis.uncertainty if uncertainty is None else uncertainty
    if out is None and (overwrite or resume):
        raise ConfigurationError("overwrite and resume need an out file")
    references = (
        reference_box
        if reference_box is None or isinstance(reference_box, ReferenceBox)
        else ReferenceBox.of(reference_box, problem)
    )
    described = "" if references is None else references.describe()
    record = None
    if out is not None:
        record = SearchRecord.open(
            out,
            dataclasses.replace(problem, spec=spec),
            controllers,
            f"seed={seed} budget={budget} phases={PHASES} box="
            + UncertaintyBox.of(declared, problem.nominal).describe()
            + ("" if references is None else f"; {described}"),
            overwrite=overwrite,
            resume=resume,
            varies=() if references is None else ("reference",),
        )
    complete = False
    try:
        laws = _study_laws(
            problem,
            controllers,
            spec,
            declared,
            budget,
            seed,
            steps,
            samples_of,
            {
                "executor": executor,
                "workers": workers,
                "scheduler_timeout": scheduler_timeout,
                "record": record,
            },
            progress,
            references,
        )
        complete = True
    finally:
        if record is not None:
            record.finish(complete)
    return RobustnessStudy(
        robot=problem.nominal.name,
        box=UncertaintyBox.of(declared, problem.nominal).describe(),
        spec=spec,
        budget=budget,
        seed=seed,
        laws=tuple(laws),
        duration=problem.duration,
        reference_box=described,
    )


def _study_laws(
    problem: TrackingProblem,
    controllers: Sequence[str],
    spec: TrackingSpec,
    declared: UncertaintyDistribution,
    budget: int,
    seed: int,
    steps: int,
    samples_of: Sequence[int],
    where: dict,
    progress: bool,
    references: ReferenceBox | None,
) -> list[LawRobustness]:
    """Each law's robustness, in order; ``where``: the searches' keywords.

    ``references``: the reference box of the searches (not of the Monte
    Carlo baselines), or None.
    """
    laws = []
    with progress_bar(len(controllers), "law", "robustness", progress) as advance:
        for law in controllers:

            def show(alpha: float, n: int, value: float, law: str = law) -> None:
                advance(
                    0,
                    f"{law} alpha {alpha:.3g}: worst {_value(value)} after {n} runs",
                )

            start = time.perf_counter()
            margin = robustness_margin(
                problem,
                law,
                declared,
                spec,
                budget,
                seed,
                steps=steps,
                on_progress=show,
                reference_box=references,
                **where,
            )
            # when even the nominal arm fails, the margin stops at alpha = 0:
            # the declared box is still what a user asks about
            worst = margin.at(1.0) or worst_case(
                problem,
                law,
                declared,
                spec,
                "violation",
                budget,
                seed,
                on_progress=lambda n, value: show(1.0, n, value),
                reference_box=references,
                **where,
            )
            seconds = time.perf_counter() - start
            sizes = sorted({budget, *samples_of})
            start = time.perf_counter()
            # one sample of the largest size: the first n draws are the
            # campaign of n (same seed)
            try:
                draws = monte_carlo(
                    problem,
                    law,
                    declared,
                    spec,
                    "violation",
                    sizes[-1],
                    seed,
                    **where,
                )
            except KeyboardInterrupt:
                # the law's search is done: its worst is what the study found
                raise SearchInterrupted(
                    f"interrupted the Monte Carlo baseline of {law}, its search "
                    f"done: worst {worst.value:.6g} after {worst.evaluations} runs",
                    worst,
                ) from None
            each = (time.perf_counter() - start) / len(draws)
            samples = []
            for runs in sizes:
                worst_draw = max(draws[:runs], key=lambda e: e.value)
                samples.append(
                    MonteCarloWorst(runs, worst_draw.value, worst_draw.row, each * runs)
                )
            searched = margin.evaluations + (
                0 if margin.at(1.0) is worst else worst.evaluations
            )
            laws.append(
                LawRobustness(law, margin, worst, tuple(samples), seconds, searched)
            )
            advance(1)
    return laws


def _value(value: float) -> str:
    if math.isinf(value):
        return "inf (diverged)"
    digits = 3
    # a failing violation must not print as the threshold it fails (1.002)
    while value > 1.0 and float(f"{value:.{digits}g}") <= 1.0 and digits < 12:
        digits += 1
    return f"{value:.{digits}g}"


def _gain(worst: WorstCase) -> str:
    """The runs a search took and what its last quarter of budget added."""
    spent = f"found in {worst.evaluations} of {worst.budget} runs"
    if worst.improvement_last_quarter == 0.0:
        return f"{spent}; the last quarter of the budget did not raise the worst"
    relative = worst.relative_improvement_last_quarter
    share = "" if math.isinf(relative) else f", {relative:.1%}"
    return (
        f"{spent}; the last quarter of the budget raised the worst by "
        f"{_value(worst.improvement_last_quarter)}{share} (more budget may "
        "find worse)"
    )


def format_study(study: RobustnessStudy) -> str:
    """The study as text: a table per law, then each worst member."""
    width = 2 + max(len(label(entry.law)) for entry in study.laws)
    searched = (
        f"{study.box}; {study.reference_box}" if study.reference_box else study.box
    )
    lines = [
        f"Robustness of {study.robot!r}: {searched}; {study.duration:g} s runs, "
        f"{study.budget} runs per search, seed {study.seed}",
        f"spec: {study.spec.describe()} (violation <= 1 passes)",
        "",
        "alpha scales the declared box (1 = as declared). Found: the largest alpha "
        "whose worst case found meets the spec (an upper estimate: a search can "
        "miss the true worst; 0! when even the nominal arm fails it). "
        "Sufficient: the largest alpha at which the continuous-time theory's "
        "sliding condition holds (switching gain above its bound along the "
        "reference): a guarantee of reaching the layer in continuous time, not "
        "of the spec, and none where sampling breaks the premise (*).",
        "",
        f"{'law':<{width}}{'alpha found':>12}{'sufficient':>12}{'worst @1':>12}"
        + "".join(f"{f'MC {m.runs}':>12}" for m in study.laws[0].monte_carlo)
        + f"{'runs':>8}{'time s':>9}",
    ]
    for entry in study.laws:
        m = entry.margin
        largest = max(entry.monte_carlo, key=lambda mc: mc.runs)
        found = f"{m.alpha:.3g}" + ("+" if m.at_limit else "")
        if m.passing is None:
            found = "0!"
        sufficient = (
            "-" if m.sufficient.alpha is None else f"{m.sufficient.alpha:.3g}"
        ) + ("*" if m.sufficient.premise else "")
        lines.append(
            f"{label(entry.law):<{width}}{found:>12}"
            f"{sufficient:>12}{_value(entry.worst.value):>12}"
            + "".join(f"{_value(mc.value):>12}" for mc in entry.monte_carlo)
            # the samples are prefixes of the largest one: it alone was run
            + f"{entry.evaluations + largest.runs:>8}"
            f"{entry.seconds + largest.seconds:>9.1f}"
        )
    if any(entry.margin.at_limit for entry in study.laws):
        lines.append("  (+: nothing failed up to the largest alpha the box allows)")
    for entry in study.laws:
        w = entry.worst
        verdict = "meets the spec" if w.value <= 1.0 else "FAILS the spec"
        lines += [
            "",
            f"{entry.law}: {entry.margin.sufficient}",
            f"  worst member of the declared box ({verdict}, violation "
            f"{_value(w.value)}): {w.describe()}",
            f"  {_gain(w)}",
        ]
        if w.reference_box is not None:
            lines.append(
                f"  {w.reference_box.describe()} (factors of the nominal's; "
                f"gains as designed for it): {w.refused} candidate "
                "references refused as infeasible, moved to the feasible point "
                "nearest them (no run spent on them)"
            )
        if w.value > 1.0:
            why = w.row.get("spec_reason") or w.row.get("message") or ""
            lines.append(f"  why: {why}")
        if entry.margin.breaking is not None and entry.margin.breaking is not w:
            b = entry.margin.breaking
            why = b.row.get("spec_reason") or b.row.get("message") or ""
            lines.append(f"  breaks at alpha {b.box.alpha:.3g}: {why}")
    return "\n".join(lines)


def study_to_json(study: RobustnessStudy) -> dict:
    """The study as plain data."""

    def finite(value: float) -> float | str:
        return value if math.isfinite(value) else "inf"

    return {
        "robot": study.robot,
        "box": study.box,
        "spec": study.spec.describe(),
        "budget": study.budget,
        "seed": study.seed,
        "duration": study.duration,
        "reference_box": study.reference_box,
        "laws": {
            entry.law: {
                "alpha_found": entry.margin.alpha,
                "alpha_at_limit": entry.margin.at_limit,
                "largest_alpha": entry.margin.largest_alpha,
                "sufficient_alpha": entry.margin.sufficient.alpha,
                "sufficient_premise": entry.margin.sufficient.premise,
                "steps": [
                    {"alpha": a, "worst": finite(v), "met": met}
                    for a, v, met in entry.margin.steps
                ],
                "worst_at_1": finite(entry.worst.value),
                "worst_member": {
                    n: entry.worst.parameters[n] for n in entry.worst.box.names
                },
                "worst_reference": entry.worst.reference,
                "reference_refused": entry.worst.refused,
                "worst_reason": entry.worst.row.get("spec_reason"),
                "worst_evaluations": entry.worst.evaluations,
                "worst_budget": entry.worst.budget,
                "worst_improvement_last_quarter": finite(
                    entry.worst.improvement_last_quarter
                ),
                "worst_relative_improvement_last_quarter": finite(
                    entry.worst.relative_improvement_last_quarter
                ),
                "monte_carlo": [
                    {"runs": mc.runs, "worst": finite(mc.value), "seconds": mc.seconds}
                    for mc in entry.monte_carlo
                ],
                "evaluations": entry.evaluations,
                "seconds": entry.seconds,
            }
            for entry in study.laws
        },
    }
