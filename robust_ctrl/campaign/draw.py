"""One draw of a campaign or a search: its conditions, its plant, its runs, its rows.

A :class:`Draw` is one random (or chosen) member of the declared set: the
mass, friction and payload factors, the disturbance, the sensor noise, the
initial error and, where declared, the stiction, motors and armature
(:data:`~robust_ctrl.model.model_data.MODEL_DATA`). :func:`problem_for`
builds its tracking problem from a base study, :func:`run_task` simulates
every controller on a group of draws in one batch and returns their table
rows (a failed run is a row saying so). The
Monte Carlo campaign (:mod:`robust_ctrl.campaign.montecarlo`) and the
worst-case search (:mod:`robust_ctrl.robustness.search`) both run draws
through here.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import threading
import warnings
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from robust_ctrl._validation import FloatArray, at_most
from robust_ctrl.analysis.zoh import check_control_period
from robust_ctrl.campaign.fingerprint import (
    digest,
    gains_fingerprint,
    model_fingerprint,
    reference_fingerprint,
)
from robust_ctrl.campaign.table import (
    ROW_METRICS,
    TABLE_FORMAT,
    Row,
    one_line,
)
from robust_ctrl.caps import MAX_DRAWS, MAX_TASK_SIZE
from robust_ctrl.closed_loop.inputs import instants_of
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.simulation import simulate_many
from robust_ctrl.engine.sensor import Sensor
from robust_ctrl.engine.spec import TrackingSpec, Verdict
from robust_ctrl.errors import (
    CompiledLoopNotice,
    ConfigurationError,
    RunFailed,
    SimulationDiverged,
)
from robust_ctrl.model.disturbance import SinusoidalDisturbance
from robust_ctrl.model.model_data import MODEL_DATA, with_model_data
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import (
    UncertaintyDistribution,
    add_payload,
    scale_links,
    with_friction,
)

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
        stiction: Drawn static friction Fs, shape (nv,), in N m, at least
            this draw's Coulomb level; None when not drawn (Fs follows the
            Coulomb level: :func:`~robust_ctrl.model.model_data.static_following`).
        stribeck_velocity: Drawn Stribeck velocity, shape (nv,), in rad / s;
            None: the model's.
        motor_lag: Drawn motor lag time constant, shape (nv,), in s; None:
            the model's.
        motor_delay: Drawn sub-period motor delay, shape (nv,), in s.
        torque_resolution: Drawn torque resolution, shape (nv,), in N m.
        armature: Drawn armature, shape (nv,), in kg m^2.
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
    stiction: FloatArray | None = None
    stribeck_velocity: FloatArray | None = None
    motor_lag: FloatArray | None = None
    motor_delay: FloatArray | None = None
    torque_resolution: FloatArray | None = None
    armature: FloatArray | None = None

    def model_data(self) -> dict[str, FloatArray]:
        """The drawn :data:`~robust_ctrl.model.model_data.MODEL_DATA`, by name."""
        return {
            name: value
            for name in MODEL_DATA
            if (value := getattr(self, name)) is not None
        }


def drawn_static(
    nominal: FloatArray,
    static: FloatArray,
    coulomb: FloatArray,
    coulomb_abs: FloatArray | None,
) -> FloatArray:
    """A drawn Fs, raised to its draw's Coulomb level where it is below it.

    Args:
        nominal: The nominal robot's Coulomb levels, shape (nv,), in N m.
        static: The Fs drawn, shape (nv,), in N m.
        coulomb: The draw's Coulomb factors, shape (nv,).
        coulomb_abs: Its absolute Coulomb levels (None: drawn as factors).
    """
    level = nominal * coulomb if coulomb_abs is None else coulomb_abs
    return np.maximum(static, level)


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
    require_whole("task_size", size, 1)
    at_most("task_size", size, "MAX_TASK_SIZE", MAX_TASK_SIZE)
    return [Task(tuple(draws[i : i + size])) for i in range(0, len(draws), size)]


def require_whole(name: str, value: object, least: int) -> None:
    """Refuse ``value`` unless it is a whole number >= ``least``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise ConfigurationError(
            f"{name} must be a whole number >= {least}, got {value!r}"
        )


