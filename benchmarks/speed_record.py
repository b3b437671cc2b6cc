"""What benchmarks/speed.py keeps of a run: ratios, figures, targets, loads.

A target is a figure with a limit (the speed work's); every other number is
a figure. Each section runs under :func:`measured`, which reads the
machine's 1-minute load before and after it and the CPU that *other* work
took while it ran (:func:`other_work`: the machine's busy CPU time less this
process tree's, over the section's wall time, in cores). A section whose
load was above :data:`LOAD_LIMIT` while other work took more than
:data:`OTHER_WORK_LIMIT` of a core is run once more and its second run's
numbers kept (its load reported either way) rather than failing. The load
alone would also count the section's own work: a campaign on two workers
raises the load above the limit on a quiet machine, and the sections after
it inherit that through the 1-minute average.
"""

from __future__ import annotations

import os
import resource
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
#: Cores other processes may keep busy on average during a section before
#: its figures are not trusted (with the load above LOAD_LIMIT).
OTHER_WORK_LIMIT = 0.5


def busy_cpu_seconds() -> float | None:
    """The machine's non-idle CPU time so far, in s (None off Linux)."""
    try:
        with open("/proc/stat") as stat:
            fields = stat.readline().split()[1:]
    except OSError:
        return None
    ticks = [int(value) for value in fields]
    # user nice system idle iowait irq softirq steal (guest is within user)
    idle = ticks[3] + (ticks[4] if len(ticks) > 4 else 0)
    busy = sum(ticks[:8]) - idle
    return busy / os.sysconf("SC_CLK_TCK")


def own_cpu_seconds() -> float:
    """CPU time of this process and of its children waited for, in s."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def other_work(start: tuple[float | None, float], seconds: float) -> float | None:
    """Cores other processes kept busy on average since ``start``.

    Args:
        start: :func:`busy_cpu_seconds` and :func:`own_cpu_seconds` then.
        seconds: Wall time since then, in s.

    Returns:
        Average cores, >= 0 (a child not yet waited for counts as other
        work until it is); None where /proc/stat cannot be read.
    """
    busy = busy_cpu_seconds()
    if busy is None or start[0] is None or seconds <= 0.0:
        return None
    others = (busy - start[0]) - (own_cpu_seconds() - start[1])
    return max(0.0, others / seconds)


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
    """Run ``section()``; once more if other work loaded the machine meanwhile.

    Run again when the load was above LOAD_LIMIT around it and other
    processes took more than OTHER_WORK_LIMIT of a core during it
    (:func:`other_work`). The second run's ratios, figures and targets
    replace the first's; the load before and after the run kept, the other
    work (``others``, cores) and its wall time in s are in
    ``record.loads[name]`` (the first run's too, when it was run again). A
    ``skipped`` section only records its targets as skipped: no load. A
    ``busy`` section loads the machine itself (a spinning child): its load
    is reported, never a reason to run it again.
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
        cpu = (busy_cpu_seconds(), own_cpu_seconds())
        start = time.perf_counter()
        section()
        seconds = time.perf_counter() - start
        after = os.getloadavg()[0]
        others = other_work(cpu, seconds)
        record.loads[name] = {
            "before": before,
            "after": after,
            "others": others,
            "reruns": attempt,
            "seconds": seconds,
        }
        if first is not None:
            record.loads[name]["first_run"] = first
        disturbed = max(before, after) > LOAD_LIMIT and (
            others is None or others > OTHER_WORK_LIMIT
        )
        if busy or not disturbed or attempt == 1:
            break
        first = {"before": before, "after": after, "others": others, "seconds": seconds}
        print(
            f"  (load {before:.2f} -> {after:.2f}, other work {_cores(others)}: "
            f"section {name!r} once more)"
        )
        del record.targets[mark:]
    record.section = None
    print(
        f"  (load {before:.2f} before, {after:.2f} after; other work "
        f"{_cores(others)}; {seconds:.0f} s)"
    )


def disturbed_sections(record: Record) -> list[str]:
    """The sections whose kept run was above the load with other work."""
    return sorted(
        name
        for name, load in record.loads.items()
        if max(load["before"], load["after"]) > LOAD_LIMIT
        and (load["others"] is None or load["others"] > OTHER_WORK_LIMIT)
    )


def _cores(others: float | None) -> str:
    return "unknown" if others is None else f"{others:.2f} cores"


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
