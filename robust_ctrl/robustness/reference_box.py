"""The reference's parameters as search coordinates: which trajectory breaks a law.

A worst-case search over the plant asks which arm breaks a controller on
the designed motion. :class:`ReferenceBox` adds the motion itself: factors
of the nominal reference's values (a joint-space sinusoid's amplitude and
frequency, every joint's scaled together; a task-space circle's radius and
angular speed) and offsets of a circle's centre, in m, bounded by the user
and by feasibility. The gains stay those designed for the nominal reference; the
spec a search judges by is the caller's, fixed in absolute units.

Each candidate reference is checked, before it runs, by the check the
design refuses a reference with (for a circle, after its inverse
kinematics: a candidate the arm cannot follow, out of reach, through a
singularity or past a joint's limit, is refused with the reason the
reference gives) (:meth:`DesignReport.infeasibility_error`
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

import dataclasses
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.analysis.report import DesignReport
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.reference.base import Reference
from robust_ctrl.reference.joint_space import Sinusoid
from robust_ctrl.reference.paths import CirclePath
from robust_ctrl.reference.task_space import TaskSpaceReference

#: What a reference box can vary on a joint-space sinusoid, in search order:
#: factors of its amplitude and frequency.
SINUSOID_KEYS = ("amplitude", "frequency")
#: What it can vary on a task-space circle, in search order: factors of its
#: radius and angular speed, offsets of its centre along x, y, z in m.
CIRCLE_KEYS = ("radius", "speed", "center_x", "center_y", "center_z")
#: Every key, in search order.
KEYS = (*SINUSOID_KEYS, *CIRCLE_KEYS)
#: The keys that are offsets (any sign, in m), not factors (> 0).
OFFSET_KEYS = ("center_x", "center_y", "center_z")
#: Halvings of the segment from a refused candidate to the nominal reference.
REPAIR_STEPS = 10
#: Prefix of a coordinate's name in results (``reference_amplitude``).
PREFIX = "reference_"


def check_bounds(
    bounds: Mapping[str, tuple[float, float]],
) -> dict[str, tuple[float, float]]:
    """Refuse a bad reference box by name; its ranges in search order.

    Args:
        bounds: Ranges by key (:data:`KEYS`), each (low, high), finite, low
            <= high; a factor's (:data:`SINUSOID_KEYS`, radius, speed)
            with 0 < low, an offset's (:data:`OFFSET_KEYS`) in m of any
            sign. Which keys apply depends on the reference
            (:meth:`ReferenceBox.of` checks).

    Returns:
        The ranges as floats, in :data:`KEYS` order.

    Raises:
        ConfigurationError: On an unknown key, an empty box, or a range that
            is not finite, inverted, or (a factor's) not positive.
    """
    if not isinstance(bounds, Mapping) or not bounds:
        raise ConfigurationError(
            f"reference_box: expected some of {KEYS} mapped to (low, high), "
            f"got {bounds!r}"
        )
    for key in bounds:
        if key not in KEYS:
            raise ConfigurationError(
                f"reference_box: unknown key {key!r}; a joint-space sinusoid's "
                f"are {SINUSOID_KEYS}, a task-space circle's {CIRCLE_KEYS}"
            )
    ranges: dict[str, tuple[float, float]] = {}
    for key in KEYS:
        if key not in bounds:
            continue
        offset = key in OFFSET_KEYS
        what = "offsets in m" if offset else "factors"
        try:
            low, high = (float(v) for v in bounds[key])
        except (TypeError, ValueError):
            raise ConfigurationError(
                f"reference_box: {key} must be (low, high) {what}, got {bounds[key]!r}"
            ) from None
        if not (
            math.isfinite(low)
            and math.isfinite(high)
            and low <= high
            and (offset or 0.0 < low)
        ):
            rule = "low <= high" if offset else "0 < low <= high"
            raise ConfigurationError(
                f"reference_box: {key} must be {what} {rule}, finite, "
                f"got ({low:g}, {high:g})"
            )
        ranges[key] = (low, high)
    return ranges


def _kind_keys(reference: Reference) -> tuple[str, tuple[str, ...]] | None:
    """What a box can vary on ``reference``: (its kind, its keys); None if nothing."""
    if isinstance(reference, Sinusoid):
        return "joint-space Sinusoid", SINUSOID_KEYS
    if isinstance(reference, TaskSpaceReference) and isinstance(
        reference.path, CirclePath
    ):
        return "task-space circle", CIRCLE_KEYS
    return None


@dataclass(frozen=True, eq=False)
class ReferenceBox:
    """The nominal reference's parameters, as unit coordinates.

    Build it with :meth:`of`.

    Attributes:
        ranges: Range (low, high) per key, in :data:`KEYS` order: factors,
            or offsets in m (:data:`OFFSET_KEYS`).
        nominal: The designed reference (factor 1, offset 0 everywhere): a
            joint-space :class:`Sinusoid` or a task-space circle.
        problem: The study whose design checks each candidate.
    """

    ranges: dict[str, tuple[float, float]]
    nominal: Sinusoid | TaskSpaceReference
    problem: TrackingProblem
    # each candidate built once: a circle's costs its inverse kinematics
    _built: dict[bytes, Reference | str] = dataclasses.field(
        default_factory=dict, init=False, repr=False
    )

    @classmethod
    def of(
        cls, bounds: Mapping[str, tuple[float, float]], problem: TrackingProblem
    ) -> ReferenceBox:
        """The box of ``bounds`` around ``problem``'s reference.

        Raises:
            ConfigurationError: On bad ``bounds`` (:func:`check_bounds`), a
                key that does not apply to the problem's reference (naming
                the ones that do), a reference that is neither a joint-space
                sinusoid nor a task-space circle (naming what a reference
                box supports), or a nominal point of the box (the factors
                nearest 1, the offsets nearest 0) that the design's
                feasibility check refuses.
        """
        ranges = check_bounds(bounds)
        reference = problem.reference
        kind = _kind_keys(reference)
        if kind is None:
            raise ConfigurationError(
                "reference_box: the problem's reference is a "
                f"{type(reference).__name__}; a reference box varies a "
                f"joint-space Sinusoid's {SINUSOID_KEYS} or a task-space "
                f"circle's {CIRCLE_KEYS} only"
            )
        name, keys = kind
        for key in ranges:
            if key not in keys:
                raise ConfigurationError(
                    f"reference_box: {key!r} does not apply to the problem's "
                    f"reference, a {name}: its keys are {keys}"
                )
        assert isinstance(reference, Sinusoid | TaskSpaceReference)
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
        """The factors (and offsets, in m) at ``unit`` (k,), by name."""
        return {
            PREFIX + key: low + float(u) * (high - low)
            for (key, (low, high)), u in zip(self.ranges.items(), unit, strict=True)
        }

    def reference(self, unit: FloatArray) -> Reference:
        """The reference at ``unit`` (k,): the nominal's shape, changed.

        Raises:
            ConfigurationError: If it cannot be built (a circle the arm
                cannot follow: the reason its inverse kinematics gives).
        """
        built = self._build(unit)
        if isinstance(built, str):
            raise ConfigurationError(f"reference_box: {built}")
        return built

    def _build(self, unit: FloatArray) -> Reference | str:
        """The reference at ``unit``, or why it cannot be built (kept per unit)."""
        key = np.asarray(unit, dtype=float).tobytes()
        if key not in self._built:
            self._built[key] = self._make(self.factors(unit))
        return self._built[key]

    def _make(self, factors: dict[str, float]) -> Reference | str:
        """The reference of ``factors`` by name, or why it cannot be built."""
        r = self.nominal
        if isinstance(r, Sinusoid):
            return Sinusoid(
                r.origin,
                r.amplitude * factors.get(PREFIX + "amplitude", 1.0),
                r.frequency * factors.get(PREFIX + "frequency", 1.0),
                r.phase,
                r.model,
                waveform=r.waveform,
            )
        offset = np.array(
            [factors.get(PREFIX + key, 0.0) for key in OFFSET_KEYS], dtype=float
        )
        radius = factors.get(PREFIX + "radius", 1.0)
        speed = factors.get(PREFIX + "speed", 1.0)
        if radius == 1.0 and speed == 1.0 and not offset.any():
            return r
        path = r.path
        assert isinstance(path, CirclePath)
        task = r.task
        try:
            return TaskSpaceReference(
                r.robot,
                task.frame,
                CirclePath(
                    path.center + offset,
                    path.radius * radius,
                    path.frequency * speed,
                    path.normal,
                    path.phase,
                ),
                pose=task.pose,
                orientation=task.orientation,
                knot_spacing=r.knot_spacing,
                # the runs ask for no later time: a slower circle's period
                # is not solved past them
                horizon=self.problem.duration,
            )
        except ConfigurationError as error:
            return str(error)

    def anchor(self) -> FloatArray:
        """The unit point nearest the nominal reference (factor 1, offset 0), (k,)."""
        return np.array(
            [
                min(1.0, max(0.0, (float(key not in OFFSET_KEYS) - low) / (high - low)))
                if high > low
                else 0.0
                for key, (low, high) in self.ranges.items()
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
        reference = self._build(unit)
        if isinstance(reference, str):
            return reference
        basis = self.problem.design.basis
        candidate = basis.rebuilt(reference, basis.uncertainty)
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
            f"{key} {low:+g} to {high:+g} m"
            if key in OFFSET_KEYS
            else f"{key} x {low:g}-{high:g}"
            for key, (low, high) in self.ranges.items()
        )