def draw_conditions(
    distribution: UncertaintyDistribution, robot: RobotModel, runs: int, seed: int
) -> list[Draw]:
    """Sample ``runs`` draws from one seed (the same list for the same seed).

    The model data the distribution declares (its ``declared_data``) are
    drawn after every other quantity of a draw, in the order of
    :data:`~robust_ctrl.model.model_data.MODEL_DATA`: a distribution that
    declares none draws the numbers it drew before they existed.

    Raises:
        ConfigurationError: If ``runs`` < 1 or above
            :data:`~robust_ctrl.caps.MAX_DRAWS`, or ``seed`` is not a whole
            number >= 0 (before any draw is made).
    """
    require_whole("runs", runs, 1)
    at_most("runs", runs, "MAX_DRAWS", MAX_DRAWS)
    require_whole("seed", seed, 0)
    rng = np.random.default_rng(seed)
    n_links = len(robot.joint_names)
    nv = robot.nv
    viscous_bounds, coulomb_bounds = distribution.friction_bounds(robot)
    data_bounds = distribution.data_bounds(robot)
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
        payload = float(rng.uniform(0.0, d.payload_mass))
        initial_error = rng.uniform(-d.initial_error, d.initial_error, nv)
        sensor_seed = int(rng.integers(2**31))
        data: dict[str, Any] = {n: rng.uniform(*b) for n, b in data_bounds.items()}
        if "stiction" in data:
            data["stiction"] = drawn_static(
                robot.coulomb, data["stiction"], coulomb, coulomb_abs
            )
        draws.append(
            Draw(
                index=index,
                mass=mass,
                viscous=viscous,
                coulomb=coulomb,
                payload=payload,
                disturbance=disturbance,
                initial_error=initial_error,
                sensor_seed=sensor_seed,
                viscous_abs=viscous_abs,
                coulomb_abs=coulomb_abs,
                **data,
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
        (rad / s), ``inertia_scaling``, ``payload_frame`` ("" for none), then
        per joint each of :data:`~robust_ctrl.model.model_data.MODEL_DATA`
        (``stiction_j`` N m, ``stribeck_velocity_j`` rad / s, ``motor_lag_j``
        s, ``motor_delay_j`` s, ``torque_resolution_j`` N m, ``armature_j``
        kg m^2; None where not drawn: the model's value).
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
        **{
            column: value
            for name in MODEL_DATA
            for column, value in _per_joint(name, getattr(draw, name), nv).items()
        },
    }


def _feasibility(base: TrackingProblem) -> str:
    """Whether the design lets the runs start: what ``closed_loops`` decides."""
    if base.design.infeasibility_error(torque=base.effort_limits) is None:
        return "feasible"
    return "allowed" if base.allow_infeasible else "refused"


def _sensor_fingerprint(sensor: object) -> str:
    """A digest of a sensor model's settings ("" for exact measurement)."""
    if sensor is None:
        return ""
    fields: dict[str, object] = {"kind": type(sensor).__qualname__}
    if dataclasses.is_dataclass(sensor):
        fields |= {f.name: getattr(sensor, f.name) for f in dataclasses.fields(sensor)}
    return gains_fingerprint(fields)


#: Fields of a study and of its run options that are no condition of a
#: campaign row, each with why it cannot change a row's numbers. Every other
#: field is a column of :data:`~robust_ctrl.campaign.table.CONDITION_COLUMNS`
#: (tests/test_resume_conditions.py holds the two lists to the fields).
NOT_CONDITIONS = {
    "true": "replaced by each draw's model (problem_for)",
    "disturbance": "replaced by each draw's (problem_for)",
    "options": "a record of the run options: each of its fields is listed",
    "engine": "the native and Python engines compute the same arithmetic; the "
    "row's own engine column says which ran",
    "threads": "set to 1 for every draw (problem_for); runs are independent",
    "record": "set to metrics for every draw (problem_for)",
    "record_every": "set to 1 for every draw (problem_for)",
    "check_period": "adds a warning to the message at most, never a number",
    "design": "a run reads its gains (the gains column, per law) and its "
    "verdict on the reference (the feasibility column); the rest is what "
    "designed them",
}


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
        for none), ``coulomb_model``, ``effort_limits`` (1 or 0),
        ``feasibility`` (``feasible``; ``allowed``: infeasible, run
        anyway; ``refused``: every run fails),
        ``sensor`` (a digest of the base sensor's settings, "" for none),
        ``reference`` (:func:`reference_fingerprint`), ``initial_state``
        (a digest of q0 and dq0, "" for the reference's), ``model``
        (:func:`model_fingerprint` of the nominal model) and
        ``table_format``. The fields of the study that are none of these
        cannot change a row (:data:`NOT_CONDITIONS`).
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
        "coulomb_model": str(base.coulomb_model),
        "effort_limits": int(base.effort_limits),
        "feasibility": _feasibility(base),
        "sensor": _sensor_fingerprint(options.sensor),
        "reference": reference_fingerprint(base),
        "initial_state": (
            ""
            if base.q0 is None and base.dq0 is None
            else digest(
                "" if base.q0 is None else base.q0, "" if base.dq0 is None else base.dq0
            )
        ),
        "model": model_fingerprint(base.nominal),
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

    The true model is the nominal one scaled by the draw's factors (static
    friction scaled with the Coulomb level), its absolute friction, its
    payload, then its drawn stiction, motors and armature
    (:func:`~robust_ctrl.model.model_data.with_model_data`); what the draw
    leaves out is the nominal's.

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
    true = with_model_data(true, draw.model_data())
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
    :class:`~robust_ctrl.engine.metrics.TrackingMetrics`), the :class:`RunFailed`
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
