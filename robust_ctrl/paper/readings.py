"""The paper's readings side by side, each with the paper's claims as computed verdicts.

The paper leaves open points (docs/paper.md); a *reading* fixes one of them
differently from the benchmark's default and changes nothing else. Each
reading runs the same three laws of Section 6 in one batched simulation:
SMC (eq. 13-25) and both readings of the adaptive law (eq. 42-45). Four of
the paper's claims are then checked on the simulated numbers:

* **C1** the proposed law beats SMC on every link (IAE, eq. 71);
* **C2** it cuts the cumulative error "to approximately 30 %" of SMC's;
* **C3** the IAE values have Table 3's magnitudes;
* **C4** its torque is smoother than SMC's (total variation).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, get_args

import numpy as np

from robust_ctrl._validation import FloatArray, as_positive
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.adaptive_pd_smc import (
    DEFAULT_ADAPTATION,
    Adaptation,
    AdaptivePDSMC,
)
from robust_ctrl.controllers.base import Controller
from robust_ctrl.controllers.registry import registration
from robust_ctrl.controllers.section6 import PAPER_ADAPTATION_RATE, PAPER_DURATION
from robust_ctrl.controllers.smc import SlidingModeController
from robust_ctrl.engine.log import engines_of
from robust_ctrl.engine.options import Engine
from robust_ctrl.errors import ConfigurationError, RunFailed
from robust_ctrl.paper.iae_table import RunResult
from robust_ctrl.paper.scenario import TABLE_3, PaperScenario
from robust_ctrl.progress import progress_bar

#: The laws every reading runs, by their key in a reading's runs: SMC and
#: the adaptive law's two readings of eq. (44).
LAWS = ("smc", *get_args(Adaptation))
#: The registered key whose Section 6 gains each adaptive reading takes.
ADAPTIVE_KEYS: dict[str, str] = {
    "additive": "adaptive_additive",
    "switching_gain": "adaptive_switching",
}
#: :class:`PaperScenario` keywords a reading may not set: they belong to the
#: run (:func:`run_readings`), not to a reading of the paper.
RUN_KEYWORDS = ("duration", "engine")
#: C2's band of the ratio sum(IAE proposed) / sum(IAE SMC). The paper says
#: "to approximately 30 %"; one third either side of 0.3 (0.2-0.4) is a
#: generous "approximately" that still excludes Table 3's own ratios
#: (0.57-0.89 per link, 0.82 of the sums) and a mere tie.
REDUCTION_BAND = (0.2, 0.4)
#: C3's factor: each of our IAE within 3x either way of Table 3's value.
#: Looser than the benchmark's 2x, since the paper leaves the step, the
#: initial state, gravity and SMC's gain open; still tight enough to tell
#: hundredths from tenths.
MAGNITUDE_FACTOR = 3.0
#: The claims, in table order, with what each verdict's number is.
CLAIMS = {
    "C1": "the proposed law beats SMC on every link; number: worst per-link "
    "IAE ratio (better adaptive reading) / SMC, yes if < 1",
    "C2": "cumulative error cut to about 30 % of SMC's; number: sum-IAE ratio "
    f"proposed / SMC, yes if within {REDUCTION_BAND[0]:g}-{REDUCTION_BAND[1]:g}",
    "C3": "Table 3's magnitudes; number: worst factor between our IAE and "
    f"Table 3's (proposed and SMC, every link), yes if <= {MAGNITUDE_FACTOR:g}",
    "C4": "smoother torque than SMC; number: worst per-link ratio of torque "
    "total variation proposed / SMC, yes if < 1",
}


@dataclass(frozen=True)
class Reading:
    """One documented reading of the paper: a named variation of Section 6.

    Attributes:
        name: Short key, e.g. ``"smc_friction_none"``.
        description: What the reading is and where in the paper it comes from.
        scenario: :class:`PaperScenario` keywords it changes (any but
            :data:`RUN_KEYWORDS`).
        smc: :class:`SlidingModeController` options it changes.
        adaptive: :class:`AdaptivePDSMC` parameters it changes, for both
            adaptive readings.
        proposed: The adaptive reading C2-C4 judge as "the proposed law"
            (C1 takes the better of the two per link).

    Raises:
        ConfigurationError: If ``scenario`` sets a run keyword or is not a
            valid scenario, or ``proposed`` is not an adaptation reading.
    """

    name: str
    description: str
    scenario: Mapping[str, Any] = field(default_factory=dict)
    smc: Mapping[str, Any] = field(default_factory=dict)
    adaptive: Mapping[str, Any] = field(default_factory=dict)
    proposed: Adaptation = DEFAULT_ADAPTATION

    def __post_init__(self) -> None:
        run = sorted(set(self.scenario) & set(RUN_KEYWORDS))
        if run:
            raise ConfigurationError(
                f"scenario of reading {self.name!r} sets {run}, which belong to the "
                "run (run_readings), not to a reading"
            )
        try:
            self.paper_scenario()
        except TypeError as error:  # an unknown keyword of PaperScenario
            raise ConfigurationError(
                f"scenario of reading {self.name!r}: {error}"
            ) from error
        if self.proposed not in get_args(Adaptation):
            raise ConfigurationError(
                f"proposed must be one of {get_args(Adaptation)}, got {self.proposed!r}"
            )

    def paper_scenario(
        self, duration: float = PAPER_DURATION, engine: Engine = "auto"
    ) -> PaperScenario:
        """The default scenario with this reading's changes.

        Raises:
            ConfigurationError: If a change is out of its range.
        """
        return PaperScenario(duration=duration, engine=engine, **self.scenario)

    def controllers(self, problem: TrackingProblem) -> dict[str, Controller]:
        """Fresh controllers, by the keys of :data:`LAWS`, with Section 6's gains.

        SMC takes the benchmark's ``smc_sgn`` gains, each adaptive reading its
        registered gains, then this reading's changes.

        Raises:
            ConfigurationError: If a change is not an option of its law.
        """
        smc = registration("smc_sgn")
        try:
            laws: dict[str, Controller] = {
                "smc": SlidingModeController(
                    problem.nominal_model(),
                    **{
                        **problem.design.parameters("smc_sgn"),
                        **smc.options,
                        **self.smc,
                    },
                )
            }
            for adaptation, key in ADAPTIVE_KEYS.items():
                laws[adaptation] = AdaptivePDSMC(
                    problem.nominal.nv,
                    **{
                        **problem.design.parameters(key),
                        **registration(key).options,
                        **self.adaptive,
                    },
                )
        except TypeError as error:  # an unknown keyword of a law
            raise ConfigurationError(
                f"controllers of reading {self.name!r}: {error}"
            ) from error
        return laws


#: The benchmark's default scenario, against which every reading changes one
#: open point.
DEFAULT_READING = Reading(
    "default",
    "the benchmark's default: additive adaptation d rho_hat/dt = +L S (eq. 42 "
    "with the sign Theorem 2 needs), SMC with sgn and nominal friction in "
    "u_eq (eq. 23), start on the reference, true arm +15 %, L = 100, Coulomb "
    "sign held per physics step",
)
ALL_READINGS: tuple[Reading, ...] = (
    DEFAULT_READING,
    Reading(
        "switching_gain",
        "(a) the proposed law read as an adaptive switching gain, tau = kp e + "
        "kd de + rho_hat sat(S, phi), d rho_hat/dt = L |S| (proof line 54, phi "
        "listed for the method); same runs as the default, C2-C4 judge this law",
        proposed="switching_gain",
    ),
    Reading(
        "smc_friction_none",
        "(b) SMC's u_eq without the nominal friction F_o(dq), a common "
        "simplification of eq. (23)",
        smc={"friction_compensation": "none"},
    ),
    Reading(
        "smc_sat",
        "(c) SMC with sat(S, phi = 0.02) (eq. 27) instead of sgn (eq. 25)",
        smc={"switching": "sat"},
    ),
    Reading(
        "at_rest_on_reference",
        "(d) start at rest on q_d(0): the velocity error of dq_d(0) is tracked",
        scenario={"initial_state": "at_rest_on_reference"},
    ),
    Reading(
        "at_rest_at_zero",
        "(d) start at rest at q = 0: the whole reaching phase is in the IAE",
        scenario={"initial_state": "at_rest_at_zero"},
    ),
    Reading(
        "sign_minus",
        "(e) the true arm 15 % lighter and less frictional than nominal",
        scenario={"uncertainty_sign": -1},
    ),
    Reading(
        "rate_x100",
        "(f) adaptation rate L x 100 (L = 1e4 instead of Section 6's 100) in "
        "both adaptive readings",
        adaptive={"adaptation_rate": 100.0 * PAPER_ADAPTATION_RATE},
    ),
    Reading(
        "coulomb_per_stage",
        "(g) the plant's Coulomb sign taken at every RK4 stage instead of held "
        "per physics step",
        scenario={"coulomb_sign": "per_stage"},
    ),
)


@dataclass(frozen=True)
class Verdict:
    """One claim checked on one reading.

    Attributes:
        holds: Whether the claim holds; None when it could not be checked.
        value: The number the verdict is read from (see :data:`CLAIMS`);
            NaN when not checked.
        note: Why it was not checked, or what it was checked without
            (a run that ended early), or "".
    """

    holds: bool | None
    value: float
    note: str = ""

    def cell(self) -> str:
        """``"yes (0.82)"``, ``"no (12; why)"`` or ``"n/a (why)"``."""
        if self.holds is None:
            return f"n/a ({self.note})"
        note = f"; {self.note}" if self.note else ""
        return f"{'yes' if self.holds else 'no'} ({self.value:.2g}{note})"


def _unchecked(note: str) -> Verdict:
    return Verdict(None, math.nan, note)


def beats_smc(adaptive: Sequence[FloatArray], smc: FloatArray) -> Verdict:
    """C1 from per-link IAE, each (nv,): on every link one of ``adaptive`` < SMC."""
    ratio = np.min(np.stack(adaptive), axis=0) / smc
    worst = float(np.max(ratio))
    return Verdict(worst < 1.0, worst)


def reduction(proposed: FloatArray, smc: FloatArray) -> Verdict:
    """C2 from per-link IAE, (nv,): sum ratio within :data:`REDUCTION_BAND`."""
    ratio = float(np.sum(proposed) / np.sum(smc))
    low, high = REDUCTION_BAND
    return Verdict(low <= ratio <= high, ratio)


def magnitude(proposed: FloatArray, smc: FloatArray) -> Verdict:
    """C3 from per-link IAE, (4,): each within :data:`MAGNITUDE_FACTOR` of Table 3."""
    ours = np.concatenate([proposed, smc])
    paper = np.concatenate([TABLE_3["proposed"], TABLE_3["smc"]])
    worst = float(np.max(np.maximum(ours / paper, paper / ours)))
    return Verdict(worst <= MAGNITUDE_FACTOR, worst)


def smoother(proposed: FloatArray, smc: FloatArray) -> Verdict:
    """C4 from per-link torque total variation, (nv,): proposed < SMC on each."""
    worst = float(np.max(proposed / smc))
    return Verdict(worst < 1.0, worst)


def paper_verdicts() -> dict[str, Verdict]:
    """The claims checked on Table 3 itself (C4 needs torques it does not give)."""
    proposed, smc = np.array(TABLE_3["proposed"]), np.array(TABLE_3["smc"])
    return {
        "C1": beats_smc([proposed], smc),
        "C2": reduction(proposed, smc),
        "C3": magnitude(proposed, smc),
        "C4": _unchecked("no torques in Table 3"),
    }


@dataclass(frozen=True)
class ReadingOutcome:
    """One reading's runs and verdicts.

    Attributes:
        reading: The reading.
        runs: Per key of :data:`LAWS`, the outcome (metrics, or why it ended).
        verdicts: Per claim of :data:`CLAIMS`, the verdict.
        wall_time: Wall-clock time of the reading's batched run, in s.
        engine: Physics engine that ran, ``"native"`` or ``"python"``.
    """

    reading: Reading
    runs: dict[str, RunResult]
    verdicts: dict[str, Verdict]
    wall_time: float
    engine: str

    def iae(self, law: str) -> FloatArray | None:
        """IAE per link of ``law`` (a key of :data:`LAWS`), None if it failed."""
        metrics = self.runs[law].metrics
        return None if metrics is None else metrics.iae

    def links_won(self, law: str) -> list[int]:
        """Links (1-based) on which adaptive ``law`` has a lower IAE than SMC."""
        ours, smc = self.iae(law), self.iae("smc")
        if ours is None or smc is None:
            return []
        return [int(j) + 1 for j in np.flatnonzero(ours < smc)]


@dataclass(frozen=True)
class ReadingsResult:
    """Every reading's outcome, and the claims checked on Table 3 itself.

    Attributes:
        duration: Simulated time of every run, in s.
        engine: Physics engine that ran, ``"native"`` or ``"python"``
            (both, ``"native/python"``, if the readings' plants differed).
        outcomes: One per reading, in the order asked.
        paper: :func:`paper_verdicts`.
        wall_time: Wall-clock time of all readings, problems built, in s.
    """

    duration: float
    engine: str
    outcomes: tuple[ReadingOutcome, ...]
    paper: dict[str, Verdict]
    wall_time: float

    def outcome(self, name: str) -> ReadingOutcome:
        """The outcome of the reading ``name``.

        Raises:
            ConfigurationError: If no reading of that name ran.
        """
        for outcome in self.outcomes:
            if outcome.reading.name == name:
                return outcome
        raise ConfigurationError(
            f"no reading {name!r} in the result; it has "
            f"{[o.reading.name for o in self.outcomes]}"
        )


def verdicts(runs: Mapping[str, RunResult], proposed: str) -> dict[str, Verdict]:
    """The claims checked on one reading's runs (keys of :data:`LAWS`).

    Args:
        runs: Per law, its outcome.
        proposed: The adaptive law C2-C4 judge.

    Returns:
        Per claim, its verdict; ``n/a`` where a run it needs ended early.
    """
    metrics = {law: r.metrics for law, r in runs.items() if r.metrics is not None}
    failed = [law for law in LAWS if law not in metrics]
    adaptive = [metrics[a].iae for a in get_args(Adaptation) if a in metrics]
    smc = metrics.get("smc")
    if smc is None or not adaptive:
        c1 = _unchecked(f"{', '.join(failed)} failed")
    else:
        c1 = beats_smc(adaptive, smc.iae)
        without = [a for a in get_args(Adaptation) if a in failed]
        if without:
            c1 = dataclasses.replace(c1, note=f"without {', '.join(without)}")
    mine = metrics.get(proposed)
    if smc is None or mine is None:
        note = f"{', '.join(law for law in ('smc', proposed) if law in failed)} failed"
        return {"C1": c1, **{c: _unchecked(note) for c in ("C2", "C3", "C4")}}
    return {
        "C1": c1,
        "C2": reduction(mine.iae, smc.iae),
        "C3": magnitude(mine.iae, smc.iae),
        "C4": smoother(mine.tv, smc.tv),
    }


def run_reading(
    reading: Reading, duration: float = PAPER_DURATION, engine: Engine = "auto"
) -> ReadingOutcome:
    """Simulate one reading's laws in one batched run and check the claims."""
    problem = reading.paper_scenario(duration, engine).problem()
    laws = reading.controllers(problem)
    start = time.perf_counter()
    logs = problem.run_many(list(laws.values()))
    wall = time.perf_counter() - start
    runs = {law: RunResult.of(log) for law, log in zip(laws, logs, strict=True)}
    records = [o.log if isinstance(o, RunFailed) else o for o in logs]
    return ReadingOutcome(
        reading, runs, verdicts(runs, reading.proposed), wall, engines_of(records)
    )


def run_readings(
    readings: Sequence[Reading] = ALL_READINGS,
    duration: float = PAPER_DURATION,
    engine: Engine = "auto",
    progress: bool = False,
) -> ReadingsResult:
    """Run every reading (three laws each, one batched run per reading).

    Args:
        readings: The readings, e.g. :data:`ALL_READINGS`; names unique.
        duration: Simulated time of each run, in s; > 0 (the paper's 6 s).
        engine: Physics engine, ``"auto"``, ``"native"`` or ``"python"``.
        progress: Show a tqdm bar on stderr, advancing per reading.

    Returns:
        The outcomes, in the order of ``readings``.

    Raises:
        ConfigurationError: If ``readings`` is empty or repeats a name, or
            ``duration`` is not a finite number > 0.
    """
    names = [r.name for r in readings]
    if not names or len(set(names)) != len(names):
        raise ConfigurationError(
            f"readings must be a non-empty sequence of distinct readings, got {names}"
        )
    duration = as_positive("duration", duration)
    start = time.perf_counter()
    outcomes = []
    with progress_bar(len(readings), "reading", "readings", progress) as advance:
        for reading in readings:
            outcomes.append(run_reading(reading, duration, engine))
            advance(1)
    wall = time.perf_counter() - start
    engines = sorted({o.engine for o in outcomes})
    return ReadingsResult(
        float(duration), "/".join(engines), tuple(outcomes), paper_verdicts(), wall
    )


def _table(rows: Sequence[Sequence[str]]) -> list[str]:
    """Rows of cells as left-aligned columns, each as wide as its widest cell."""
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    return [
        "  ".join(f"{c:<{w}}" for c, w in zip(row, widths, strict=True)).rstrip()
        for row in rows
    ]


def format_readings(result: ReadingsResult) -> str:
    """The verdict table (rows readings, columns claims) and the links won."""
    claims = list(CLAIMS)
    verdict_rows = [
        ["reading", "proposed (C2-4)", *claims],
        ["paper (Table 3)", "-", *(result.paper[c].cell() for c in claims)],
    ]
    verdict_rows += [
        [o.reading.name, o.reading.proposed, *(o.verdicts[c].cell() for c in claims)]
        for o in result.outcomes
    ]
    won_rows = [["reading", *get_args(Adaptation)]]
    won_rows += [
        [
            o.reading.name,
            *(
                ", ".join(map(str, o.links_won(a))) or "none"
                for a in get_args(Adaptation)
            ),
        ]
        for o in result.outcomes
    ]
    lines = [
        f"Readings of the paper: {result.duration:g} s each, {result.engine} "
        f"engine, {len(result.outcomes)} readings x {len(LAWS)} laws in "
        f"{result.wall_time:.1f} s wall",
        "",
        *_table(verdict_rows),
        "",
        *(f"{c}: {text}" for c, text in CLAIMS.items()),
        "",
        "Link numbers (1-4) on which each adaptive reading has a lower IAE than SMC",
        *_table(won_rows),
    ]
    failed = [
        f"  {o.reading.name} / {law}: {r.diverged}"
        for o in result.outcomes
        for law, r in o.runs.items()
        if r.metrics is None
    ]
    if failed:
        lines += ["", "Runs that ended early:", *failed]
    return "\n".join(lines)


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _verdict_json(v: Verdict) -> dict[str, Any]:
    return {"holds": v.holds, "value": _plain(v.value), "note": v.note}


def readings_to_json(result: ReadingsResult) -> dict[str, Any]:
    """The readings as plain data: conditions, IAE and TV per law, verdicts."""
    readings = []
    for o in result.outcomes:
        r = o.reading
        readings.append(
            {
                "name": r.name,
                "description": r.description,
                "changes": {
                    "scenario": {k: _plain(v) for k, v in r.scenario.items()},
                    "smc": {k: _plain(v) for k, v in r.smc.items()},
                    "adaptive": {k: _plain(v) for k, v in r.adaptive.items()},
                },
                "proposed": r.proposed,
                "runs": {
                    law: {
                        "diverged": run.diverged,
                        "iae": None if run.metrics is None else _plain(run.metrics.iae),
                        "tv": None if run.metrics is None else _plain(run.metrics.tv),
                    }
                    for law, run in o.runs.items()
                },
                "links_won": {a: o.links_won(a) for a in get_args(Adaptation)},
                "verdicts": {c: _verdict_json(v) for c, v in o.verdicts.items()},
                "wall_time_s": o.wall_time,
            }
        )
    return {
        "duration_s": result.duration,
        "engine": result.engine,
        "wall_time_s": result.wall_time,
        "claims": dict(CLAIMS),
        "bands": {"C2": list(REDUCTION_BAND), "C3": MAGNITUDE_FACTOR},
        "paper": {
            "table_3_iae": {k: list(v) for k, v in TABLE_3.items()},
            "verdicts": {c: _verdict_json(v) for c, v in result.paper.items()},
        },
        "readings": readings,
    }
