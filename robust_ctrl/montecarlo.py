"""Monte Carlo robustness campaigns over plants, disturbances and noise.

One seed fixes every draw. The draws are grouped into tasks of
``task_size`` (:data:`TASK_SIZE` at most by default); a task simulates
every controller on each of its draws in one batch
(:func:`~robust_ctrl.simulation.simulate_many`: each run on its draw's
plant, the runs of each law computed together, every plant stepped in one
native call), on any ``concurrent.futures.Executor`` (a process pool by
default, a Dask ``distributed`` client's executor for clusters, see
:func:`~robust_ctrl.scheduler.connect_scheduler`). The table does not depend
on the grouping: a run in a task of 16 draws is bit for bit the run alone.

Nothing is lost to a fault:

* a run that diverges or fails is a row saying so;
* a process-pool worker that dies (OOM killer, ``kill -9``) costs only the
  task it was running, whose draws become failed rows (``worker died:
  signal 9``; rerun first ``worker_retries`` times, none by default); the
  tasks lost with it (the pool ends every worker) run again on a fresh
  pool (:mod:`robust_ctrl.campaign_pool`);
* a draw an executor never ran or whose result it lost (cancelled, the
  Dask scheduler gone) is no row: once the finished rows are saved,
  :func:`run_campaign` raises :class:`~robust_ctrl.errors.CampaignIncomplete`
  and ``resume=True`` runs exactly the missing draws;
* SIGTERM and SIGINT end every worker, keep the finished rows and leave
  :func:`run_campaign` with ``SystemExit(143)`` / ``KeyboardInterrupt``;
* rows are appended to a sidecar beside the output as each draw finishes
  (flushed to disk), and the finished table, sorted by (draw, controller),
  replaces the output atomically at the end; an existing output is never
  replaced unless asked, nor by a campaign that finished no draw, and
  ``resume=True`` runs only the draws it lacks
  (:mod:`robust_ctrl.campaign_table`).

The table holds the base study's conditions (duration, periods, integrator,
Coulomb sign, delay, divergence speed, a fingerprint of the gains) and
every drawn parameter beside the results, and no timings, so the same seed
gives the same table whatever the executor and worker count, and a resumed
campaign is refused under other conditions.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import math
import os
import threading
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import Executor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from robust_ctrl._validation import FloatArray
from robust_ctrl.campaign_pool import run_draws
from robust_ctrl.campaign_table import (
    CONDITION_COLUMNS,
    ROW_METRICS,
    TABLE_FORMAT,
    Row,
    campaign_columns,
    check_table,
    finished_rows,
    one_line,
    open_output,
    read_table,
    table_shape,
)
from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.controllers.registry import registration
from robust_ctrl.design.zoh import check_control_period
from robust_ctrl.disturbance import SinusoidalDisturbance
from robust_ctrl.errors import (
    CampaignIncomplete,
    CompiledLoopNotice,
    ConfigurationError,
    RunFailed,
    SimulationDiverged,
)
from robust_ctrl.model import RobotModel
from robust_ctrl.problem import TrackingProblem
from robust_ctrl.scheduler import connect_scheduler, parse_scheduler_address
from robust_ctrl.sensor import Sensor
from robust_ctrl.simulation import instants_of, simulate_many
from robust_ctrl.spec import TrackingSpec, Verdict
from robust_ctrl.uncertainty import (
    UncertaintyDistribution,
    add_payload,
    scale_links,
    with_friction,
)
from robust_ctrl.units import DofUnits

__all__ = [
    "CONDITION_COLUMNS",
    "DISTURBANCE_FREQUENCIES",
    "ROW_METRICS",
    "TASK_SIZE",
    "CampaignResult",
    "Draw",
    "Row",
    "RunStatistics",
    "Task",
    "UncertaintyDistribution",
    "campaign_columns",
    "check_study",
    "connect_scheduler",
    "draw_conditions",
    "draw_parameters",
    "gains_fingerprint",
    "lean_problem",
    "parse_scheduler_address",
    "problem_for",
    "read_campaign",
    "rows_of_failure",
    "run_campaign",
    "run_draw",
    "run_task",
    "study_conditions",
    "tasks_of",
]

#: Serialises warning capture across threads (see run_task).
_WARNINGS_LOCK = threading.Lock()
#: Range of drawn disturbance frequencies, in rad / s.
DISTURBANCE_FREQUENCIES = (0.5, 5.0)
#: Most draws in a task unless told: 16 draws x 8 laws are 128 runs in
#: lockstep, enough that the per-period Python work (one call per law) is
#: spread thin; a worker's memory stays that of the metrics (O(1) in time).
TASK_SIZE = 16


@dataclass(frozen=True)
class Draw:
    """One sampled plant and its conditions.

    Attributes:
        index: Position in the campaign, from 0.
        mass: Mass factors per link, shape (n_links,).
        viscous: Viscous friction factors, shape (nv,) (1 where the
            coefficient is drawn in absolute terms).
        coulomb: Coulomb friction factors, shape (nv,) (likewise).
        payload: Payload mass, in kg.
        disturbance: tau_d of this run, or None.
        initial_error: Offset of q0 from the reference, shape (nv,), in rad.
        sensor_seed: Seed of this run's measurement noise.
        viscous_abs: Drawn viscous coefficients that replace the model's,
            shape (nv,), in N m s / rad; None when drawn as factors.
        coulomb_abs: Drawn Coulomb levels that replace the model's, shape
            (nv,), in N m; None when drawn as factors.
    """

    index: int
    mass: FloatArray
    viscous: FloatArray
    coulomb: FloatArray
    payload: float
    disturbance: SinusoidalDisturbance | None
    initial_error: FloatArray
    sensor_seed: int
    viscous_abs: FloatArray | None = None
    coulomb_abs: FloatArray | None = None


@dataclass(frozen=True)
class Task:
    """Draws simulated together, in one batch, as one executor task.

    Attributes:
        draws: The draws, in campaign order; at least one.
    """

    draws: tuple[Draw, ...]

    @property
    def index(self) -> int:
        """Its first draw's index: unique among a campaign's tasks."""
        return self.draws[0].index


def tasks_of(draws: Sequence[Draw], size: int) -> list[Task]:
    """``draws`` in tasks of ``size`` (the last may be shorter), in order.

    Raises:
        ConfigurationError: If ``size`` < 1.
    """
    _whole("task_size", size, 1)
    return [Task(tuple(draws[i : i + size])) for i in range(0, len(draws), size)]


def _whole(name: str, value: object, least: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise ConfigurationError(
            f"{name} must be a whole number >= {least}, got {value!r}"
        )


def draw_conditions(
    distribution: UncertaintyDistribution, robot: RobotModel, runs: int, seed: int
) -> list[Draw]:
    """Sample ``runs`` draws from one seed (the same list for the same seed).

    Raises:
        ConfigurationError: If ``runs`` < 1 or ``seed`` is not a whole number
            >= 0.
    """
    _whole("runs", runs, 1)
    _whole("seed", seed, 0)
    rng = np.random.default_rng(seed)
    n_links = len(robot.joint_names)
    nv = robot.nv
    viscous_bounds, coulomb_bounds = distribution.friction_bounds(robot)
    draws = []

    def friction(bounds: tuple[FloatArray, FloatArray], absolute: bool):
        """Factors and absolute values: one draw of nv either way (same stream)."""
        if absolute:
            return np.ones(nv), rng.uniform(*bounds)
        half = distribution.friction
        return 1.0 + rng.uniform(-half, half, nv), None

    for index in range(runs):
        d = distribution
        disturbance = None
        if d.disturbance > 0.0:
            disturbance = SinusoidalDisturbance(
                rng.uniform(0.0, d.disturbance, nv),
                rng.uniform(*DISTURBANCE_FREQUENCIES, nv),
                rng.uniform(0.0, 2.0 * np.pi, nv),
            )
        mass = 1.0 + rng.uniform(-d.mass, d.mass, n_links)
        viscous, viscous_abs = friction(viscous_bounds, d.viscous is not None)
        coulomb, coulomb_abs = friction(coulomb_bounds, d.coulomb is not None)
        draws.append(
            Draw(
                index=index,
                mass=mass,
                viscous=viscous,
                coulomb=coulomb,
                payload=float(rng.uniform(0.0, d.payload_mass)),
                disturbance=disturbance,
                initial_error=rng.uniform(-d.initial_error, d.initial_error, nv),
                sensor_seed=int(rng.integers(2**31)),
                viscous_abs=viscous_abs,
                coulomb_abs=coulomb_abs,
            )
        )
    return draws


def _per_joint(prefix: str, values: Iterable[Any] | None, count: int) -> Row:
    items = [None] * count if values is None else [float(v) for v in values]
    return {f"{prefix}_{j + 1}": v for j, v in enumerate(items)}


def draw_parameters(draw: Draw, distribution: UncertaintyDistribution) -> Row:
    """Every drawn parameter of ``draw`` as table columns.

    Per-joint columns are numbered from 1. The disturbance columns are None
    when no disturbance is drawn (``distribution.disturbance == 0``); the
    noise standard deviations, inertia scaling and payload frame are the
    distribution's, recorded so that a table says how it was drawn.

    Returns:
        ``mass_i`` (n_links), ``viscous_j``, ``coulomb_j`` (nv, factors),
        ``viscous_abs_j`` (N m s / rad), ``coulomb_abs_j`` (N m) (nv, the
        absolute values drawn; None when drawn as factors), ``payload``
        (kg), ``disturbance_amplitude_j`` (N m), ``disturbance_frequency_j``
        (rad / s), ``disturbance_phase_j`` (rad), ``initial_error_j`` (rad),
        ``sensor_seed``, ``position_noise`` (rad), ``velocity_noise``
        (rad / s), ``inertia_scaling`` and ``payload_frame`` ("" for none).
    """
    nv = len(draw.viscous)
    tau_d = draw.disturbance
    amplitude, frequency, phase = (
        (None, None, None)
        if tau_d is None
        else (tau_d.amplitude, tau_d.frequency, tau_d.phase)
    )
    return {
        **_per_joint("mass", draw.mass, len(draw.mass)),
        **_per_joint("viscous", draw.viscous, nv),
        **_per_joint("coulomb", draw.coulomb, nv),
        **_per_joint("viscous_abs", draw.viscous_abs, nv),
        **_per_joint("coulomb_abs", draw.coulomb_abs, nv),
        "payload": float(draw.payload),
        **_per_joint("disturbance_amplitude", amplitude, nv),
        **_per_joint("disturbance_frequency", frequency, nv),
        **_per_joint("disturbance_phase", phase, nv),
        **_per_joint("initial_error", draw.initial_error, nv),
        "sensor_seed": int(draw.sensor_seed),
        "position_noise": float(distribution.position_noise),
        "velocity_noise": float(distribution.velocity_noise),
        "inertia_scaling": distribution.inertia_scaling,
        "payload_frame": distribution.payload_frame or "",
    }


def gains_fingerprint(parameters: Mapping[str, object]) -> str:
    """A short digest of a controller's gains, the same in every process.

    The names and the float64 bytes (and shapes) of every parameter, in
    name order, go through SHA-256 (Python's ``hash`` is salted per
    process); a parameter that is not numeric enters by its ``repr``.

    Args:
        parameters: Constructor keyword arguments, e.g.
            ``problem.design.parameters("smc_sat")``.

    Returns:
        16 hexadecimal digits.
    """
    digest = hashlib.sha256()
    for name in sorted(parameters):
        value = parameters[name]
        digest.update(name.encode() + b"=")
        try:
            array = np.ascontiguousarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            digest.update(b"repr:" + repr(value).encode())
        else:
            digest.update(repr(array.shape).encode() + array.tobytes())
        digest.update(b";")
    return digest.hexdigest()[:16]


def study_conditions(
    base: TrackingProblem, controllers: Sequence[str]
) -> dict[str, Row]:
    """The :data:`CONDITION_COLUMNS` of each controller's rows.

    Args:
        base: The study the campaign perturbs (its ``spec`` judges the rows).
        controllers: Controller keys.

    Returns:
        Per key: ``duration``, ``control_period``, ``physics_step`` (s, the
        step used: the period when none is set or the step is automatic),
        ``step_rule`` (``fixed`` or ``auto``), ``step_tolerance_q``,
        ``step_tolerance_dq`` and ``max_substeps`` (the automatic step's; 0
        for a fixed step), ``integrator``,
        ``coulomb_sign``, ``delay``, ``divergence_speed``, ``gains``
        (:func:`gains_fingerprint`; "" for a controller the design lacks),
        ``settle_time`` (s), ``spec`` (:meth:`TrackingSpec.describe`, ""
        for none) and ``table_format``.
    """
    options = base.options
    shared: Row = {
        "duration": float(base.duration),
        "control_period": float(options.control_period),
        "physics_step": float(options.step),
        "step_rule": "auto" if options.auto_step else "fixed",
        "step_tolerance_q": options.step_tolerance[0] if options.auto_step else 0.0,
        "step_tolerance_dq": options.step_tolerance[1] if options.auto_step else 0.0,
        "max_substeps": options.max_substeps if options.auto_step else 0,
        "integrator": str(options.integrator),
        "coulomb_sign": str(options.coulomb_sign),
        "delay": int(options.delay),
        "divergence_speed": float(options.divergence_speed),
        "settle_time": float(options.settle_time_of(base.duration)),
        "spec": "" if base.spec is None else one_line(base.spec.describe()),
        "table_format": TABLE_FORMAT,
    }
    laws = base.design.laws
    # a key the design lacks fails every run with its own message
    return {
        name: {
            **shared,
            "gains": gains_fingerprint(laws[name].parameters) if name in laws else "",
        }
        for name in controllers
    }


def problem_for(
    base: TrackingProblem, distribution: UncertaintyDistribution, draw: Draw
) -> TrackingProblem:
    """The study of one draw: its true model, disturbance, initial state, noise.

    Runs record metrics only, on one thread (a campaign worker is a core).
    """
    true = scale_links(
        base.nominal,
        draw.mass,
        draw.viscous,
        draw.coulomb,
        inertia_scaling=distribution.inertia_scaling,
    )
    if draw.viscous_abs is not None or draw.coulomb_abs is not None:
        true = with_friction(true, draw.viscous_abs, draw.coulomb_abs)
    if draw.payload > 0.0 and distribution.payload_frame is not None:
        true = add_payload(true, distribution.payload_frame, draw.payload)
    start = base.reference.sample(0.0)
    q0 = base.q0 if base.q0 is not None else start.q
    # the base study's sensor (encoder resolution, velocity estimate) is
    # kept; the drawn noise and its seed replace its noise
    sensor = base.options.sensor
    if distribution.position_noise > 0.0 or distribution.velocity_noise > 0.0:
        sensor = dataclasses.replace(
            sensor if sensor is not None else Sensor(),
            position_noise=distribution.position_noise,
            velocity_noise=distribution.velocity_noise,
            seed=draw.sensor_seed,
        )
    return dataclasses.replace(
        base,
        true=true,
        disturbance=draw.disturbance,
        q0=pin.integrate(base.nominal.model, q0, draw.initial_error),
        # metrics only: a campaign's memory does not grow with the duration;
        # one thread: each worker process is already one core
        options=base.options.replace(
            sensor=sensor, record="metrics", record_every=1, threads=1
        ),
    )


def _rows(
    draw: Draw,
    distribution: UncertaintyDistribution,
    conditions: Mapping[str, Row],
    nv: int,
    outcomes: Sequence[object],
    notes: Mapping[str, Sequence[str]] | None = None,
    spec: TrackingSpec | None = None,
) -> list[Row]:
    """One row per controller of ``conditions`` (:func:`study_conditions`).

    An outcome is a run's log or summary (anything with ``.metrics``, a
    :class:`~robust_ctrl.metrics.TrackingMetrics`), the :class:`RunFailed`
    that ended it (status ``diverged`` or ``failed``, with its time and
    joint) or a message (status ``failed``). ``notes`` are, per controller
    key, the warnings its run raised, appended to its row's message. With a
    ``spec`` every row carries its verdict (a run that did not finish fails
    it).
    """
    parameters = draw_parameters(draw, distribution)
    rows = []
    for name, outcome in zip(conditions, outcomes, strict=True):
        row: Row = {
            "draw": draw.index,
            "controller": name,
            "status": "ok",
            "diverged_time": None,
            "diverged_joint": None,
            "message": "",
            "verdict": "",
            "spec_value": None,
            "spec_reason": "",
            **_what_ran(outcome),
            **conditions[name],
            **parameters,
        }
        for metric in ROW_METRICS:
            row.update(_per_joint(metric, None, nv))
        if isinstance(outcome, str):
            row.update(status="failed", message=outcome)
        elif isinstance(outcome, RunFailed):
            row.update(
                status="diverged"
                if isinstance(outcome, SimulationDiverged)
                else "failed",
                diverged_time=float(outcome.time),
                diverged_joint=int(outcome.joint),
                message=str(outcome),
            )
        elif (metrics := getattr(outcome, "metrics", None)) is None:
            row.update(status="failed", message="the run recorded no metrics")
        else:
            for metric in ROW_METRICS:
                row.update(_per_joint(metric, getattr(metrics, metric), nv))
        if spec is not None:
            row.update(_verdict_columns(spec, outcome))
        mine = [] if notes is None else notes[name]
        row["message"] = one_line("; ".join(filter(None, [str(row["message"]), *mine])))
        rows.append(row)
    return rows


def _what_ran(outcome: object) -> Row:
    """The ``engine`` and ``compiled`` columns of a run's outcome.

    A failed run reads them from the log it carries; a run that never
    started (a message) has neither.
    """
    ran = outcome.log if isinstance(outcome, RunFailed) else outcome
    engine = getattr(ran, "engine", None)
    compiled = getattr(ran, "compiled", None)
    return {
        "engine": "" if engine is None else engine,
        "compiled": None if compiled is None else int(compiled),
    }


def rows_of_failure(
    base: TrackingProblem,
    distribution: UncertaintyDistribution,
    controllers: Sequence[str],
    task: Task,
    message: str,
) -> list[Row]:
    """The rows of a task that could not run (status ``failed``, with why)."""
    conditions = study_conditions(base, controllers)
    failed = [message] * len(controllers)
    return [
        row
        for draw in task.draws
        for row in _rows(
            draw, distribution, conditions, base.nominal.nv, failed, None, base.spec
        )
    ]


def check_study(base: TrackingProblem) -> None:
    """Refuse a study every draw's run would refuse, before any runs.

    A draw that cannot run becomes a failed row: a duration, delay or settle
    time no run can take would fill a table with them, one by one.

    Raises:
        ConfigurationError: If the duration is not a whole number of control
            periods, the delay is not shorter than the run, or the settle
            time is past its end.
    """
    options = base.options
    instants = instants_of(base.duration, options.control_period)
    if options.delay >= instants:
        raise ConfigurationError(
            f"delay ({options.delay} periods) must be shorter than the run "
            f"({instants} periods of {options.control_period:g} s)"
        )
    settle = options.settle_time_of(base.duration)
    if settle > base.duration:
        raise ConfigurationError(
            f"settle_time ({settle:g} s) must not be past the end of the run "
            f"({base.duration:g} s): no instant would count as settled"
        )


def lean_problem(base: TrackingProblem) -> TrackingProblem:
    """``base`` without visual and collision geometry: lighter to ship to workers.

    Geometry is not simulated. The design's copy of the nominal model goes
    too: with its meshes, a UR5 study pickled to 187 MB (5 s each way, per
    task); without them, to tens of kB.
    """

    def lean(robot: RobotModel) -> RobotModel:
        return dataclasses.replace(robot, visual_model=None, collision_model=None)

    design = base.design
    basis = dataclasses.replace(design.basis, nominal=lean(design.basis.nominal))
    return dataclasses.replace(
        base,
        nominal=lean(base.nominal),
        true=lean(base.true),
        design=dataclasses.replace(design, basis=basis),
    )


def _verdict_columns(spec: TrackingSpec, outcome: object) -> Row:
    """``verdict``, ``spec_value`` and ``spec_reason`` of one run's outcome."""
    if isinstance(outcome, str):
        verdict = Verdict(False, math.inf, (f"the run failed: {outcome}",))
    elif isinstance(outcome, RunFailed):
        verdict = spec.verdict(outcome)
    else:
        verdict = spec.verdict(
            getattr(outcome, "metrics", None), getattr(outcome, "dof_names", None)
        )
    return {
        "verdict": "pass" if verdict.passed else "fail",
        "spec_value": verdict.value,
        "spec_reason": one_line("; ".join(verdict.reasons)),
    }


