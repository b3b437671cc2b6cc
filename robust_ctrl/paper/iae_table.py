"""The IAE benchmark: Table 3 of the paper beside our numbers."""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from dataclasses import field as dataclass_field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from robust_ctrl._validation import FloatArray
from robust_ctrl.analysis.bounds import mismatch_along_reference, rho_along_reference
from robust_ctrl.analysis.zoh import check_times, zoh_limit
from robust_ctrl.closed_loop.batch import Outcome
from robust_ctrl.closed_loop.inputs import instants_of
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.base import TrackingState
from robust_ctrl.controllers.registry import controller_names, label, registration
from robust_ctrl.engine.log import RunSummary, SimulationLog, engines_of
from robust_ctrl.engine.metrics import TrackingMetrics
from robust_ctrl.errors import ConfigurationError, RunFailed
from robust_ctrl.outputs import atomic_write
from robust_ctrl.paper.scenario import TABLE_3, PaperScenario
from robust_ctrl.progress import progress_bar

#: Rows of a log replayed through bare ``pin.aba`` to time it.
_ABA_TIMING_ROWS = 4000
#: Window at the end of a run over which the chattering amplitude is read, in s.
CHATTER_WINDOW = 1.0
#: Logged controller states at which a stateful law's ZOH limit is evaluated.
STATE_SAMPLES = 25
#: Controller groups a benchmark with a progress bar runs one after another:
#: the simulator reports no progress within a batch, so the bar advances
#: per group (each group still batched).
PROGRESS_GROUPS = 4
#: What the simulator's ZOH check says in the warnings the layer section folds.
_ZOH_WARNING = "zero-order-hold stability limit"


def _aba_time(log: SimulationLog | None, problem: TrackingProblem) -> float:
    """Seconds per bare pin.aba call on the true model, at states of ``log``.

    Without a log (``record="metrics"``), at states of the reference with
    zero torque: ABA's cost does not depend on the state.
    """
    model = problem.true.model
    data = model.createData()
    if log is None:
        times = np.linspace(0.0, problem.duration, _ABA_TIMING_ROWS)
        q, dq, _ = problem.reference.sample_many(times)
        tau = np.zeros_like(dq)
    else:
        rows = np.linspace(0, log.t.shape[0] - 1, _ABA_TIMING_ROWS).astype(int)
        q, dq, tau = log.q[rows], log.dq[rows], log.tau[rows]
    start = time.perf_counter()
    for i in range(q.shape[0]):
        pin.aba(model, data, q[i], dq[i], tau[i])
    return (time.perf_counter() - start) / q.shape[0]


@dataclass(frozen=True)
class RunResult:
    """One controller's outcome in the benchmark.

    Attributes:
        metrics: Metrics per joint, None if the run diverged.
        diverged: The divergence message, or "".
        log: The run (partial if it diverged), when kept.
    """

    metrics: TrackingMetrics | None
    diverged: str
    log: SimulationLog | None = None

    @classmethod
    def of(cls, outcome: Outcome, keep_log: bool = False) -> RunResult:
        """The result of one simulated outcome (log, summary or failure).

        Args:
            outcome: What :func:`robust_ctrl.closed_loop.simulation.simulate_many` gave.
            keep_log: Keep the log (partial for a failure), if there is one.
        """
        record = outcome.log if isinstance(outcome, RunFailed) else outcome
        kept = record if keep_log and isinstance(record, SimulationLog) else None
        if isinstance(outcome, RunFailed):
            return cls(None, str(outcome), kept)
        if outcome.metrics is None:  # a summary of fewer than two instants
            return cls(None, "too short to have metrics", None)
        return cls(outcome.metrics, "", kept)


