"""The one closed-loop simulator: zero-order-hold control, fixed-step physics.

:func:`simulate` runs one closed loop and :func:`simulate_many` a batch of
them in lockstep; both take their options as one validated
:class:`~robust_ctrl.engine.options.RunOptions` (or its field names as
keywords). The batch (:class:`~robust_ctrl.closed_loop.batch.Batch`) walks
the run in chunks of control instants: the physics state, the reference
samples and the controller states live in chunk-sized buffers, and each
run's recorder (:mod:`robust_ctrl.engine.log`) takes every chunk as it
completes, so with ``record="metrics"`` memory does not grow with the
duration.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from robust_ctrl._validation import FloatArray, check_type
from robust_ctrl.closed_loop.batch import Batch, Outcome
from robust_ctrl.controllers.base import (
    Controller,
)
from robust_ctrl.engine.log import (
    RunSummary,
    SimulationLog,
)
from robust_ctrl.engine.options import (
    RunOptions,
)
from robust_ctrl.errors import (
    RunFailed,
)
from robust_ctrl.model.plant import Plant
from robust_ctrl.reference.base import Reference


def simulate(
    plant: Plant,
    controller: Controller,
    reference: Reference,
    duration: float,
    *,
    q0: FloatArray | None = None,
    dq0: FloatArray | None = None,
    options: RunOptions | None = None,
    **overrides: Any,
) -> SimulationLog | RunSummary:
    """Run one closed loop from t = 0 to ``duration``.

    At every control instant the sensor measures the true state, the
    controller computes a torque from the measurement (``delay`` periods old),
    the plant's effort limits clip it, and the torque is held while the
    physics takes ``control_period / physics_step`` fixed steps (or, with
    ``physics_step="auto"``, the substeps its tolerance needs).

    Args:
        plant: The true robot.
        controller: The law under test; :meth:`Controller.reset` is called first.
        reference: Desired trajectory.
        duration: Simulated time, in s: a whole number of control periods
            (see :func:`simulate_many`).
        q0: Initial configuration, shape (nq,); the reference's when None.
        dq0: Initial velocity, shape (nv,); the reference's when None.
        options: How to simulate; :class:`RunOptions` defaults when None.
        **overrides: :class:`RunOptions` fields that replace those of
            ``options`` (e.g. ``control_period=1e-3``).

    Returns:
        The log, or with ``record="metrics"`` the :class:`RunSummary`.

    Raises:
        TypeError: If an argument is not of its type (see
            :func:`simulate_many`).
        ConfigurationError: On inconsistent arguments (sizes, periods,
            durations, names, unknown options, a ``delay`` as long as the run).
        SimulationDiverged: If the state becomes non-finite or faster than
            ``divergence_speed``; carries the time, joint and partial log.
        ControllerFailed: If the controller raised; the exception is its
            ``__cause__`` and it carries the partial log.

    Warns:
        ControlPeriodWarning: If the control period is likely unstable.
    """
    (outcome,) = simulate_many(
        plant,
        [controller],
        reference,
        duration,
        q0=q0,
        dq0=dq0,
        options=options,
        **overrides,
    )
    if isinstance(outcome, RunFailed):
        raise outcome
    return outcome


def simulate_many(
    plant: Plant | Sequence[Plant],
    controllers: Sequence[Controller],
    reference: Reference,
    duration: float,
    *,
    q0: FloatArray | None = None,
    dq0: FloatArray | None = None,
    options: RunOptions | None = None,
    **overrides: Any,
) -> list[Outcome]:
    """Run several controllers, each in its own closed loop, on its plant.

    The runs advance in lockstep: the physics of all of them is one batched
    step (:mod:`robust_ctrl.engine.physics`; natively one call per period for every
    plant, spread over the cores the process may use), and the runs of each law
    compute in one call (:class:`~robust_ctrl.controllers.base.LawBatch`,
    arrays (B, nv); laws without a batch, and subclasses that do not define
    their own, compute run by run). On the native engine (continuous
    joints included) the loop runs compiled between events
    (:func:`robust_ctrl.native.compiled_loop`): every law with a compiled
    twin (the built-in laws, any switching) computes there, a law without
    one (a user's) is called back in Python for its runs only, and sensed
    or delayed runs are measured in Python row by row (numpy's noise, the
    same bits). Each outcome says which engine stepped it and whether its
    law ran compiled (``engine``, ``compiled``); a part that runs in Python
    is said once (:class:`~robust_ctrl.errors.CompiledLoopNotice`), as is
    a batch that ``engine="auto"`` puts on the Python engine (a plant with
    a disturbance callback). Each run is bit for bit what :func:`simulate`
    gives for it alone, on either path (tanh switching: to libm's rounding
    of tanh, within 1e-12). A run that diverges, or whose
    controller raises, stops there and does not disturb the others.

    A ``duration`` that is not a whole number of control periods (relative
    tolerance 1e-9) is refused, not shortened: the error gives the two
    nearest durations that are. So is a run whose full log would not fit
    in the memory available, before anything is allocated.

    Args:
        plant: The true robot of every run, or one per run (a sequence as
            long as ``controllers``, all on the same joints; runs that share
            a plant may pass the same object).
        controllers: One law per run; each is reset first.
        reference: Desired trajectory, shared.
        duration: Simulated time, in s; a whole number >= 1 of control periods.
        q0: Initial configuration, shape (nq,) for every run or (B, nq), one
            per run; the reference's at t = 0 when None.
        dq0: Initial velocity, shape (nv,) or (B, nv); the reference's at
            t = 0 when None.
        options: How to simulate (periods, integrator, sensor, recording, ...);
            :class:`RunOptions` defaults when None.
        **overrides: :class:`RunOptions` fields that replace those of
            ``options``.

    Returns:
        Per controller, its :class:`SimulationLog` (``record="full"``) or
        :class:`RunSummary` (``record="metrics"``), or the
        :class:`SimulationDiverged` or :class:`ControllerFailed` that ended
        it, which carries the log or summary up to the failure.

    Raises:
        TypeError: If ``plant``, a controller, ``reference`` or ``options``
            is not of its type (the message names it).
        ConfigurationError: On inconsistent arguments (sizes, periods,
            durations, names, unknown options, plants on other joints), the
            same controller instance twice in ``controllers`` (the runs
            would share its state), a
            ``delay`` of as many control periods as the run has, sensor
            options that cannot apply to the run, or a full log larger than
            the memory available.

    Warns:
        ControlPeriodWarning: If the control period is likely unstable.
    """
    check_type(
        "options",
        options,
        RunOptions,
        "robust_ctrl.RunOptions or None",
        optional=True,
        hint=" (pass single options as keywords, e.g. delay=1, or "
        "options=RunOptions(delay=1))",
    )
    run_options = (RunOptions() if options is None else options).replace(**overrides)
    return Batch(plant, controllers, reference, duration, q0, dq0, run_options).run()