def run_draw(
    base: TrackingProblem,
    distribution: UncertaintyDistribution,
    draw: Draw,
    controllers: Sequence[str],
) -> list[Row]:
    """Simulate every controller on one draw; one row per controller.

    :func:`run_task` for a task of this draw alone.
    """
    return run_task(base, distribution, Task((draw,)), controllers)


def run_task(
    base: TrackingProblem,
    distribution: UncertaintyDistribution,
    task: Task,
    controllers: Sequence[str],
) -> list[Row]:
    """Simulate every controller on each draw of ``task``, batched.

    The draws' runs go through one :func:`simulate_many` (each on its draw's
    plant), or one per draw when the distribution draws sensor noise (each
    draw has its own noise seed). Never raises: a divergence, or any error
    while building or running a draw, becomes its rows' status and message.
    The warnings raised while a law is built and its control period checked
    go to that law's row of its draw; those of the draw's plant, to all its
    rows; those of the batch, to every row of it, except numpy's
    floating-point warnings, which are off in the batch (a diverging run's
    overflow names no law, and its status says it diverged).

    Returns:
        Rows with the columns of :func:`campaign_columns`, draw by draw.
    """
    controllers = tuple(controllers)
    laws = len(controllers)
    outcomes: dict[int, list[object]] = {}
    # per draw, per law: the warnings raised while that law was built and
    # checked are its own; those of the draw's plant or batch, every law's
    notes: dict[int, dict[str, list[str]]] = {
        d.index: {name: [] for name in controllers} for d in task.draws
    }
    ready: list[tuple[Draw, TrackingProblem, Any, list[Any]]] = []
    # the warnings filter is process-wide: tasks on a thread pool record
    # their warnings one at a time, or they would catch each other's
    with _WARNINGS_LOCK:
        for draw in task.draws:
            try:
                ready.append(_build_draw(base, distribution, draw, notes[draw.index]))
            except Exception as error:
                # one bad draw must not stop the others: record it, go on
                outcomes[draw.index] = [f"{type(error).__name__}: {error}"] * laws
        noisy = distribution.position_noise > 0.0 or distribution.velocity_noise > 0.0
        batches = [[r] for r in ready] if noisy else [ready] if ready else []
        for batch in batches:
            shared: list[str] = []
            # numpy's overflow warnings of a diverging run name no law: they
            # would go on every draw of the batch (the divergence is the
            # run's status already)
            with _recorded(shared), np.errstate(all="ignore"):
                try:
                    results = _simulate_draws(batch)
                except Exception as error:
                    message = f"{type(error).__name__}: {error}"
                    results = [[message] * laws for _ in batch]
            for (draw, *_), result in zip(batch, results, strict=True):
                outcomes[draw.index] = result
                for own in notes[draw.index].values():
                    own.extend(shared)
    conditions = study_conditions(base, controllers)
    nv = base.nominal.nv
    return [
        row
        for draw in task.draws
        for row in _rows(
            draw,
            distribution,
            conditions,
            nv,
            outcomes[draw.index],
            notes[draw.index],
            base.spec,
        )
    ]