@dataclass(frozen=True)
class LayerLimit:
    """Zero-order-hold limit of one law under the benchmark's gains.

    The limit is :func:`robust_ctrl.analysis.zoh.zoh_limit` along the reference
    at the simulator's own check times; the chattering is read on the joint
    of the fastest mode.

    Attributes:
        limit: Largest stable control period, in s.
        joint: Name of the joint with the largest velocity in the fastest mode.
        term: ``"layer"`` or ``"linear"``: the term that sets the limit.
        has_layer: Whether the law has a switching layer (gain > 0 inside it).
        stateful: Whether the law has a state (an adaptive estimate, an
            integral). Its limit is then the smallest over
            :data:`STATE_SAMPLES` states of its run (an adaptive layer gain
            rho_hat / phi grows as it adapts), or at its initial state when
            the run kept no log.
        initial_limit: The limit at the law's initial state, in s: what the
            simulator checks before a run (its ControlPeriodWarning).
        state_time: Time of the logged state that set the limit, in s; None
            when the initial state did (or there is no state).
        tv: Total variation of that joint's torque over the run, in N m.
        peak_to_peak: Its max - min torque over the last
            :data:`CHATTER_WINDOW` s of the run (all of it when shorter), N m.
    """

    limit: float
    joint: str
    term: str
    has_layer: bool
    stateful: bool
    initial_limit: float
    state_time: float | None
    tv: float
    peak_to_peak: float


@dataclass(frozen=True)
class Timing:
    """Wall time of the benchmark against its bare ABA calls.

    Attributes:
        wall_time: Wall-clock time of all runs, in s.
        runs: Number of runs.
        steps: Physics steps per run.
        aba_calls_per_step: 4 for RK4, 1 for semi-implicit Euler.
        aba_call: Time of one bare ``pin.aba`` call from Python, in s.
        batched: Whether the runs advanced together (``simulate_many``).
        engine: The physics engine that ran, ``"native"`` or ``"python"``.
        groups: Batches run one after another (more than 1 with a progress
            bar, see :data:`PROGRESS_GROUPS`).
    """

    wall_time: float
    runs: int
    steps: int
    aba_calls_per_step: int
    aba_call: float
    batched: bool
    engine: str
    groups: int = 1

    @property
    def us_per_run_step(self) -> float:
        """Wall time per physics step of one run, in µs."""
        return 1e6 * self.wall_time / (self.runs * self.steps)

    @property
    def aba_ratio(self) -> float:
        """Wall time over the time of the bare ABA calls it needed."""
        return self.wall_time / (
            self.runs * self.steps * self.aba_calls_per_step * self.aba_call
        )


@dataclass(frozen=True)
class BenchmarkResult:
    """Every run of the benchmark, its conditions, bounds and timing.

    Attributes:
        scenario: The stated conditions.
        runs: Controller key -> outcome.
        timing: Wall time against the bare ABA calls.
        bounds: :func:`uncertainty_bounds` of the scenario, N m per joint.
        layer_limits: Controller key -> its :class:`LayerLimit`.
        warnings: ``(category, message)`` of every warning the runs raised,
            once each, in order; recorded here rather than re-emitted.
    """

    scenario: PaperScenario
    runs: dict[str, RunResult]
    timing: Timing
    bounds: dict[str, list[float]]
    layer_limits: dict[str, LayerLimit] = dataclass_field(default_factory=dict)
    warnings: list[tuple[str, str]] = dataclass_field(default_factory=list)


def run_benchmark(
    scenario: PaperScenario,
    names: tuple[str, ...] | None = None,
    keep_logs: bool = False,
    batched: bool = True,
    progress: bool = False,
) -> BenchmarkResult:
    """Run the named controllers on the scenario's plant.

    Args:
        scenario: Stated conditions.
        names: Controller keys; every key registered when the call is made
            when None.
        keep_logs: Keep each run's log in its result (about 24 MB per 6 s run).
        batched: Advance all runs together through one batched physics
            step; the numbers are the same either way.
        progress: Show a tqdm bar on stderr, advancing per controller group
            (batched runs go in :data:`PROGRESS_GROUPS` groups; the numbers
            are the same).

    Returns:
        The runs, in the order of ``names``, the timing, the layer limits
        and the warnings raised.

    Raises:
        ValueError: If a name is not a benchmark controller.
        ConfigurationError: If the scenario records every k-th instant only
            (``record_every`` > 1), which would coarsen the metrics.
    """
    known = controller_names()
    names = known if names is None else names
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ConfigurationError(f"unknown controllers {unknown}; choose from {known}")
    if scenario.options.record_every != 1:
        raise ConfigurationError(
            f"record_every must be 1 for the benchmark, got "
            f"{scenario.options.record_every}: its metrics need every instant "
            "(record='metrics' keeps them in constant memory)"
        )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        problem = scenario.problem()
        if not batched:
            groups = [[name] for name in names]
        elif progress:
            size = math.ceil(len(names) / PROGRESS_GROUPS)
            groups = [list(names[i : i + size]) for i in range(0, len(names), size)]
        else:
            groups = [list(names)]
        start = time.perf_counter()
        outcomes = _run_groups(problem, groups, progress)
        wall = time.perf_counter() - start
    raised = list(
        dict.fromkeys((type(w.message).__name__, str(w.message)) for w in caught)
    )
    runs = {}
    records: list[SimulationLog | RunSummary] = []
    for name, outcome in zip(names, outcomes, strict=True):
        records.append(outcome.log if isinstance(outcome, RunFailed) else outcome)
        runs[name] = RunResult.of(outcome, keep_logs)
    logs = [r for r in records if isinstance(r, SimulationLog)]
    timing = Timing(
        wall_time=wall,
        runs=len(names),
        steps=round(scenario.duration / scenario.physics_step),
        aba_calls_per_step=4 if scenario.integrator == "rk4" else 1,
        aba_call=_aba_time(
            max(logs, key=lambda log: log.t.shape[0]) if logs else None, problem
        ),
        batched=batched,
        engine=engines_of(records),
        groups=len(groups),
    )
    limits = {
        name: layer_limit(problem, name, record)
        for name, record in zip(names, records, strict=True)
    }
    return BenchmarkResult(
        scenario, runs, timing, uncertainty_bounds(problem), limits, raised
    )


