"""What benchmarks/speed.py keeps of a run: ratios, figures, targets, loads.

A target is a figure with a limit (the speed work's); every other number is
a figure. Each section runs under :func:`measured`, which reads the
machine's 1-minute load before and after it and, above :data:`LOAD_LIMIT`,
runs it once more and keeps the second run's numbers (reporting its load
either way) rather than failing.
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np
import pinocchio as pin

#: Timings a figure without a target is the best of.
REPEATS = 3
#: Timings a target is the median of.
MEDIAN_OF = 5

#: The 1-minute load average above which a section's figures are not trusted:
#: the section is run once more (and its load reported either way).
LOAD_LIMIT = 1.5


class Record:
    """The ratios, figures and targets of one run, printed and kept for JSON."""

    def __init__(self) -> None:
        self.ratios: dict[str, dict[str, float | None]] = {}
        self.figures: dict[str, float] = {}
        self.targets: list[dict] = []
        #: per section: the 1-minute load before and after it, and its reruns
        self.loads: dict[str, dict[str, float]] = {}
        #: the section being measured: each target names it (its load)
        self.section: str | None = None

    def ratio(self, name: str, value: float, aba: float | None) -> float:
        self.ratios[name] = {"value": value, "aba_call_s": aba}
        return value

    def target(
        self, name: str, value: float | None, limit: float, comparison: str
    ) -> str:
        """Record a target; returns its verdict for the printed line."""
        if value is None:
            met = None
            verdict = "skipped"
        else:
            met = value <= limit if comparison == "<=" else value >= limit
            margin = abs(value / limit - 1.0) * 100.0
            side = "under" if value < limit else "over"
            verdict = (
                f"target {comparison} {limit:g}: {'met' if met else 'NOT met'}, "
                f"{margin:.0f}% {side} the limit"
            )
        self.targets.append(
            {
                "name": name,
                "value": value,
                "limit": limit,
                "comparison": comparison,
                "met": met,
                "section": self.section,
            }
        )
        return verdict

    def engine_target(
        self, engine: str, name: str, value: float | None, limit: float, comparison: str
    ) -> str:
        """A target of the native engine; the Python engine's value is a figure.

        The Python engine is the fallback, not held to the speed targets: its
        ratio is kept among the figures (when measured), outside the targets.
        """
        if engine != "python":
            return self.target(name, value, limit, comparison)
        if value is None:
            return "skipped"
        self.figures[name] = value
        return "a figure: the Python engine has no target"


def measured(
    record: Record, name: str, section, skipped: bool = False, busy: bool = False
) -> None:
    """Run ``section()``; once more if the load was above LOAD_LIMIT around it.

    The second run's ratios, figures and targets replace the first's; the
    load before and after the run kept and its wall time in s are in
    ``record.loads[name]`` (the first run's too, when it was run again). A ``skipped`` section only
    records its targets as skipped: no load. A ``busy`` section loads the
    machine itself (a spinning child): its load is reported, never a reason
    to run it again.
    """
    record.section = name
    if skipped:
        section()
        record.section = None
        return
    first = None
    for attempt in range(2):
        mark = len(record.targets)
        before = os.getloadavg()[0]
        start = time.perf_counter()
        section()
        seconds = time.perf_counter() - start
        after = os.getloadavg()[0]
        record.loads[name] = {
            "before": before,
            "after": after,
            "reruns": attempt,
            "seconds": seconds,
        }
        if first is not None:
            record.loads[name]["first_run"] = first
        if busy or max(before, after) <= LOAD_LIMIT or attempt == 1:
            break
        first = {"before": before, "after": after, "seconds": seconds}
        print(
            f"  (load {before:.2f} -> {after:.2f}, above {LOAD_LIMIT:g}: "
            f"section {name!r} once more)"
        )
        del record.targets[mark:]
    record.section = None
    print(f"  (load {before:.2f} before, {after:.2f} after; {seconds:.0f} s)")


def timings(function, repeats: int) -> list[float]:
    """Wall times of ``repeats`` calls of ``function``, in s."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return times


def best_of(function, repeats: int = REPEATS) -> float:
    return min(timings(function, repeats))


def median_of(function, repeats: int = MEDIAN_OF) -> float:
    return statistics.median(timings(function, repeats))


def aba_call_time(model: pin.Model, calls: int = 20000) -> float:
    data = model.createData()
    rng = np.random.default_rng(0)
    q, v, tau = rng.uniform(-1, 1, (3, model.nv))

    def loop():
        for _ in range(calls):
            pin.aba(model, data, q, v, tau)

    return best_of(loop) / calls


def against_aba(model: pin.Model, timed):
    """(result of ``timed()``, bare ABA time measured just before and after).

    The machine's speed drifts by tens of percent over minutes, so each
    ratio gets its own baseline, taken around the timing it divides.
    """
    before = aba_call_time(model)
    result = timed()
    return result, 0.5 * (before + aba_call_time(model))
