"""Design, then verify: search each law's worst case and redesign while it fails.

The design's bounds (:mod:`robust_ctrl.design.basis`) are exact over the
declared box at every reference sample, so the worst member a search finds
is already in the set the gains were designed for: adding it to the design
set, as MATLAB's ``systune`` does with the members it finds, would change
nothing here. What breaks a spec is what the bounds do not see: sampling,
the states off the reference, the steady error inside a boundary layer. So
a failing law is redesigned for a wider set than declared (every half-width
times ``widen``, up to the box's largest), which raises its robust gains
and bounds, and verified again; after ``rounds`` rounds a law that still
fails is reported as not meeting the spec at this rate, with the member
that breaks it.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from robust_ctrl._validation import as_positive, check_type
from robust_ctrl.analysis.report import DesignReport
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import ConfigurationError, DesignWarning
from robust_ctrl.robustness.box import UncertaintyBox, scaled_distribution
from robust_ctrl.robustness.search import WorstCase, worst_case

#: Factor on the design set's half-widths per redesign round.
WIDEN = 1.5


@dataclass(frozen=True)
class Round:
    """One verification round of one law.

    Attributes:
        law: The controller key.
        design_alpha: Scale of the set the law's gains were designed for
            (1: as declared).
        worst: The worst member found over the declared box.
        changed: Per gain, the largest relative change from the first
            design (empty in the first round).
    """

    law: str
    design_alpha: float
    worst: WorstCase
    changed: dict[str, float]


@dataclass(frozen=True)
class Verification:
    """What :func:`verify` found and changed.

    Attributes:
        problem: The study with the final gains.
        spec: The spec judged.
        rounds: Every round, law by law.
        met: Per law, whether its last round met the spec.
    """

    problem: TrackingProblem
    spec: TrackingSpec
    rounds: tuple[Round, ...]
    met: dict[str, bool]

    def __str__(self) -> str:
        """Per law: met or not, what changed, the member that breaks it."""
        lines = [f"verification against: {self.spec.describe()}"]
        for law, met in self.met.items():
            mine = [r for r in self.rounds if r.law == law]
            last = mine[-1]
            if met and len(mine) == 1:
                lines.append(
                    f"  {law}: met as designed (worst violation "
                    f"{last.worst.value:.3g} over {last.worst.evaluations} runs)"
                )
                continue
            change = ", ".join(f"{k} x{1 + v:.3g}" for k, v in last.changed.items())
            if met:
                lines.append(
                    f"  {law}: met after redesign for alpha = "
                    f"{last.design_alpha:.3g} ({change})"
                )
            else:
                reason = last.worst.row.get("spec_reason") or last.worst.row.get(
                    "message"
                )
                lines.append(
                    f"  {law}: NOT met at this rate after {len(mine)} rounds "
                    f"(worst violation {last.worst.value:.3g}: {reason}); the member "
                    f"that breaks it: {last.worst.describe()}"
                )
        return "\n".join(lines)


def _changes(first: DesignReport, now: DesignReport, law: str) -> dict[str, float]:
    out = {}
    for name, value in now.parameters(law).items():
        old = np.asarray(first.parameters(law)[name], dtype=float)
        new = np.asarray(value, dtype=float)
        if old.shape == new.shape and old.size and not np.array_equal(old, new):
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(old != 0.0, new / old - 1.0, 0.0)
            out[name] = float(ratio.flat[np.argmax(np.abs(ratio))])
    return out


def verify(
    problem: TrackingProblem,
    spec: TrackingSpec | None = None,
    controllers: Sequence[str] | None = None,
    budget: int = 128,
    rounds: int = 3,
    seed: int = 0,
    *,
    widen: float = WIDEN,
    executor: Executor | None = None,
) -> Verification:
    """Verify every law of a designed problem on its worst case; redesign on failure.

    Args:
        problem: A problem whose gains were designed (``for_robot``).
        spec: What a run must achieve; the problem's when None.
        controllers: Laws to verify; every law of the design when None.
        budget: Runs per worst-case search; >= 1.
        rounds: Most searches per law (the first included); >= 1.
        seed: Seed of every search.
        widen: Factor on the design set's half-widths per redesign; > 1.
        executor: As for :func:`~robust_ctrl.robustness.worst_case`.

    Returns:
        The verification; ``problem`` carries the final gains.

    Raises:
        ConfigurationError: Without a spec, for given (not designed) gains,
            or on a bad ``rounds`` or ``widen``.
    """
    check_type("problem", problem, TrackingProblem, "robust_ctrl.TrackingProblem")
    spec = problem.spec if spec is None else spec
    if spec is None:
        raise ConfigurationError("verify needs a spec: pass spec=TrackingSpec(...)")
    check_type("spec", spec, TrackingSpec, "robust_ctrl.TrackingSpec")
    if isinstance(controllers, str):
        raise ConfigurationError(
            f"controllers must be a list of keys, got the string {controllers!r} "
            f"(pass [{controllers!r}])"
        )
    if not problem.design.for_the_rate:
        raise ConfigurationError(
            "verify redesigns gains: the problem's gains must be designed "
            "(TrackingProblem.for_robot), not given"
        )
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 1:
        raise ConfigurationError(f"rounds must be a whole number >= 1, got {rounds!r}")
    if not as_positive("widen", widen) > 1.0:
        raise ConfigurationError(f"widen must be > 1, got {widen!r}")
    laws = list(problem.design.laws if controllers is None else controllers)
    basis = problem.design.basis
    declared = basis.uncertainty
    largest = UncertaintyBox.largest_alpha_of(declared)
    first, design = problem.design, problem.design
    done: list[Round] = []
    met: dict[str, bool] = {}
    for law in laws:
        alpha = 1.0
        for attempt in range(rounds):
            current = dataclasses.replace(problem, design=design)
            worst = worst_case(
                current,
                law,
                declared,
                spec,
                "violation",
                budget,
                seed,
                executor=executor,
            )
            done.append(Round(law, alpha, worst, _changes(first, design, law)))
            met[law] = bool(worst.value <= 1.0)
            if met[law] or attempt == rounds - 1 or alpha >= largest:
                break
            alpha = min(alpha * widen, largest)
            wider = basis.rebuilt(
                problem.reference, scaled_distribution(declared, alpha, basis.nominal)
            )
            with warnings.catch_warnings():
                # the wider set's own design warnings are not the user's:
                # the next round's verdict says whether it holds
                warnings.simplefilter("ignore", DesignWarning)
                redesigned = DesignReport.design(wider, [law]).laws[law]
            design = dataclasses.replace(design, laws={**design.laws, law: redesigned})
    return Verification(
        dataclasses.replace(problem, design=design), spec, tuple(done), met
    )