def _build_draw(
    base: TrackingProblem,
    distribution: UncertaintyDistribution,
    draw: Draw,
    notes: dict[str, list[str]],
) -> tuple[Draw, TrackingProblem, Any, list[Any]]:
    """A draw's problem, plant and laws (periods checked), ready to simulate.

    Each law is built and its control period checked on its own, so that
    the warnings it raises go to ``notes[key]`` only (a layer warning of
    ``smc_sat`` is not ``smc_sgn``'s, though both are one class); those of
    the draw's problem and plant go to every key.
    """
    common: list[str] = []
    try:
        with _recorded(common):
            problem = problem_for(base, distribution, draw)
            plant, _ = problem.closed_loops(())
        n = instants_of(problem.duration, problem.control_period)
        runs = []
        for name, own in notes.items():
            with _recorded(own):
                law = problem.controller(name)
                if problem.options.check_period:
                    check_control_period(
                        [plant], [law], problem.reference, n, problem.control_period
                    )
            runs.append(law)
    finally:
        for own in notes.values():
            own[:0] = common
    return draw, problem, plant, runs


@contextmanager
def _recorded(into: list[str]) -> Iterator[None]:
    """Append the message of every warning raised inside to ``into``.

    But a :class:`CompiledLoopNotice` (a drawn disturbance puts a draw on
    the Python engine): the row's ``engine`` and ``compiled`` columns say
    what ran, so its message stays the run's own.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            into.extend(
                str(w.message)
                for w in caught
                if not issubclass(w.category, CompiledLoopNotice)
            )


def _simulate_draws(
    batch: Sequence[tuple[Draw, TrackingProblem, Any, list[Any]]],
) -> list[list[object]]:
    """One :func:`simulate_many` of every draw's runs; per draw its outcomes.

    The draws share the base study's reference, duration and options (their
    periods were checked, draw by draw); each run has its draw's plant and
    initial state.
    """
    _, first, _, _ = batch[0]
    plants, laws, starts, velocities = [], [], [], []
    for _, problem, plant, runs in batch:
        plants += [plant] * len(runs)
        laws += runs
        start = problem.reference.sample(0.0)
        q0 = start.q if problem.q0 is None else problem.q0
        dq0 = start.dq if problem.dq0 is None else problem.dq0
        starts += [q0] * len(runs)
        velocities += [dq0] * len(runs)
    outcomes = simulate_many(
        plants,
        laws,
        first.reference,
        first.duration,
        q0=np.array(starts),
        dq0=np.array(velocities),
        options=first.options.replace(check_period=False),
    )
    counts = np.cumsum([0] + [len(runs) for *_, runs in batch])
    return [list(outcomes[a:b]) for a, b in itertools.pairwise(counts)]


@dataclass(frozen=True)
class CampaignResult:
    """The table of a campaign: one row per (draw, controller).

    Attributes:
        rows: Rows sorted by (draw, controller order).
        controllers: Controller keys, in order.
        nv: Degrees of freedom.
    """

    rows: list[Row]
    controllers: tuple[str, ...]
    nv: int

    def values(self, controller: str, metric: str = "iae") -> FloatArray:
        """A metric over the runs that finished, shape (runs_ok, nv)."""
        rows = [
            r
            for r in self.rows
            if r["controller"] == controller and r["status"] == "ok"
        ]
        table = [
            [float(str(r[f"{metric}_{j + 1}"])) for j in range(self.nv)] for r in rows
        ]
        return np.array(table, dtype=float).reshape(len(rows), self.nv)

    def failures(self) -> list[Row]:
        """Rows whose run diverged or failed."""
        return [r for r in self.rows if r["status"] != "ok"]

    def summary(self, metric: str = "iae") -> dict[str, RunStatistics]:
        """Statistics of ``metric`` per controller over the runs that finished."""
        out = {}
        for name in self.controllers:
            failed = sum(
                1 for r in self.rows if r["controller"] == name and r["status"] != "ok"
            )
            out[name] = RunStatistics.of(self.values(name, metric), failed)
        return out

    def format_summary(
        self,
        metric: str = "iae",
        dof_names: Sequence[str] | None = None,
        units: Sequence[DofUnits] | None = None,
    ) -> str:
        """The summary as a text table: a row per statistic, a column per joint.

        Args:
            metric: A metric of the rows, e.g. ``"iae"``.
            dof_names: Column names, length nv ("joint 1", ... by default).
            units: Units of the joints, length nv, for the column headers
                (none claimed by default).

        Returns:
            The table, each controller under its registry name.

        Raises:
            ConfigurationError: If a length is not nv, or ``metric`` has no
                unit while ``units`` are given.
        """
        names = [f"joint {j + 1}" for j in range(self.nv)]
        names = list(names if dof_names is None else dof_names)
        if len(names) != self.nv or (units is not None and len(units) != self.nv):
            raise ConfigurationError(
                f"dof_names and units must have {self.nv} entries each"
            )
        headers = [
            name if units is None else f"{name} ({units[j].metric(metric)})"
            for j, name in enumerate(names)
        ]
        widths = [max(len(h), 10) + 2 for h in headers]
        columns = list(zip(headers, widths, strict=True))
        lines = [
            f"{metric.upper()} per joint over the finished runs of each controller",
            f"  {'statistic':<9}" + "".join(f"{h:>{w}}" for h, w in columns),
        ]
        for name, stats in self.summary(metric).items():
            lines.append(
                f"{registration(name).label}: {stats.runs} runs finished, "
                f"{stats.failed} diverged or failed"
            )
            if stats.runs:
                for key in ("mean", "median", "p95", "worst"):
                    cells = zip(getattr(stats, key), widths, strict=True)
                    values = "".join(f"{v:>{w}.4g}" for v, w in cells)
                    lines.append(f"  {key:<9}{values}")
        return "\n".join(lines)


@dataclass(frozen=True)
class RunStatistics:
    """Distribution of one metric for one controller, each array shape (nv,).

    Attributes:
        runs: Runs that finished.
        failed: Runs that diverged or failed.
        mean: Mean over finished runs (NaN when none finished).
        median: Median.
        p95: 95th percentile.
        worst: Largest value.
    """

    runs: int
    failed: int
    mean: FloatArray
    median: FloatArray
    p95: FloatArray
    worst: FloatArray

    @classmethod
    def of(cls, values: FloatArray, failed: int) -> RunStatistics:
        """Statistics of ``values``, shape (runs, nv)."""
        if values.shape[0] == 0:
            nan = np.full(values.shape[1], np.nan)
            return cls(0, failed, nan, nan, nan, nan)
        return cls(
            values.shape[0],
            failed,
            values.mean(axis=0),
            np.median(values, axis=0),
            np.percentile(values, 95, axis=0),
            values.max(axis=0),
        )


def run_campaign(
    base: TrackingProblem,
    distribution: UncertaintyDistribution,
    controllers: Sequence[str],
    runs: int,
    seed: int = 0,
    *,
    executor: Executor | None = None,
    workers: int | None = None,
    task_size: int | None = None,
    worker_retries: int = 0,
    out: str | Path | None = None,
    overwrite: bool = False,
    resume: bool = False,
    progress: bool = False,
    on_result: Callable[[list[Row]], None] | None = None,
    spec: TrackingSpec | None = None,
) -> CampaignResult:
    """Run a campaign and return (and optionally save) its table.

    Args:
        base: The study every draw perturbs (nominal model, reference, gains,
            timing). Its ``true`` model is replaced by each draw's.
        distribution: What is drawn.
        controllers: Controller keys (see ``CONTROLLER_NAMES``).
        runs: Number of draws; >= 1.
        seed: Seed of all draws.
        executor: Where to run; process pools of ``workers`` when None.
            Pass ``connect_scheduler(address).get_executor()`` for Dask.
        workers: Process-pool size when ``executor`` is None; >= 1
            (``os.cpu_count()`` when None).
        task_size: Draws per task, simulated in one batch; >= 1. When None,
            :data:`TASK_SIZE`, or fewer so that every worker (``workers``,
            or the CPU count with an ``executor``) gets a task. The table is
            the same whatever the size; a larger task is faster per draw and
            loses more to a dead worker.
        worker_retries: How many times a task whose process-pool worker
            died (``kill -9``, the OOM killer) is run again on a fresh pool
            before its draws become failed rows (``worker died: signal
            9``); >= 0. With the default 0, the first death fails the task.
            Tasks the broken pool took down with it are not to blame and
            always run again. Only for the pools ``run_campaign`` makes: a caller's
            ``executor`` retries by its own rules (Dask:
            ``distributed.scheduler.allowed-failures``).
        out: Table to write, ``.csv`` or ``.parquet`` (needs pyarrow). Rows
            are appended as draws finish, flushed to disk each time, to the
            sidecar ``<out>.partial.csv``; ``out`` is not touched until the
            end, or an interruption, when the sorted table of the finished
            draws replaces it atomically and the sidecar is removed. If no
            draw finished, ``out`` is left as it was.
        overwrite: Replace an existing ``out`` (once a draw has finished)
            and discard a stale sidecar.
        resume: Keep the draws an existing ``out`` and its sidecar (left by
            a crash) hold for every controller and run only the others; the
            result is the table an uninterrupted campaign gives. The stored
            rows' conditions (:func:`study_conditions`: duration, periods,
            integrator, Coulomb sign, delay, divergence speed, gains) must
            be ``base``'s, and their parameters the ones ``seed`` and
            ``distribution`` give. The reference, initial state and models
            are not recorded: resume with the same ones.
        progress: Show a tqdm progress bar.
        on_result: Called with each draw's rows as they arrive.
        spec: Judge every row against it (``verdict``, ``spec_value``,
            ``spec_reason``); ``base.spec`` when None (``for_robot``
            problems carry their design's default spec).

    Returns:
        The sorted table.

    Raises:
        ConfigurationError: On ``runs``, ``workers`` or ``task_size`` < 1,
            ``seed`` < 0, ``worker_retries`` < 0 (or > 0 with an
            ``executor``), an unknown controller, or an
            ``out`` that cannot be written, has another suffix, needs a
            missing pyarrow, exists or has a sidecar (without ``overwrite``
            or ``resume``), or (with ``resume``) holds another campaign, was
            run under other conditions (the condition named, with both
            values) or records none (written before tables held their
            conditions) — all before any run starts.
        CampaignIncomplete: If draws are missing on an ``executor``
            (cancelled, lost with the scheduler, never submitted), after the
            finished rows are saved; ``resume=True`` runs exactly those.
        KeyboardInterrupt: On SIGINT (or from ``on_result``), after the
            workers are ended and the finished rows saved.
        SystemExit: With code 143 on SIGTERM, after the same.
    """
    unknown = [c for c in controllers if c not in CONTROLLER_NAMES]
    if unknown or not controllers or len(set(controllers)) != len(controllers):
        raise ConfigurationError(
            f"controllers must be among {CONTROLLER_NAMES}, each once, "
            f"got {list(controllers)}"
        )
    if workers is not None:
        _whole("workers", workers, 1)
    if task_size is not None:
        _whole("task_size", task_size, 1)
    _whole("worker_retries", worker_retries, 0)
    if executor is not None and worker_retries:
        raise ConfigurationError(
            "worker_retries applies to run_campaign's own process pools, not to "
            "an executor: set its retries there (Dask: "
            "distributed.scheduler.allowed-failures)"
        )
    if out is None and (overwrite or resume):
        raise ConfigurationError("overwrite and resume need an out file")
    if spec is not None:
        base = dataclasses.replace(base, spec=spec)
    controllers = tuple(controllers)
    check_study(base)
    draws = draw_conditions(distribution, base.nominal, runs, seed)
    nv, n_links = base.nominal.nv, len(base.nominal.joint_names)
    columns = campaign_columns(nv, n_links)
    table = None if out is None else open_output(out, columns, overwrite, resume)
    rows: list[Row] = []
    conditions = study_conditions(base, controllers)
    if table is not None:
        try:
            if resume:
                parameters = [draw_parameters(d, distribution) for d in draws]
                rows = finished_rows(table, parameters, conditions, controllers)
            table.start(rows)
        except BaseException:
            table.release()
            raise
    done = {int(str(r["draw"])) for r in rows}
    todo = [d for d in draws if d.index not in done]
    lean = lean_problem(base)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=runs, initial=len(done), unit="draw")

    def accept(task_rows: list[Row]) -> None:
        for draw_rows in _by_draw(task_rows):
            rows.extend(draw_rows)
            if table is not None:
                table.append(draw_rows)
            if bar is not None:
                bar.update()
            if on_result is not None:
                on_result(draw_rows)

    def finish() -> None:
        if bar is not None:
            bar.close()
        order = {name: i for i, name in enumerate(controllers)}
        rows.sort(key=lambda r: (int(str(r["draw"])), order[str(r["controller"])]))
        if table is not None:
            table.finish(rows)

    pool_size = workers or os.cpu_count() or 1
    if task_size is None:
        # every worker gets a task, none more than TASK_SIZE draws
        task_size = max(1, min(TASK_SIZE, -(-len(todo) // pool_size)))
    missing = run_draws(
        functools.partial(run_task, lean, distribution, controllers=controllers),
        tasks_of(todo, task_size),
        functools.partial(rows_of_failure, base, distribution, controllers),
        accept,
        finish,
        executor=executor,
        workers=pool_size,
        worker_retries=worker_retries,
    )
    lost = sum(len(task.draws) for task in missing)
    if lost:
        kept = "" if out is None else f"; the finished draws are in {str(out)!r}"
        raise CampaignIncomplete(
            f"{lost} of {runs} draws are missing: they never ran or their results "
            f"were lost on the executor{kept}; resume=True (--resume) runs them",
            lost,
            runs,
        )
    return CampaignResult(rows, controllers, nv)


def _by_draw(rows: Sequence[Row]) -> list[list[Row]]:
    """A task's rows split by draw, in order."""
    draws: dict[object, list[Row]] = {}
    for row in rows:
        draws.setdefault(row["draw"], []).append(row)
    return list(draws.values())


def read_campaign(
    path: str | Path,
    controllers: Sequence[str] | None = None,
    nv: int | None = None,
) -> CampaignResult:
    """Load a table written by :func:`run_campaign`, with its types.

    Whole-number columns (``draw``, ``diverged_joint``, ``sensor_seed``,
    ``delay``) are ints, text columns (``controller``, ``status``,
    ``message``, ``integrator``, ``coulomb_sign``, ``gains``, ...) str, the
    others (``duration``, ``control_period``, ``physics_step``, the drawn
    parameters and metrics) floats; an empty cell is None (see
    :func:`~robust_ctrl.campaign_table.read_table`).

    Args:
        path: A ``.csv`` or ``.parquet`` table.
        controllers: Controller keys in order; those of the table, in order
            of appearance, when None.
        nv: Degrees of freedom; counted from the per-joint columns when None.

    Returns:
        The table, rows as stored.

    Raises:
        ConfigurationError: If ``path`` has another suffix, lacks a column
            of :func:`campaign_columns`, holds a non-number where a number
            belongs or a row that is no result
            (:func:`~robust_ctrl.campaign_table.check_table`; the file, the
            column and the row named), or (Parquet) pyarrow is missing.
        OSError: If it cannot be read.
    """
    columns, rows = read_table(path)
    counted, n_links = table_shape(columns)
    nv = counted if nv is None else nv
    check_table(path, columns, rows, nv, n_links)
    if controllers is None:
        controllers = list(dict.fromkeys(str(r["controller"]) for r in rows))
    return CampaignResult(rows, tuple(controllers), nv)