def _run_groups(
    problem: TrackingProblem, groups: list[list[str]], progress: bool
) -> list[Outcome]:
    """Each group batched, one group after another, a bar ticking per run."""
    outcomes: list[Outcome] = []
    total = sum(len(g) for g in groups)
    with progress_bar(total, "run", "benchmark", progress) as advance:
        for group in groups:
            outcomes += problem.run_many(group)
            advance(len(group))
    return outcomes


def layer_limit(
    problem: TrackingProblem, name: str, record: SimulationLog | RunSummary
) -> LayerLimit:
    """The ZOH limit of one law and the chattering it left in its run.

    Args:
        problem: The benchmark's study.
        name: Controller key.
        record: Its run's log or summary (up to the failure if it failed).

    Returns:
        The limit, the joint and term that set it, and that joint's torque
        total variation and peak-to-peak over the last :data:`CHATTER_WINDOW`
        s (NaN from a summary, which keeps no torques, or a run too short).
    """
    plant, reference = problem.plant(), problem.reference
    controller = problem.controller(name)
    controller.reset()
    times = check_times(
        instants_of(problem.duration, problem.control_period), problem.control_period
    )
    limit, joint, term = zoh_limit(plant, controller, reference, times)
    initial_limit, worst_time = limit, None
    # an adaptive layer gain rho_hat / phi moves with the estimate: the limit
    # is the smallest over the states the run went through (a summary keeps
    # only its last one)
    states: list[tuple[float, FloatArray]] = []
    if isinstance(record, SimulationLog) and record.controller_state.shape[1] > 0:
        rows = np.unique(
            np.linspace(0, record.t.shape[0] - 1, STATE_SAMPLES).astype(int)
        )
        states = [(float(record.t[r]), record.controller_state[r]) for r in rows]
    elif isinstance(record, RunSummary) and record.controller_state.shape[0] > 0:
        states = [(record.t_end, record.controller_state)]
    for time_reached, state in states:
        controller.restore(state)
        reached = zoh_limit(plant, controller, reference, times)
        if reached[0] < limit:
            (limit, joint, term), worst_time = reached, time_reached
    controller.reset()
    start = reference.sample(0.0)
    zero = np.zeros(plant.nv)
    at_start = TrackingState(0.0, start.q, start.dq, start, zero, zero)
    tv = peak_to_peak = math.nan
    if isinstance(record, SimulationLog) and record.t.shape[0] > 1:
        torque = record.tau[:, joint]
        tv = float(np.abs(np.diff(torque)).sum())
        peak_to_peak = float(np.ptp(torque[record.t >= record.t_end - CHATTER_WINDOW]))
    elif isinstance(record, RunSummary) and record.metrics is not None:
        tv = float(record.metrics.tv[joint])
    return LayerLimit(
        limit=limit,
        joint=plant.dynamics.dof_names[joint],
        term=term,
        has_layer=bool(np.any(controller.layer_gain(at_start) > 0.0)),
        stateful=controller.state.shape[0] > 0,
        initial_limit=initial_limit,
        state_time=worst_time,
        tv=tv,
        peak_to_peak=peak_to_peak,
    )


