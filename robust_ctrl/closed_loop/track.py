"""The tracking benchmark of one arm: each law's measured error beside its design.

What ``robust-ctrl track`` prints: every chosen law of a
:class:`~robust_ctrl.closed_loop.problem.TrackingProblem` run on its true
plant (all in one batch, metrics only), per joint its settled error, the
fraction of the time at an effort limit, the torque's total variation
(chattering) and its energy, and, for a law whose design predicts its
settled error, that prediction beside the measured value. When the
reference is a :class:`~robust_ctrl.reference.TaskSpaceReference`, the runs
are recorded in full and each law's settled task-space error (the frame's
distance from its path, in mm) is printed beside the joint errors.

The task-space errors of any recorded run live here too, where a log and a
reference meet: :func:`task_space_error` (the frame's distance from where
the reference puts it, per instant) and :func:`settled_task_error` (the
largest distance from its path once settled).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal, cast

import numpy as np
import pinocchio as pin

from robust_ctrl._validation import FloatArray, check_type
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.registry import Parameters, label
from robust_ctrl.controllers.smc import predicted_error
from robust_ctrl.design.basis import DesignBasis
from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.engine.metrics import TrackingMetrics, settle_time_of, settled
from robust_ctrl.errors import ConfigurationError, RunFailed
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import (
    UncertaintyDistribution,
    add_payload,
    scale_links,
    with_friction,
)
from robust_ctrl.model.units import dof_units
from robust_ctrl.reference.frame_task import frame_positions
from robust_ctrl.reference.task_space import TaskSpaceReference

#: Which member of the declared set is the true arm: the heaviest (every
#: link's mass at 1 + m, friction at its upper bound, 1 + f or the absolute
#: HI, the full payload: the paper's benchmark is the SCARA at +15 %), the
#: lightest (1 - m, friction at its lower bound, no payload), or the
#: nominal arm itself.
TrueArm = Literal["heavy", "light", "nominal"]
TRUE_ARMS: tuple[TrueArm, ...] = ("heavy", "light", "nominal")

#: Laws whose design predicts the settled error, with the prediction: SMC
#: with a boundary layer (sgn chatters instead of settling in a layer).
PREDICTIONS: dict[str, Callable[[DesignBasis, Parameters], FloatArray]] = {
    "smc_sat": predicted_error,
}


@dataclass(frozen=True)
class TrackRun:
    """One law's run.

    Attributes:
        name: Controller key.
        metrics: Its metrics, None if the run failed.
        failure: Why it failed, or "".
        predicted: The design's predicted settled |e| per joint, (nv,), in
            rad (m), or None for a law whose design predicts none.
        task_error: The frame's largest distance from its path once
            settled (:func:`settled_task_error`), in m;
            None for a joint-space reference or a failed run.
    """

    name: str
    metrics: TrackingMetrics | None
    failure: str
    predicted: FloatArray | None
    task_error: float | None = None


@dataclass(frozen=True)
class TrackResult:
    """The runs of :func:`run_track`.

    Attributes:
        problem: What ran.
        runs: One per law, in the order asked.
        seconds: Wall time of the batch, in s.
    """

    problem: TrackingProblem
    runs: tuple[TrackRun, ...]
    seconds: float


def declared_member(
    nominal: RobotModel, uncertainty: UncertaintyDistribution, which: TrueArm
) -> RobotModel:
    """A vertex of the declared set (or its centre) as a true arm.

    Args:
        nominal: The nominal arm.
        uncertainty: The declared set: mass half-width, friction (relative
            or absolute bounds), its inertia reading, the payload on its
            frame.
        which: See :data:`TrueArm`.

    Returns:
        The arm (``nominal`` itself for ``"nominal"``).

    Raises:
        ConfigurationError: If ``which`` is not one of :data:`TRUE_ARMS`.
    """
    if which not in TRUE_ARMS:
        raise ConfigurationError(
            f"true arm must be one of {', '.join(TRUE_ARMS)}, got {which!r}"
        )
    if which == "nominal":
        return nominal
    sign = 1.0 if which == "heavy" else -1.0
    u = uncertainty
    end = 1 if which == "heavy" else 0
    viscous, coulomb = u.friction_bounds(nominal)
    arm = scale_links(
        nominal,
        mass=np.full(len(nominal.joint_names), 1.0 + sign * u.mass),
        inertia_scaling=u.inertia_scaling,
    )
    arm = with_friction(arm, viscous[end], coulomb[end])
    if which == "heavy" and u.payload_frame is not None and u.payload_mass > 0.0:
        arm = add_payload(arm, u.payload_frame, u.payload_mass)
    return arm


def run_track(problem: TrackingProblem, controllers: Sequence[str]) -> TrackResult:
    """Run ``controllers`` on ``problem``'s true plant, in one batch.

    Args:
        problem: The study (gains as designed or given).
        controllers: Controller keys.

    Returns:
        The runs: metrics only, and the task-space error when the reference
        is a :class:`TaskSpaceReference` (whose runs are recorded in full:
        the error needs q(t)).

    Raises:
        InfeasibleReferenceError: If the problem refuses its reference.
    """
    reference = problem.reference
    task = reference if isinstance(reference, TaskSpaceReference) else None
    start = time.perf_counter()
    outcomes = problem.run_many(
        list(controllers), record="metrics" if task is None else "full"
    )
    seconds = time.perf_counter() - start
    runs = []
    for name, outcome in zip(controllers, outcomes, strict=True):
        prediction = PREDICTIONS.get(name)
        predicted = (
            None
            if prediction is None
            else prediction(problem.design.basis, problem.design.parameters(name))
        )
        if isinstance(outcome, RunFailed):
            runs.append(TrackRun(name, None, str(outcome), predicted))
        else:
            # a task-space reference's runs are recorded in full (above)
            log = cast(SimulationLog, outcome)
            error = None if task is None else settled_task_error(task, log)
            runs.append(TrackRun(name, outcome.metrics, "", predicted, error))
    return TrackResult(problem, tuple(runs), seconds)


def settled_task_error(reference: TaskSpaceReference, log: SimulationLog) -> float:
    """Largest distance of the frame from its path once settled, in m.

    The task-space twin of ``log.metrics().settled_max_error`` (rad per
    joint): the same settle time (the log's, or half the run).

    Args:
        reference: The task-space reference the run tracked.
        log: A recorded run of ``reference`` (``record="full"``).

    Raises:
        TypeError: If ``reference`` or ``log`` is not of its type.
    """
    check_type(
        "reference", reference, TaskSpaceReference, "robust_ctrl.TaskSpaceReference"
    )
    check_type("log", log, SimulationLog, "robust_ctrl.SimulationLog")
    after = settled(log.t, settle_time_of(log.t_end, log.settle_time))
    return float(np.max(reference.task_error(log.t[after], log.q[after])))


def task_space_error(log: SimulationLog, robot: RobotModel, frame: str) -> FloatArray:
    """Distance between the frame where the arm is and where the reference puts it.

    ``|p(q(t)) - p(q_d(t))|`` over a recorded run, from forward kinematics
    of the logged and the reference configurations.

    Args:
        log: A recorded run (``record="full"``).
        robot: The robot the reference is for (the nominal model: the
            kinematics is not uncertain).
        frame: Name of the frame.

    Returns:
        The error, shape (T,), in m.

    Raises:
        ConfigurationError: If the frame does not exist or the log's
            configurations do not fit the robot.
    """
    actual = frame_positions(robot, frame, log.q)
    desired = frame_positions(robot, frame, log.q_ref)
    return np.linalg.norm(actual - desired, axis=1)


#: Width of a row's title.
TITLE = 26


def _cells(values: FloatArray, width: int) -> str:
    return "".join(f"{v:>{width}.4g}" for v in values)


def format_track(result: TrackResult) -> str:
    """The runs as text: a block per law, a column per joint (no timing).

    Args:
        result: What :func:`run_track` returned.
    """
    problem = result.problem
    robot = problem.nominal
    names = robot.dof_names
    units = dof_units(robot.model)
    width = max(11, *(len(n) + 2 for n in names))
    settle = problem.options.settle_time_of(problem.duration)
    options = problem.options
    if options.auto_step:
        q_tol, dq_tol = options.step_tolerance
        step = (
            f"physics step auto (Dormand-Prince 5(4), error <= {q_tol:g} rad and "
            f"{dq_tol:g} rad/s per period)"
        )
    else:
        step = f"physics step {problem.physics_step:g} s ({problem.integrator})"
    lines = [
        f"Tracking on {robot.name!r}: {problem.duration:g} s, control period "
        f"{problem.control_period:g} s, {step}",
        f"  true arm: {pin.computeTotalMass(problem.true.model):.4g} kg moving "
        f"(nominal {pin.computeTotalMass(robot.model):.4g} kg); the laws are "
        "designed for the nominal arm and the declared set",
    ]
    task = problem.reference
    if isinstance(task, TaskSpaceReference):
        lines.append(
            f"  reference: frame {task.task.frame!r} on a {task.path.describe()}, "
            "by inverse kinematics"
        )
    lines.append(f"  {'':<{TITLE}}" + "".join(f"{n:>{width}}" for n in names))
    position = " or ".join(dict.fromkeys(u.position for u in units))
    effort = " or ".join(dict.fromkeys(u.effort for u in units))
    rows: list[tuple[str, str, Callable[[TrackingMetrics], FloatArray]]] = [
        (
            f"settled |e| (t >= {settle:g} s)",
            position,
            lambda m: m.settled_max_error,
        ),
        ("saturation", "fraction", lambda m: m.saturation),
        ("TV of tau", effort, lambda m: m.tv),
        ("energy", f"({effort})^2 s", lambda m: m.energy),
    ]
    for run in result.runs:
        lines.append(f"{label(run.name)} [{run.name}]")
        if run.metrics is None:
            lines.append(f"  failed: {run.failure}")
            continue
        for k, (title, unit, read) in enumerate(rows):
            lines.append(
                f"  {title:<{TITLE}}{_cells(read(run.metrics), width)}  {unit}"
            )
            if k == 0 and run.task_error is not None:
                # one distance of the frame, under the joints' settled errors
                lines.append(
                    f"  {'settled task |e|':<{TITLE}}"
                    f"{_cells(np.array([1e3 * run.task_error]), width)}  mm, "
                    "the frame from its path"
                )
        if run.predicted is not None:
            lines.append(
                f"  {'predicted |e|':<{TITLE}}{_cells(run.predicted, width)}  "
                f"{position}, the design's bound inside the layer"
            )
    lines.append(
        "  (energy: int tau^2 dt per joint; saturation: fraction of the time at "
        "an effort limit)"
    )
    return "\n".join(lines)


def _finite(values: Any) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in np.atleast_1d(values)]


def track_to_json(result: TrackResult) -> dict[str, Any]:
    """The runs as plain data (NaN and inf as null).

    Errors in SI units, as printed but for the task-space error: each run's
    ``settled_task_error`` in m (null for a joint-space reference), beside
    the reference's ``task_frame`` and ``task_path``.

    Args:
        result: What :func:`run_track` returned.
    """
    problem = result.problem
    reference = problem.reference
    task = reference if isinstance(reference, TaskSpaceReference) else None
    runs = {}
    for run in result.runs:
        entry: dict[str, Any] = {"label": label(run.name), "failure": run.failure}
        if run.metrics is not None:
            m = run.metrics
            entry.update(
                settled_max_error=_finite(m.settled_max_error),
                saturation=_finite(m.saturation),
                tv=_finite(m.tv),
                energy=_finite(m.energy),
                iae=_finite(m.iae),
                max_error=_finite(m.max_error),
            )
        entry["predicted_error"] = (
            None if run.predicted is None else _finite(run.predicted)
        )
        entry["settled_task_error"] = (
            None if run.task_error is None else _finite(run.task_error)[0]
        )
        runs[run.name] = entry
    return {
        "robot": problem.nominal.name,
        "dof_names": problem.nominal.dof_names,
        "duration": problem.duration,
        "control_period": problem.control_period,
        "physics_step": "auto" if problem.options.auto_step else problem.physics_step,
        "step_tolerance": (
            list(problem.options.step_tolerance) if problem.options.auto_step else None
        ),
        "settle_time": problem.options.settle_time_of(problem.duration),
        "task_frame": None if task is None else task.task.frame,
        "task_path": None if task is None else task.path.describe(),
        "wall_time": result.seconds,
        "runs": runs,
    }
