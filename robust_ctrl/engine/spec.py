"""What a run must achieve, and the verdict on a run against it.

A :class:`TrackingSpec` states what "it worked" means: the largest error
allowed once settled, the largest fraction of time a joint may sit at its
effort limit, and whether the joint limits must hold. :meth:`TrackingSpec.verdict`
judges a run's :class:`~robust_ctrl.engine.metrics.TrackingMetrics` (or the failure
that ended it) and names the joint and the clause that broke. The same
judgement as one number, :meth:`TrackingSpec.violation` (<= 1 passes), is
what the worst-case search (:mod:`robust_ctrl.robustness`) maximises.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, check_type, floats
from robust_ctrl.engine.metrics import DEFAULT_SETTLE_FRACTION, TrackingMetrics
from robust_ctrl.errors import ConfigurationError, RunFailed

#: Default largest error once settled, as a fraction of each joint's motion
#: (peak to peak) along the reference: 5 % of the move.
DEFAULT_ERROR_FRACTION = 0.05
#: Default largest error on a joint the reference does not move, rad (m).
DEFAULT_ERROR_FLOOR = 1e-3
#: Default largest fraction of the run's time at an effort limit.
DEFAULT_MAX_SATURATION = 0.05
#: Relative slack on "the run's settle time is the spec's".
_SAME_TIME = 1e-9
#: Smallest threshold a clause takes: the smallest normal float
#: (2.2e-308). Below it (a subnormal, e.g. 1e-310) a measured value divided
#: by the threshold overflows, and a finished run would read as diverged.
SMALLEST_THRESHOLD = float(np.finfo(float).tiny)


def _per_joint(name: str, value: object, nv: int, upper: float) -> FloatArray:
    array = np.asarray(value, dtype=float)
    if array.shape == ():
        array = np.full(nv, float(array))
    if array.shape != (nv,):
        raise ConfigurationError(
            f"spec.{name} must be a scalar or shape ({nv},) (one per joint), got "
            f"shape {array.shape}"
        )
    shown = array.tolist() if array.size > 1 else float(array.flat[0])
    if not np.all(np.isfinite(array)):
        raise ConfigurationError(f"spec.{name} must be finite, got {shown}")
    if np.any(~(array > 0.0)) or np.any(array > upper):
        raise ConfigurationError(
            f"spec.{name} must be > 0"
            + (f" and <= {upper:g}" if math.isfinite(upper) else "")
            + f", got {shown}"
        )
    if np.any(array < SMALLEST_THRESHOLD):
        raise ConfigurationError(
            f"spec.{name} must be at least {SMALLEST_THRESHOLD:.4g} (the "
            f"smallest normal float: a run's value divided by a smaller one "
            f"overflows and cannot be compared), got {shown}"
        )
    return array


@dataclass(frozen=True)
class Verdict:
    """A run judged against a :class:`TrackingSpec`.

    Attributes:
        passed: Every clause holds.
        value: The spec violation: the largest clause ratio (<= 1 passes;
            inf for a run that diverged or failed).
        reasons: One sentence per broken clause, naming the joint and the
            amount; empty when it passed.
    """

    passed: bool
    value: float
    reasons: tuple[str, ...] = ()

    def __str__(self) -> str:
        """``pass`` or ``FAIL: reason; reason``."""
        return "pass" if self.passed else "FAIL: " + "; ".join(self.reasons)


@dataclass(frozen=True, eq=False)
class TrackingSpec:
    """What a run must achieve (per joint or one value for all).

    Attributes:
        max_error: Largest |e| at t >= ``settle_time``, rad (m for a
            prismatic joint), scalar or (nv,); finite and at least
            :data:`SMALLEST_THRESHOLD` (not subnormal); None: no such
            clause.
        settle_time: From when the error clause applies, in s; half the
            duration when None.
        max_saturation: Largest fraction of the run's time a joint's torque
            may sit at its effort limit, in (0, 1] and at least
            :data:`SMALLEST_THRESHOLD`, scalar or (nv,); None: no such
            clause.
        limits: Position and velocity limits must hold (any excursion
            fails).

    Raises:
        ConfigurationError: On a value out of range, non-finite or
            subnormal, naming the field (checked against a robot's joints
            when used).
    """

    max_error: float | Sequence[float] | FloatArray | None = None
    settle_time: float | None = None
    max_saturation: float | Sequence[float] | FloatArray | None = None
    limits: bool = True

    def __post_init__(self) -> None:
        if self.settle_time is not None:
            settle = floats("spec.settle_time", self.settle_time, "a number of s")
            if settle.shape != () or not (np.isfinite(settle) and settle >= 0.0):
                raise ConfigurationError(
                    "spec.settle_time must be one finite number >= 0 s, got "
                    f"{self.settle_time!r}"
                )
            object.__setattr__(self, "settle_time", float(settle))
        if not isinstance(self.limits, bool):
            raise ConfigurationError(
                f"spec.limits must be True or False, got {self.limits!r}"
            )
        for name, upper in (("max_error", math.inf), ("max_saturation", 1.0)):
            value = getattr(self, name)
            if value is None:
                continue
            array = floats(f"spec.{name}", value, "a number or one per joint")
            if array.ndim > 1 or array.size == 0:
                raise ConfigurationError(
                    f"spec.{name} must be a number or a list of one per joint, "
                    f"got {value!r}"
                )
            _per_joint(name, array, array.size, upper)
            # frozen means frozen: keep a number, or a tuple per joint
            kept = float(array) if array.ndim == 0 else tuple(array.tolist())
            object.__setattr__(self, name, kept)

    def clause_ratios(
        self, metrics: TrackingMetrics
    ) -> dict[str, tuple[FloatArray, FloatArray, FloatArray]]:
        """Per clause: (ratio, measured, allowed), each (nv,); ratio > 1 fails.

        The limit clause's ratio is 1 + the excess (rad, m, rad / s or m / s)
        where a limit is exceeded, else 0: any excursion fails, a larger
        one scores worse.

        Raises:
            ConfigurationError: If ``metrics`` were measured from another
                settle time than this spec's (run with
                ``settle_time=spec.settle_time``).
        """
        nv = metrics.iae.shape[0]
        out: dict[str, tuple[FloatArray, FloatArray, FloatArray]] = {}
        if self.max_error is not None:
            if self.settle_time is not None and abs(
                metrics.settle_time - self.settle_time
            ) > _SAME_TIME * max(1.0, self.settle_time):
                raise ConfigurationError(
                    f"the run's settled error was measured from t = "
                    f"{metrics.settle_time:g} s, the spec's settle_time is "
                    f"{self.settle_time:g} s: run with settle_time="
                    f"{self.settle_time:g}"
                )
            allowed = _per_joint("max_error", self.max_error, nv, math.inf)
            measured = metrics.settled_max_error
            # NaN: the run stopped before it settled
            ratio = np.where(np.isnan(measured), np.inf, measured / allowed)
            out["max_error"] = (ratio, measured, allowed)
        if self.max_saturation is not None:
            allowed = _per_joint("max_saturation", self.max_saturation, nv, 1.0)
            out["max_saturation"] = (
                metrics.saturation / allowed,
                metrics.saturation,
                allowed,
            )
        if self.limits:
            for clause, excess in (
                ("position_limit", metrics.position_excess),
                ("velocity_limit", metrics.velocity_excess),
            ):
                ratio = np.where(excess > 0.0, 1.0 + excess, 0.0)
                out[clause] = (ratio, excess, np.zeros(nv))
        return out

    def violation(self, outcome: TrackingMetrics | RunFailed | None) -> float:
        """The largest clause ratio of a run (<= 1 passes; inf if it failed).

        Args:
            outcome: The run's metrics, or the failure that ended it (or
                None: a run with no metrics).
        """
        return self.verdict(outcome).value

    def verdict(
        self,
        outcome: TrackingMetrics | RunFailed | None,
        dof_names: Sequence[str] | None = None,
    ) -> Verdict:
        """Judge a run; the reasons name the joint, the clause and the amount.

        Args:
            outcome: The run's metrics, or the failure that ended it.
            dof_names: Joint names for the reasons (indices when None).
        """
        if isinstance(outcome, RunFailed):
            return Verdict(False, math.inf, (f"the run failed: {outcome}",))
        if outcome is None:
            return Verdict(False, math.inf, ("the run recorded no metrics",))
        ratios = self.clause_ratios(outcome)
        nv = outcome.iae.shape[0]
        names = (
            list(dof_names) if dof_names is not None else [str(j) for j in range(nv)]
        )
        reasons = []
        worst = 0.0
        for clause, (ratio, measured, allowed) in ratios.items():
            worst = max(worst, float(np.max(ratio)) if ratio.size else 0.0)
            for j in map(int, np.flatnonzero(ratio > 1.0)):
                reasons.append(
                    self._reason(clause, names[j], j, measured, allowed, outcome)
                )
        return Verdict(not reasons, worst, tuple(reasons))

    @staticmethod
    def _reason(
        clause: str,
        name: str,
        j: int,
        measured: FloatArray,
        allowed: FloatArray,
        metrics: TrackingMetrics,
    ) -> str:
        if clause == "max_error":
            if np.isnan(measured[j]):
                return f"{name}: the run stopped before t = {metrics.settle_time:g} s"
            return (
                f"{name}: max |e| after {metrics.settle_time:g} s is "
                f"{measured[j]:.4g} > max_error {allowed[j]:.4g}"
            )
        if clause == "max_saturation":
            return (
                f"{name}: at its effort limit {100 * measured[j]:.3g} % of the time "
                f"> max_saturation {100 * allowed[j]:.3g} %"
            )
        when = (
            metrics.position_excess_time
            if clause == "position_limit"
            else metrics.velocity_excess_time
        )
        kind = "position" if clause == "position_limit" else "velocity"
        return (
            f"{name}: {kind} limit exceeded by {measured[j]:.3g} at t = {when[j]:.4g} s"
        )

    def describe(self) -> str:
        """One line stating every clause, for reports."""
        parts = []
        if self.max_error is not None:
            parts.append(f"max |e| <= {_show(self.max_error)} after {self._settle()}")
        if self.max_saturation is not None:
            parts.append(
                "at the effort limit <= "
                f"{_show(np.asarray(self.max_saturation) * 100)} % of the time"
            )
        if self.limits:
            parts.append("position and velocity limits hold")
        return "; ".join(parts) if parts else "no clause"

    def _settle(self) -> str:
        if self.settle_time is None:
            return f"{DEFAULT_SETTLE_FRACTION:g} x the duration"
        return f"{self.settle_time:g} s"

    @classmethod
    def parse(cls, text: str) -> TrackingSpec:
        """A spec from ``key=value,...`` (the command line's ``--spec``).

        Keys: ``max_error``, ``settle_time``, ``max_saturation``, ``limits``
        (``true``/``false``). A value is a number or a bracketed list of
        numbers separated by spaces or semicolons, one per joint
        (``max_error=[0.01 0.01 0.002]``).

        Raises:
            ConfigurationError: Naming the bad key or value.
        """
        check_type("text", text, str, "str: key=value,...")
        known = [f.name for f in fields(cls)]
        values: dict[str, object] = {}
        for key, raw in key_values(text, "--spec", known).items():
            values[key] = _value(key, raw)
        return cls(**values)  # type: ignore[arg-type]


def key_values(text: str, option: str, known: Sequence[str]) -> dict[str, str]:
    """The clauses of ``key=value,...`` (an option's text), values unparsed.

    Commas separate clauses, except inside brackets (``a=[1 2],b=3``).

    Args:
        text: What the option was given.
        option: The option, for the messages (e.g. ``"--spec"``).
        known: The keys it takes.

    Returns:
        Key -> its raw value, stripped.

    Raises:
        ConfigurationError: On an empty text, a clause that is not
            key=value, an unknown key or one given twice (the message names
            ``option``).
    """
    if not text.strip(" ,"):
        # an empty option is a slip (an unset shell variable), not "defaults"
        raise ConfigurationError(
            f"{option}: empty; give key=value,... (keys: {', '.join(sorted(known))})"
        )
    values: dict[str, str] = {}
    for item in re.split(r",(?![^\[]*\])", text.strip()):
        if not item.strip():
            continue
        key, sep, raw = item.partition("=")
        key, raw = key.strip(), raw.strip()
        if not sep or not raw:
            raise ConfigurationError(
                f"{option}: {item.strip()!r} is not key=value (keys: "
                f"{', '.join(sorted(known))})"
            )
        if key not in known:
            raise ConfigurationError(
                f"{option}: unknown key {key!r}; the keys are "
                + ", ".join(sorted(known))
            )
        if key in values:
            raise ConfigurationError(f"{option}: {key!r} given twice")
        values[key] = raw
    return values


def numbers(option: str, key: str, raw: str) -> float | list[float]:
    """A clause's value: a number, or a bracketed list of them.

    Items of a list are separated by spaces or semicolons (``[0.1 0.2]``).

    Raises:
        ConfigurationError: If ``raw`` is neither (names ``option`` and
            ``key``).
    """
    try:
        if raw.startswith("["):
            if not raw.endswith("]"):
                raise ValueError
            items = [x for x in re.split(r"[\s;]+", raw[1:-1].strip()) if x]
            if not items:
                raise ValueError
            return [float(x) for x in items]
        return float(raw)
    except ValueError:
        raise ConfigurationError(
            f"{option}: {key} must be a number or a bracketed list of numbers "
            f"separated by spaces or ';', got {raw!r}"
        ) from None


def _value(key: str, raw: str) -> object:
    if key == "limits":
        if raw.lower() not in ("true", "false"):
            raise ConfigurationError(
                f"--spec: limits must be true or false, got {raw!r}"
            )
        return raw.lower() == "true"
    return numbers("--spec", key, raw)


def _show(value: ArrayLike) -> str:
    array = np.atleast_1d(np.asarray(value, dtype=float))
    if array.size == 1:
        return f"{array[0]:.3g}"
    return "[" + " ".join(f"{v:.3g}" for v in array) + "]"


def default_spec(motion: FloatArray) -> TrackingSpec:
    """The spec ``for_robot`` problems carry when none is given.

    Settle time half the duration (of whatever run it judges: a problem
    made shorter or longer keeps it at half); max |e| per joint 5 % of its motion
    (peak to peak) along the reference, at least 1e-3 rad (m); at the
    effort limit at most 5 % of the time; limits must hold.

    Args:
        motion: Peak-to-peak motion of each joint along the reference,
            shape (nv,), in rad (m) (``DesignBasis.motion``).
    """
    return TrackingSpec(
        max_error=np.maximum(DEFAULT_ERROR_FRACTION * motion, DEFAULT_ERROR_FLOOR),
        settle_time=None,
        max_saturation=DEFAULT_MAX_SATURATION,
        limits=True,
    )