def uncertainty_bounds(problem: TrackingProblem) -> dict[str, list[float]]:
    """Max |mismatch| (SMC's k bound) and max |rho| (PD-SMC's) per joint, N m."""
    plant = problem.plant()
    times = np.linspace(0.0, problem.duration, 601)
    mismatch = mismatch_along_reference(
        plant, problem.nominal_model(), problem.reference, times
    )
    rho = rho_along_reference(plant, problem.reference, times)
    return {
        "smc_mismatch": np.abs(mismatch).max(axis=0).tolist(),
        "rho": np.abs(rho).max(axis=0).tolist(),
    }


def to_json(result: BenchmarkResult) -> dict:
    """The benchmark as plain data (the ``--json`` schema)."""
    out: dict[str, dict] = {}
    for name, r in result.runs.items():
        entry: dict[str, object] = {"diverged": r.diverged}
        if r.metrics is not None:
            for field in (
                "iae",
                "ise",
                "itae",
                "rms",
                "max_error",
                "energy",
                "peak_torque",
                "tv",
            ):
                entry[field] = getattr(r.metrics, field).tolist()
        out[name] = entry
    timing = result.timing
    return {
        "conditions": {
            **result.scenario.conditions(),
            "bounds": result.bounds,
        },
        "results": out,
        "paper": {"table_3_iae": {k: list(v) for k, v in TABLE_3.items()}},
        "timing": {
            "wall_time_s": timing.wall_time,
            "batched": timing.batched,
            "groups": timing.groups,
            "engine": timing.engine,
            "us_per_run_step": timing.us_per_run_step,
            "aba_call_us": 1e6 * timing.aba_call,
            "aba_ratio": timing.aba_ratio,
        },
        "layer_limits": {
            name: {
                "limit_s": limit.limit,
                "joint": limit.joint,
                "term": limit.term,
                "has_layer": limit.has_layer,
                "stateful": limit.stateful,
                "tv": limit.tv,
                "peak_to_peak": limit.peak_to_peak,
            }
            for name, limit in result.layer_limits.items()
        },
        "warnings": [
            {"category": category, "message": message}
            for category, message in result.warnings
        ],
    }


def _shown(value: object) -> object:
    """A condition as a reader wants it: 6 significant digits in a list."""
    if isinstance(value, list | tuple) and all(isinstance(v, float) for v in value):
        return "[" + ", ".join(f"{v:.6g}" for v in value) + "]"
    return value


def _name_width() -> int:
    """Width of the row names of the report's tables: the longest registered label."""
    return max(len(label(name)) for name in controller_names()) + 2


def _row(name: str, values, fmt: str = "{:>10.4g}") -> str:
    return f"{name:<{_name_width()}}" + "".join(fmt.format(v) for v in values)


