"""The reference's parameters as search coordinates: which trajectory breaks a law.

A worst-case search over the plant asks which arm breaks a controller on
the designed motion. :class:`ReferenceBox` adds the motion itself: factors
of the nominal reference's values (a joint-space sinusoid's amplitude and
frequency, every joint's scaled together), bounded by the user and by
feasibility. The gains stay those designed for the nominal reference; the
spec a search judges by is the caller's, fixed in absolute units.

Each candidate reference is checked, before it runs, by the check the
design refuses a reference with (:meth:`DesignReport.infeasibility_error`
on the design's basis rebuilt for the candidate: position and velocity
limits along it and, when the study enforces effort limits, the worst
torque over the declared set). A refused candidate is moved towards the
nominal reference by bisection (:data:`REPAIR_STEPS` halvings) to the
feasible point nearest it on that segment: a deterministic function of the
candidate, so that a resumed search asks for the same members. The move
costs feasibility checks (about 10 ms each on the paper's SCARA), not
runs.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.analysis.report import DesignReport
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.reference.joint_space import Sinusoid

#: What a reference box can vary, per kind of reference, in search order.
SINUSOID_KEYS = ("amplitude", "frequency")
#: Halvings of the segment from a refused candidate to the nominal reference.
REPAIR_STEPS = 10
#: Prefix of a reference factor's name in results (``reference_amplitude``).
PREFIX = "reference_"


def check_bounds(
    bounds: Mapping[str, tuple[float, float]],
) -> dict[str, tuple[float, float]]:
    """Refuse a bad reference box by name; its ranges in search order.

    Args:
        bounds: Factor ranges by key (:data:`SINUSOID_KEYS`), each (low,
            high) with 0 < low <= high, finite.

    Returns:
        The ranges as floats, in :data:`SINUSOID_KEYS` order.

    Raises:
        ConfigurationError: On an unknown key, an empty box, or a range that
            is not finite, not positive or inverted.
    """
    if not isinstance(bounds, Mapping) or not bounds:
        raise ConfigurationError(
            f"reference_box: expected some of {SINUSOID_KEYS} mapped to (low, high) "
            f"factors, got {bounds!r}"
        )
    for key in bounds:
        if key not in SINUSOID_KEYS:
            raise ConfigurationError(
                f"reference_box: unknown key {key!r}; a joint-space sinusoid's "
                f"are {SINUSOID_KEYS}"
            )
    ranges: dict[str, tuple[float, float]] = {}
    for key in SINUSOID_KEYS:
        if key not in bounds:
            continue
        try:
            low, high = (float(v) for v in bounds[key])
        except (TypeError, ValueError):
            raise ConfigurationError(
                f"reference_box: {key} must be (low, high) factors, got {bounds[key]!r}"
            ) from None
        if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low <= high):
            raise ConfigurationError(
                f"reference_box: {key} must be factors 0 < low <= high, finite, "
                f"got ({low:g}, {high:g})"
            )
        ranges[key] = (low, high)
    return ranges


@dataclass(frozen=True, eq=False)
class ReferenceBox:
    """Factors of the nominal reference's parameters, as unit coordinates.

    Build it with :meth:`of`.

    Attributes:
        ranges: Factor range (low, high) per key, in :data:`SINUSOID_KEYS`
            order.
        nominal: The designed reference (factor 1 everywhere).
        problem: The study whose design checks each candidate.
    """

    ranges: dict[str, tuple[float, float]]
    nominal: Sinusoid
    problem: TrackingProblem

    @classmethod
    def of(
        cls, bounds: Mapping[str, tuple[float, float]], problem: TrackingProblem
    ) -> ReferenceBox:
        """The box of ``bounds`` around ``problem``'s reference.

        Raises:
            ConfigurationError: On bad ``bounds`` (:func:`check_bounds`), a
                reference that is not a joint-space sinusoid (naming what a
                reference box supports), or a nominal point of the box (the
                factors nearest 1) that the design's feasibility check
                refuses.
        """
        ranges = check_bounds(bounds)
        reference = problem.reference
        if not isinstance(reference, Sinusoid):
            raise ConfigurationError(
                "reference_box: the problem's reference is a "
                f"{type(reference).__name__}; a reference box varies a "
                f"joint-space Sinusoid's {SINUSOID_KEYS} only"
            )
        box = cls(ranges, reference, problem)
        error = box._infeasibility(box.anchor())
        if error is not None:
            raise ConfigurationError(
                f"reference_box: its point nearest the nominal reference "
                f"({box.describe_unit(box.anchor())}) is refused: {error}"
            )
        return box

    @property
    def dimension(self) -> int:
        """Coordinates it adds to a search."""
        return len(self.ranges)

    @property
    def names(self) -> tuple[str, ...]:
        """Each coordinate's name in results (``reference_amplitude``, ...)."""
        return tuple(PREFIX + key for key in self.ranges)

    def factors(self, unit: FloatArray) -> dict[str, float]:
        """The factors at ``unit`` (k,), by name."""
        return {
            PREFIX + key: low + float(u) * (high - low)
            for (key, (low, high)), u in zip(self.ranges.items(), unit, strict=True)
        }

    def reference(self, unit: FloatArray) -> Sinusoid:
        """The reference at ``unit`` (k,): the nominal's shape, scaled."""
        factors = self.factors(unit)
        r = self.nominal
        return Sinusoid(
            r.origin,
            r.amplitude * factors.get(PREFIX + "amplitude", 1.0),
            r.frequency * factors.get(PREFIX + "frequency", 1.0),
            r.phase,
            r.model,
            waveform=r.waveform,
        )

    def anchor(self) -> FloatArray:
        """The unit point nearest the nominal reference (factor 1), (k,)."""
        return np.array(
            [
                min(1.0, max(0.0, (1.0 - low) / (high - low))) if high > low else 0.0
                for low, high in self.ranges.values()
            ]
        )

    def corners(self) -> list[FloatArray]:
        """The box's corners, (k,) each; the most demanding (all high) first."""
        return [
            np.array(corner, dtype=float)
            for corner in itertools.product((1.0, 0.0), repeat=self.dimension)
        ]

    def _infeasibility(self, unit: FloatArray) -> str | None:
        """Why the design's check refuses the reference at ``unit``; None if not."""
        basis = self.problem.design.basis
        candidate = basis.rebuilt(self.reference(unit), basis.uncertainty)
        check = DesignReport("feasibility check", candidate, {}, basis.physics_step())
        error = check.infeasibility_error(torque=self.problem.effort_limits)
        return None if error is None else str(error)

    def repair(self, unit: FloatArray) -> tuple[FloatArray, bool]:
        """``unit`` (k,), or the feasible point nearest it towards the anchor.

        Returns:
            (the point to run, whether ``unit`` was refused).
        """
        if self._infeasibility(unit) is None:
            return unit, False
        # bisection on the segment: the anchor end is feasible (checked by of)
        anchor = self.anchor()
        feasible, refused = 0.0, 1.0
        for _ in range(REPAIR_STEPS):
            middle = 0.5 * (feasible + refused)
            if self._infeasibility(anchor + middle * (unit - anchor)) is None:
                feasible = middle
            else:
                refused = middle
        return anchor + feasible * (unit - anchor), True

    def describe_unit(self, unit: FloatArray) -> str:
        """The factors at ``unit``, ``reference_amplitude=1.2, ...``."""
        return ", ".join(f"{n}={v:.4g}" for n, v in self.factors(unit).items())

    def describe(self) -> str:
        """What is searched, in one line (for reports and a study's plan)."""
        return "reference " + ", ".join(
            f"{key} x {low:g}-{high:g}" for key, (low, high) in self.ranges.items()
        )
