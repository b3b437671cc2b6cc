"""Failure probability of a campaign: its estimate, its interval, a stop rule.

A campaign with a spec counts, per law, the draws whose run failed it (a
``fail`` verdict, or a run that diverged or failed). :func:`failure_rate`
states that fraction with its exact two-sided Clopper-Pearson interval:
with x failures in n draws, at confidence 1 - a,

    low  = B(a/2; x, n - x + 1)        (0 when x = 0)
    high = B(1 - a/2; x + 1, n - x)    (1 when x = n)

where B(q; a, b) is the q-quantile of the Beta(a, b) law; the interval
holds the true rate with probability at least 1 - a whatever it is (the
binomial tails, inverted).

:class:`FailureTarget` stops a campaign once the rate is shown below a
target. Its one-sided upper bound at confidence 1 - a / K,
B(1 - a / K; x + 1, n - x), is checked at K looks planned before the
campaign starts (:func:`planned_looks`: geometric, from
:data:`FIRST_LOOK` draws by a factor :data:`LOOK_GROWTH`, the cap last).
Looking K times at a bound of level 1 - a / K errs at some look with
probability at most a (Bonferroni's union bound), so the rate is below the
target at confidence 1 - a when the campaign stops. Bonferroni over planned
looks is chosen over a confidence sequence because its stop has a closed
form a user can check: with no failure, the bound is 1 - (a / K)^(1/n) and
the campaign stops at the first look n > ln(a / K) / ln(1 - target); the
geometric spacing keeps K small (30 looks up to 10 000 draws), which costs
a factor ln(a / K) / ln(a) in draws (about 2.1 at K = 30) over a single
look at a size fixed in advance.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from scipy.stats import beta

from robust_ctrl.errors import ConfigurationError

#: Confidence of the interval and of the stop rule unless told.
CONFIDENCE = 0.95
#: Draws at the first look of a stop rule: one full task.
FIRST_LOOK = 16
#: Ratio of a look's draws to the previous look's.
LOOK_GROWTH = 1.25


def _check_counts(failures: int, draws: int) -> None:
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise ConfigurationError(f"draws must be a whole number >= 1, got {draws!r}")
    if (
        isinstance(failures, bool)
        or not isinstance(failures, int)
        or not 0 <= failures <= draws
    ):
        raise ConfigurationError(
            f"failures must be a whole number in [0, draws = {draws}], got {failures!r}"
        )


def _check_confidence(name: str, confidence: float) -> float:
    if not (isinstance(confidence, int | float) and 0.0 < confidence < 1.0):
        raise ConfigurationError(f"{name} must be in (0, 1), got {confidence!r}")
    return float(confidence)


def upper_bound(failures: int, draws: int, confidence: float) -> float:
    """One-sided Clopper-Pearson upper bound on a binomial rate.

    Args:
        failures: Failures x, in [0, draws].
        draws: Draws n, >= 1.
        confidence: 1 - a, in (0, 1).

    Returns:
        B(1 - a; x + 1, n - x), 1 when x = n: the rate p for which
        P(X <= x | n, p) = a.

    Raises:
        ConfigurationError: On counts or a confidence out of range.
    """
    _check_counts(failures, draws)
    confidence = _check_confidence("confidence", confidence)
    if failures == draws:
        return 1.0
    return float(beta.ppf(confidence, failures + 1, draws - failures))


@dataclass(frozen=True)
class FailureRate:
    """A law's failure fraction over a campaign's draws, with its interval.

    Attributes:
        failures: Draws whose run failed the spec, diverged or failed.
        draws: Draws run (a missing draw is no draw).
        estimate: failures / draws.
        low: Lower end of the two-sided Clopper-Pearson interval.
        high: Upper end.
        confidence: Of the interval, e.g. 0.95.
    """

    failures: int
    draws: int
    estimate: float
    low: float
    high: float
    confidence: float

    def describe(self) -> str:
        """E.g. ``3 of 200 draws fail (0.015; 95% Clopper-Pearson interval ...)``."""
        return (
            f"{self.failures} of {self.draws} draws fail ({self.estimate:.3g}; "
            f"{self.confidence:.0%} Clopper-Pearson interval {self.low:.3g} to "
            f"{self.high:.3g})"
        )

    def to_json(self) -> dict[str, float | int]:
        """The fields as plain data."""
        return {
            "failures": self.failures,
            "draws": self.draws,
            "estimate": self.estimate,
            "low": self.low,
            "high": self.high,
            "confidence": self.confidence,
        }


def failure_rate(
    failures: int, draws: int, confidence: float = CONFIDENCE
) -> FailureRate:
    """The failure fraction with its exact two-sided Clopper-Pearson interval.

    Args:
        failures: Failures x, in [0, draws].
        draws: Draws n, >= 1.
        confidence: 1 - a of the interval, in (0, 1).

    Returns:
        The rate; ``low`` = B(a/2; x, n - x + 1) (0 at x = 0), ``high`` =
        B(1 - a/2; x + 1, n - x) (1 at x = n).

    Raises:
        ConfigurationError: On counts or a confidence out of range.
    """
    _check_counts(failures, draws)
    confidence = _check_confidence("confidence", confidence)
    tail = (1.0 - confidence) / 2.0
    low = 0.0
    if failures > 0:
        low = float(beta.ppf(tail, failures, draws - failures + 1))
    high = upper_bound(failures, draws, 1.0 - tail)
    return FailureRate(failures, draws, failures / draws, low, high, confidence)


def planned_looks(runs: int) -> tuple[int, ...]:
    """The draw counts a stop rule looks at, for a cap of ``runs`` draws.

    ``ceil(FIRST_LOOK * LOOK_GROWTH**k)`` for k = 0, 1, ... below ``runs``,
    then ``runs``: 16, 20, 25, 32, 40, ... (30 looks up to 10 000).

    Raises:
        ConfigurationError: If ``runs`` < 1.
    """
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ConfigurationError(f"runs must be a whole number >= 1, got {runs!r}")
    looks: list[int] = []
    k = 0
    while (n := math.ceil(FIRST_LOOK * LOOK_GROWTH**k)) < runs:
        if not looks or n > looks[-1]:
            looks.append(n)
        k += 1
    return (*looks, runs)


@dataclass(frozen=True)
class FailureTarget:
    """Stop a campaign once its failure rate is shown below ``target``.

    At each of its ``looks`` (draw counts, checked on the draws 0..n-1), every
    law's one-sided upper bound at confidence ``1 - (1 - confidence) / K``
    (K looks: Bonferroni) is computed; the campaign stops at the first look
    where every law's is below ``target``.

    Attributes:
        target: The failure rate to show the rate below, in (0, 1).
        looks: Increasing draw counts >= 1; :func:`planned_looks` of the cap
            for a campaign (:meth:`planned`).
        confidence: Of the statement at the stop, across all looks, in (0, 1).
    """

    target: float
    looks: tuple[int, ...]
    confidence: float = CONFIDENCE

    def __post_init__(self) -> None:
        if not (isinstance(self.target, int | float) and 0.0 < self.target < 1.0):
            raise ConfigurationError(
                f"target_failure must be in (0, 1) (0.01 is 1 %), got {self.target!r}"
            )
        _check_confidence("confidence", self.confidence)
        looks = self.looks
        if (
            not looks
            or any(isinstance(n, bool) or not isinstance(n, int) for n in looks)
            or looks[0] < 1
            or any(b <= a for a, b in itertools.pairwise(looks))
        ):
            raise ConfigurationError(
                f"looks must be increasing whole numbers >= 1, got {looks!r}"
            )

    @classmethod
    def planned(
        cls, target: float, runs: int, confidence: float = CONFIDENCE
    ) -> FailureTarget:
        """The rule of a campaign capped at ``runs`` draws (:func:`planned_looks`)."""
        return cls(target, planned_looks(runs), confidence)

    @property
    def level(self) -> float:
        """Confidence of the bound at each look: 1 - (1 - confidence) / K."""
        return 1.0 - (1.0 - self.confidence) / len(self.looks)

    def bound(self, failures: int, draws: int) -> float:
        """The corrected one-sided upper bound at ``failures`` of ``draws``."""
        return upper_bound(failures, draws, self.level)

    def met(self, failures: int, draws: int) -> bool:
        """Whether the corrected bound is below the target."""
        return self.bound(failures, draws) < self.target

    def describe(self) -> str:
        """The rule in words."""
        return (
            f"stop once every law's failure rate is below {self.target:g} at "
            f"{self.confidence:.0%} confidence (one-sided Clopper-Pearson, "
            f"Bonferroni over {len(self.looks)} looks up to {self.looks[-1]} draws)"
        )


@dataclass(frozen=True)
class TargetOutcome:
    """How a campaign with a :class:`FailureTarget` ended.

    Attributes:
        rule: The rule.
        draws: Draws in the table: the look it stopped at, or the cap.
        stopped: True when every law's bound fell below the target; False
            when the cap was reached first.
        bounds: Per law, its corrected upper bound at ``draws``.
    """

    rule: FailureTarget
    draws: int
    stopped: bool
    bounds: dict[str, float]

    def describe(self) -> str:
        """One line: where it stopped and why, or that the cap came first."""
        worst = max(self.bounds.values())
        share = f"{self.rule.confidence:.0%}"
        if self.stopped:
            return (
                f"target failure rate {self.rule.target:g}: stopped at {self.draws} "
                f"draws, every law's {share} upper bound below it (largest "
                f"{worst:.3g}; Bonferroni over {len(self.rule.looks)} looks)"
            )
        above = [law for law, b in self.bounds.items() if b >= self.rule.target]
        return (
            f"target failure rate {self.rule.target:g}: not shown, the cap of "
            f"{self.draws} draws came first (the {share} upper bound is "
            f"{worst:.3g}, above the target for {', '.join(above)}; Bonferroni "
            f"over {len(self.rule.looks)} looks)"
        )

    def to_json(self) -> dict[str, object]:
        """The outcome as plain data."""
        return {
            "target": self.rule.target,
            "confidence": self.rule.confidence,
            "correction": "bonferroni",
            "looks": list(self.rule.looks),
            "draws": self.draws,
            "stopped": self.stopped,
            "bounds": dict(self.bounds),
        }