def format_report(result: BenchmarkResult) -> str:
    """Human-readable tables: IAE beside Table 3, TV, energy, speed, conditions."""
    scenario, results = result.scenario, result.runs
    conditions = scenario.conditions()
    bounds = result.bounds
    lines = [
        "Conditions (every [open] point of the paper, as chosen):",
        "  what this run assumed where the paper is silent; each is an option "
        "of 'robust-ctrl benchmark --help'",
    ]
    lines += [f"  {k} = {_shown(v)}" for k, v in conditions.items()]
    lines.append(
        "  bound of |true - nominal| along q_d (SMC k must exceed): "
        + np.array2string(np.array(bounds["smc_mismatch"]), precision=3)
    )
    lines.append(
        "  bound of |rho| along q_d (PD-SMC k must exceed):        "
        + np.array2string(np.array(bounds["rho"]), precision=3)
    )
    header = _row("", ["link 1", "link 2", "link 3", "link 4"], "{:>10}")
    for title, meaning, field in (
        (
            "IAE (eq. 71), rad s (link 3: m s)",
            "∫|e| dt over the run, per link: tracking error; smaller is better",
            "iae",
        ),
        (
            "Chattering: total variation of tau, N m (link 3: N)",
            "sum of |tau(k+1) - tau(k)| over the control steps: how much the "
            "torque jumps",
            "tv",
        ),
        (
            "Control energy ∫tau² dt, N² m² s (link 3: N² s)",
            "the actuators' effort over the run",
            "energy",
        ),
    ):
        lines += ["", title, f"  {meaning}", header]
        for name, r in results.items():
            if r.metrics is None:
                lines.append(f"{label(name):<{_name_width()}}diverged: {r.diverged}")
            else:
                lines.append(_row(label(name), getattr(r.metrics, field)))
        if field == "iae":
            lines.append(_row("paper: proposed", TABLE_3["proposed"]))
            lines.append(_row("paper: SMC", TABLE_3["smc"]))
            lines += _paper_notes(results)
    lines += [
        "",
        "Proposed / SMC IAE ratio per link",
        "  below 1 the adaptive (proposed) law tracks that link better than SMC",
        _row("paper (Table 3)", np.divide(TABLE_3["proposed"], TABLE_3["smc"])),
    ]
    ours = {k: r.metrics.iae for k, r in results.items() if r.metrics is not None}
    for smc in ("smc_sgn", "smc_sat"):
        over = [a for a in ("adaptive_additive", "adaptive_switching") if a in ours]
        if smc in ours and over:
            lines.append(f"  over {label(smc)}:")
            lines += [_row(label(a), ours[a] / ours[smc]) for a in over]
    lines += ["", _verdict(ours), ""]
    lines += _layer_section(result)
    lines += [
        "",
        "Speed",
        "  wall time of the simulations against the bare pin.aba calls they "
        "needed (1.0: no overhead)",
    ]
    t = result.timing
    if not t.batched:
        mode = "one by one"
    elif t.groups > 1:
        mode = f"batched in {t.groups} groups"
    else:
        mode = "batched"
    lines.append(
        f"  {t.runs} runs x {t.steps} steps, {mode}, {t.engine} engine: "
        f"{t.wall_time:.2f} s wall, "
        f"{t.us_per_run_step:.1f} µs per run-step; bare pin.aba "
        f"{1e6 * t.aba_call:.2f} µs per call, {t.aba_calls_per_step} per step: "
        f"wall time = {t.aba_ratio:.1f} x the ABA calls alone"
    )
    return "\n".join(lines)


def _paper_notes(names: Iterable[str]) -> list[str]:
    """One line per note of the laws' gains (``Registration.paper_note``)."""
    notes: dict[str, list[str]] = {}
    for name in names:
        note = registration(name).paper_note
        if note:
            notes.setdefault(note, []).append(label(name))
    return [f"  note ({', '.join(labels)}): {note}" for note, labels in notes.items()]


def _layer_section(result: BenchmarkResult) -> list[str]:
    """Each switching law's ZOH limit against the period, and the warnings."""
    period = result.scenario.control_period
    lines = [
        "Layer limits under the paper's gains",
        "  inside its boundary layer a switching term is a gain k / phi; held "
        "over a control period T it is stable only if T < 2 / lambda, lambda "
        "the fastest closed-loop mode (zoh_limit); beyond, it chatters at the "
        "period",
    ]
    shown = {
        name: limit
        for name, limit in result.layer_limits.items()
        if limit.has_layer or period > limit.limit
    }
    window = min(CHATTER_WINDOW, result.scenario.duration)
    for name, limit in shown.items():
        consequence = (
            "the layer chatters"
            if limit.term == "layer"
            else "the loop likely diverges"
        )
        if period <= limit.limit:
            verdict = "is within it"
        elif period > limit.initial_limit:
            verdict = f"exceeds it: {consequence} [ControlPeriodWarning]"
        else:
            verdict = (
                f"exceeds it once the state has grown: {consequence} (the "
                "simulator's check before the run, at the initial state, "
                f"passes: limit {limit.initial_limit:.3g} s)"
            )
        swing = (
            f"peak-to-peak {limit.peak_to_peak:.4g} N m over the last {window:g} s"
            if math.isfinite(limit.peak_to_peak)
            else "peak-to-peak not recorded (record='metrics')"
        )
        where = f"{limit.term} term on {limit.joint}"
        if limit.state_time is not None:
            where += f", with the state its run reached at t = {limit.state_time:.3g} s"
        elif limit.stateful:
            where += ", at the law's initial state"
        lines += [
            f"  {label(name):<{_name_width()}}limit {limit.limit:.3g} s ({where}); "
            f"the period {period:.3g} s {verdict}",
            f"  {'':<{_name_width()}}{limit.joint} torque: total variation "
            f"{limit.tv:.4g} N m, " + swing,
        ]
    if not shown:
        lines.append("  no law here has a switching layer")
    breaches = sum(
        period > limit.initial_limit for limit in result.layer_limits.values()
    )
    folded = [
        w
        for w in result.warnings
        if w[0] == "ControlPeriodWarning" and _ZOH_WARNING in w[1]
    ]
    # the lines above restate the simulator's own check; print its warnings
    # raw only if the two disagree, so that none is lost
    hidden = folded if len(folded) == breaches else []
    for category, message in result.warnings:
        if (category, message) not in hidden:
            lines.append(f"  warning ({category}): {message}")
    return lines


def _verdict(ours: dict[str, np.ndarray]) -> str:
    """Whether Table 3's ordering and scale (within 2x) hold here."""
    if "adaptive_additive" not in ours or "smc_sgn" not in ours:
        return "Table 3: not compared (a run is missing or diverged)."
    paper_wins = np.array(TABLE_3["proposed"]) < np.array(TABLE_3["smc"])
    wins = ours["adaptive_additive"] < ours["smc_sgn"]
    scale = ours["adaptive_additive"] / np.array(TABLE_3["proposed"])
    reproduced = bool(
        np.all(wins == paper_wins) and np.all(np.abs(np.log10(scale)) < 0.3)
    )
    links = [int(i) + 1 for i in np.flatnonzero(wins)]
    return (
        f"Table 3 reproduced: {'yes' if reproduced else 'NO'}. The paper has the "
        "proposed law beat SMC on every link; here the default adaptive law beats "
        f"{label('smc_sgn')} on {f'links {links}' if links else 'no link'}, and "
        f"its IAE is {np.array2string(scale, precision=2)} times the paper's."
    )


def figure_files(folder: Path, nv: int) -> list[Path]:
    """The files :func:`save_figures` writes in ``folder`` for ``nv`` links.

    Figure 7 (IAE bars), then Figures 3 to 2 + nv, one per link.
    """
    return [folder / "fig7_iae.png"] + [
        folder / f"fig{joint + 3}_link{joint + 1}.png" for joint in range(nv)
    ]


def save_figures(result: BenchmarkResult, folder: Path) -> list[Path]:
    """Figure 7 (IAE bars) and Figures 3-6 (per link) as PNG files in ``folder``.

    The per-link panels compare SMC (sgn) with the default adaptive law when
    both ran, every kept run otherwise. Axes carry the SCARA's joint names
    and units (joint 3 is prismatic: m, N); titles state the conditions.

    Args:
        result: A benchmark run with ``keep_logs=True``.
        folder: Existing folder to write into.

    Returns:
        The files written.
    """
    from robust_ctrl.robots.scara import load_scara
    from robust_ctrl.visualization.plots import iae_bars, link_figure

    scenario = result.scenario
    change = 100 * scenario.uncertainty_sign * scenario.uncertainty_level
    conditions = (
        f"SCARA of Table 2, true arm {change:+.0f} % mass and friction, "
        f"T = {scenario.control_period:g} s, {scenario.integrator}, "
        f"start {scenario.initial_state}, {scenario.duration:g} s"
    )
    robot = load_scara()
    runs = result.runs
    iae = {name: r.metrics.iae for name, r in runs.items() if r.metrics is not None}
    paper = {
        "paper: proposed (Table 3)": np.array(TABLE_3["proposed"]),
        "paper: SMC (Table 3)": np.array(TABLE_3["smc"]),
    }
    diverged = [name for name, r in runs.items() if r.metrics is None]
    note = f"; diverged, not shown: {', '.join(diverged)}" if diverged else ""
    files = figure_files(folder, robot.nv)
    written = files[:1]
    bars = iae_bars(iae, paper=paper, robot=robot, conditions=conditions + note)
    _save_png(bars, written[0])
    logs = {
        name: r.log
        for name, r in runs.items()
        if r.log is not None and r.metrics is not None
    }
    pair = ("smc_sgn", "adaptive_additive")
    if all(name in logs for name in pair):
        logs = {name: logs[name] for name in pair}
    for joint in range(robot.nv if logs else 0):
        path = files[1 + joint]
        figure = link_figure(logs, joint, robot=robot, conditions=conditions)
        _save_png(figure, path)
        written.append(path)
    return written


def _save_png(figure: Any, path: Path) -> None:
    """``figure`` as a PNG at ``path``, through the toolkit's one writer."""
    with atomic_write(path, "wb") as handle:
        figure.savefig(handle, format="png", dpi=120)
