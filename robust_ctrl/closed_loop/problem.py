"""A tracking study on any fixed-base Pinocchio robot, in three lines.

robot = RobotModel.from_example_robot_data("ur5").with_armature(0.05)
problem = TrackingProblem.for_robot(robot, true=add_payload(robot, "tool0", 1.0))
log = problem.run("adaptive_additive")
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from robust_ctrl._validation import FloatArray, as_positive, check_type
from robust_ctrl.analysis.feasibility import with_proposal
from robust_ctrl.analysis.report import DesignReport
from robust_ctrl.closed_loop.batch import Outcome
from robust_ctrl.closed_loop.inputs import instants_of
from robust_ctrl.closed_loop.online import OnlineController
from robust_ctrl.closed_loop.simulation import simulate_many
from robust_ctrl.controllers.base import Controller
from robust_ctrl.controllers.registry import (
    Parameters,
    controller_names,
    registration,
)
from robust_ctrl.design.basis import DEFAULT_BANDWIDTH, DesignBasis
from robust_ctrl.engine.log import RunSummary, SimulationLog
from robust_ctrl.engine.options import CarriesRunOptions, RunOptions
from robust_ctrl.engine.spec import TrackingSpec, Verdict
from robust_ctrl.errors import (
    ArgumentTypeError,
    ConfigurationError,
    ControlPeriodWarning,
    DesignNotice,
    RunFailed,
)
from robust_ctrl.model.friction import CoulombModel, JointFriction
from robust_ctrl.model.nominal import NominalModel
from robust_ctrl.model.plant import Disturbance, Plant, actuator_limits
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.reference.base import Reference
from robust_ctrl.reference.poses import default_reference
from robust_ctrl.reference.task_space import HORIZON_SLACK

#: Control period when none is given, in s: 1 kHz, the servo rate of most
#: industrial and collaborative arms (0.5-1 kHz).
DEFAULT_CONTROL_PERIOD = 1e-3
#: Shortest control period taken without a warning, in s (10 kHz): faster
#: than real joint servo loops, so results there would not transfer.
SHORTEST_REALISTIC_PERIOD = 1e-4


@dataclass(frozen=True, init=False)
class TrackingProblem(CarriesRunOptions):
    """Nominal model, true plant, reference, designed gains and run options of a study.

    Build it with :meth:`for_robot`, which designs every controller from the
    nominal model, the declared uncertainty and the control rate.

    Attributes:
        nominal: What model-based controllers (and the design) know.
        true: The robot actually simulated; nothing else reads it.
        reference: Desired trajectory.
        design: Every controller's gains and the checks behind them
            (``print(problem.design)``).
        duration: Simulated time, in s.
        options: How runs are simulated (:class:`RunOptions`: periods,
            integrator, Coulomb sign, engine, sensor, recording, ...); its
            fields also read as attributes (``problem.control_period``).
        coulomb_model: ``"sign"`` or ``"smooth"``, for plant and nominal model.
        effort_limits: Clip torques to the true model's ``effortLimit``; a
            reference that needs more than a limit is then refused by
            :meth:`run` (:class:`~robust_ctrl.errors.InfeasibleReferenceError`).
        q0: Initial configuration (nq,); the reference's when None.
        dq0: Initial velocity (nv,); the reference's when None.
        disturbance: tau_d(t, q, dq), or None.
        allow_infeasible: Run even when the reference needs more torque than
            the effort limits allow (to study saturation), or leaves the
            joints' position or velocity limits.
        spec: What a run must achieve (:class:`~robust_ctrl.engine.spec.TrackingSpec`),
            judged by :meth:`verdict`; ``for_robot`` gives
            ``design.default_spec()`` when none is given. Its settle time,
            when it states one, is the runs' ``settle_time``.

    Besides these, the constructor (and so ``dataclasses.replace``) takes any
    :class:`RunOptions` field by name, e.g. ``replace(problem, sensor=s)``,
    and folds it into ``options``.
    """

    nominal: RobotModel
    true: RobotModel
    reference: Reference
    design: DesignReport
    duration: float
    options: RunOptions
    coulomb_model: CoulombModel
    effort_limits: bool
    q0: FloatArray | None
    dq0: FloatArray | None
    disturbance: Disturbance | None
    allow_infeasible: bool
    spec: TrackingSpec | None

    def __init__(
        self,
        nominal: RobotModel,
        true: RobotModel,
        reference: Reference,
        design: DesignReport,
        duration: float,
        options: RunOptions | None = None,
        *,
        coulomb_model: CoulombModel = "sign",
        effort_limits: bool = True,
        q0: FloatArray | None = None,
        dq0: FloatArray | None = None,
        disturbance: Disturbance | None = None,
        allow_infeasible: bool = False,
        spec: TrackingSpec | None = None,
        **run_options: Any,
    ) -> None:
        """See the class; ``run_options`` are :class:`RunOptions` fields.

        Raises:
            ConfigurationError: On an unknown or out-of-range run option.
        """
        check_type(
            "spec", spec, TrackingSpec, "robust_ctrl.TrackingSpec", optional=True
        )
        run = (RunOptions() if options is None else options).replace(**run_options)
        if spec is not None and spec.settle_time is not None:
            run = run.replace(settle_time=spec.settle_time)
        fields = {
            "nominal": nominal,
            "true": true,
            "reference": reference,
            "design": design,
            "duration": duration,
            "options": run,
            "coulomb_model": coulomb_model,
            "effort_limits": effort_limits,
            "q0": q0,
            "dq0": dq0,
            "disturbance": disturbance,
            "allow_infeasible": allow_infeasible,
            "spec": spec,
        }
        for name, value in fields.items():
            object.__setattr__(self, name, value)
        _check_horizon(reference, duration)
        designed_for = design.basis.control_period
        period = self.options.control_period
        if design.for_the_rate and abs(period - designed_for) > 1e-9 * designed_for:
            # designed gains and their ZOH budget hold for the period they
            # were sized at; another period needs another design
            raise ConfigurationError(
                f"control_period ({period:g} s) is not the one the design was "
                f"made for ({designed_for:g} s): design again, e.g. "
                f"TrackingProblem.for_robot(..., control_period={period:g})"
            )

    @classmethod
    def for_robot(
        cls,
        nominal: RobotModel,
        true: RobotModel | None = None,
        reference: Reference | None = None,
        *,
        uncertainty: UncertaintyDistribution | None = None,
        control_period: float | None = None,
        bandwidth: float = DEFAULT_BANDWIDTH,
        duration: float = 5.0,
        physics_step: float | Literal["auto"] | None = "auto",
        parameters: Mapping[str, Parameters] | None = None,
        controllers: Sequence[str] | None = None,
        options: RunOptions | None = None,
        **fields: Any,
    ) -> TrackingProblem:
        """A study whose gains are designed from what a user knows.

        The design reads the nominal model (armature included), the declared
        ``uncertainty``, the reference and the control rate — never ``true``.

        Args:
            nominal: Nominal robot.
            true: True robot (e.g. from :mod:`robust_ctrl.model.uncertainty`);
                ``nominal`` when None.
            reference: Trajectory; :func:`default_reference` when None.
            uncertainty: The declared uncertainty set the gains must hold
                (:class:`UncertaintyDistribution`: mass, friction, payload on
                a frame, disturbance); +-15 % mass and friction when None.
            control_period: Zero-order-hold period, in s; > 0. When None,
                :data:`DEFAULT_CONTROL_PERIOD` with a :class:`DesignNotice`
                saying so. Below :data:`SHORTEST_REALISTIC_PERIOD` it warns.
            bandwidth: Closed-loop bandwidth of the design, in rad / s; > 0.
            duration: Simulated time, in s; > 0.
            physics_step: ``"auto"`` (the default): each run chooses its
                substeps per control period to meet the options'
                ``step_tolerance`` (:mod:`robust_ctrl.engine.auto_step`); a step in
                s; or None for the design's fixed step, a whole divisor of
                the period that resolves the plant (at most 1e-4 s), which
                ``"auto"`` also stands for when the integrator asked for is
                ``"semi_implicit_euler"`` or the Coulomb sign ``"per_stage"``
                (fixed-step choices).
            parameters: Per controller key, parameters that replace the
                designed ones (e.g. ``{"smc_sat": {"k": 20.0}}``).
            controllers: Keys to design; every key registered when the call is
                made when None.
            options: Run options; their control period and physics step are
                replaced by the two above (:class:`RunOptions` when None).
            **fields: Other fields of the problem (q0, coulomb_model, ...) or
                run options by name (integrator, coulomb_sign, sensor, ...).

        Returns:
            The problem.

        Raises:
            TypeError: If ``nominal``, ``true``, ``reference``,
                ``uncertainty`` or ``options`` is not of its type.
            ValueError: If ``true`` does not have the nominal model's joints,
                the reference does not fit, ``nominal`` has no moving
                joint, ``controllers`` is empty, the
                duration is shorter than one control period, or an argument
                is out of range.

        Warns:
            DesignNotice: When the control period was chosen for you.
            ControlPeriodWarning: For a period below 1e-4 s.
            DesignWarning: For joints whose bandwidth the rate cannot hold
                and references that need more torque than a limit allows.
        """
        check_type("nominal", nominal, RobotModel, "robust_ctrl.RobotModel")
        check_type(
            "true", true, RobotModel, "robust_ctrl.RobotModel or None", optional=True
        )
        check_type(
            "reference", reference, Reference, "Reference or None", optional=True
        )
        check_type(
            "uncertainty",
            uncertainty,
            UncertaintyDistribution,
            "robust_ctrl.model.UncertaintyDistribution or None",
            optional=True,
        )
        check_type(
            "options",
            options,
            RunOptions,
            "robust_ctrl.RunOptions or None",
            optional=True,
        )
        if controllers is None:
            controllers = controller_names()
        if isinstance(controllers, str) or not isinstance(controllers, Sequence):
            raise ArgumentTypeError(
                f"controllers must be a sequence of controller keys, got "
                f"{controllers!r}"
            )
        if nominal.nv == 0:
            raise ConfigurationError(
                f"nominal {nominal.name!r} has no moving joint (nv = 0): "
                "nothing to control"
            )
        if not controllers:
            raise ConfigurationError(
                "controllers must hold at least one controller key, among "
                f"{controller_names()}"
            )
        check_type("parameters", parameters, Mapping, "mapping", optional=True)
        for name, replaced in (parameters or {}).items():
            check_type(f"parameters[{name!r}]", replaced, Mapping, "mapping of gains")
        true = nominal if true is None else true
        if (true.nq, true.nv, true.dof_names) != (
            nominal.nq,
            nominal.nv,
            nominal.dof_names,
        ):
            raise ConfigurationError(
                f"true model joints {true.dof_names} differ from the nominal "
                f"model's {nominal.dof_names}"
            )
        reference = default_reference(nominal.model) if reference is None else reference
        if (reference.nq, reference.nv) != (nominal.nq, nominal.nv):
            raise ConfigurationError(
                f"reference has (nq, nv) = ({reference.nq}, {reference.nv}); the "
                f"model has ({nominal.nq}, {nominal.nv})"
            )
        duration = as_positive("duration", duration)
        # before the design, which samples the reference over the duration
        _check_horizon(reference, duration)
        if control_period is None:
            control_period = DEFAULT_CONTROL_PERIOD
            warnings.warn(
                f"control_period not given: designing for {control_period:g} s "
                f"({1.0 / control_period:g} Hz, a common servo rate); pass "
                "control_period= to choose",
                DesignNotice,
                stacklevel=2,
            )
        control_period = as_positive("control_period", control_period)
        if control_period < SHORTEST_REALISTIC_PERIOD:
            warnings.warn(
                f"control_period = {control_period:g} s is below "
                f"{SHORTEST_REALISTIC_PERIOD:g} s ({1 / SHORTEST_REALISTIC_PERIOD:g}"
                " Hz): faster than real joint servo loops, so what it shows may "
                "not transfer to the arm",
                ControlPeriodWarning,
                stacklevel=2,
            )
        # before the design (a second or more): a run shorter than one period
        # would be refused by every simulation of the problem
        instants_of(duration, control_period)
        basis = DesignBasis.build(
            nominal,
            reference,
            UncertaintyDistribution() if uncertainty is None else uncertainty,
            control_period,
            bandwidth,
            duration,
        )
        design = DesignReport.design(basis, controllers)
        for name, replaced in (parameters or {}).items():
            design = design.replace(name, **replaced)
        base = RunOptions() if options is None else options
        fixed_only = (
            fields.get("integrator", base.integrator) != "rk4"
            or fields.get("coulomb_sign", base.coulomb_sign) != "per_step"
        )
        if physics_step is None or (physics_step == "auto" and fixed_only):
            # a fixed-step integrator (or sign per stage) asked for by name
            # takes the design's fixed step
            physics_step = design.physics_step
        run_options = base.replace(
            control_period=control_period, physics_step=physics_step
        )
        design = design.with_step(
            run_options.physics_step or run_options.step, run_options.step_tolerance
        )
        fields.setdefault("spec", design.default_spec())
        return cls(nominal, true, reference, design, duration, run_options, **fields)

    def plant(self) -> Plant:
        """The true robot as a plant (ABA, friction, disturbance, limits).

        A joint whose ``effortLimit`` is 0 (unknown in its URDF) is unlimited.
        """
        return Plant.from_model(
            self.true,
            self.coulomb_model,
            self.disturbance,
            actuator_limits(self.true) if self.effort_limits else None,
        )

    def nominal_model(self) -> NominalModel:
        """The nominal model handed to model-based controllers."""
        return NominalModel(
            self.nominal, JointFriction.from_model(self.nominal, self.coulomb_model)
        )

    def controller(self, name: str) -> Controller:
        """A fresh controller by key (see ``controller_names()``), designed gains."""
        entry = registration(name)
        return entry.build(self.nominal_model(), self.design.parameters(name))

    def closed_loops(
        self, controllers: Sequence[str | Controller]
    ) -> tuple[Plant, list[Controller]]:
        """The true plant and the laws of runs of ``controllers``, checked.

        What :meth:`run_many` simulates; for batching the runs of several
        problems (e.g. a campaign's draws) in one
        :func:`~robust_ctrl.closed_loop.simulation.simulate_many`.

        Args:
            controllers: Keys (fresh laws, designed gains) or instances.

        Raises:
            InfeasibleReferenceError: If effort limits apply and the reference
                needs more torque than one allows, or it leaves a position or
                velocity limit (unless ``allow_infeasible``); for a sinusoid,
                with a centre pose that fits in ``proposed_center`` (see
                :mod:`robust_ctrl.analysis.feasibility`) when one is found.
        """
        error = self.design.infeasibility_error(torque=self.effort_limits)
        if error is not None and not self.allow_infeasible:
            raise with_proposal(
                error, self.design.basis, self.reference, self.effort_limits
            )
        laws = [self.controller(c) if isinstance(c, str) else c for c in controllers]
        return self.plant(), laws

    def online(
        self, controller: str | Controller, *, clip: bool = True, **options: Any
    ) -> OnlineController:
        """A controller of this problem for a loop of one's own (a robot, MuJoCo).

        At this problem's control period, it clips the torque to the true
        robot's effort limits (its URDF's ``effortLimit``, on the joints
        where it is > 0) by default, whatever ``effort_limits`` says: a
        torque beyond an actuator's limit is never handed to an arm, the
        paper's scenario (run without limits) included. Driven at the
        instants of :meth:`run` with its states it returns that run's
        torques bit for bit wherever they are within the limits (everywhere
        when ``effort_limits`` is set, since the run clipped them the same
        way); ``clip=False`` returns the law's torques unclipped, so that a
        run without ``effort_limits`` is replayed bit for bit. The loop's own
        sensor replaces ``sensor`` and ``delay``, which it does not apply.

        Args:
            controller: A key (a fresh law, designed gains) or an instance.
            clip: Clip to the true robot's effort limits (default); False
                for the law's own torque.
            **options: ``max_step`` or ``on_stall`` of
                :class:`OnlineController`.

        Returns:
            The online controller.

        Raises:
            InfeasibleReferenceError: If effort limits apply and the reference
                needs more torque than one allows (unless ``allow_infeasible``).
        """
        _, (law,) = self.closed_loops([controller])
        return OnlineController(
            law,
            self.reference,
            self.true,
            control_period=self.control_period,
            clip=clip,
            **options,
        )

    def run_many(
        self, controllers: Sequence[str | Controller], **overrides: Any
    ) -> list[Outcome]:
        """Simulate several controllers in lockstep on the true plant.

        Same numbers as :meth:`run` for each, with one batched physics.

        Args:
            controllers: Keys (see ``controller_names()``) or instances.
            **overrides: :class:`RunOptions` fields replacing this problem's
                for these runs (e.g. ``record="metrics"``).

        Returns:
            Per controller its log (or :class:`RunSummary` with
            ``record="metrics"``), or the failure that ended it.

        Raises:
            InfeasibleReferenceError: If effort limits apply and the reference
                needs more torque than one allows (unless ``allow_infeasible``).
            ConfigurationError: On an unknown or out-of-range option, or a
                duration that is not a whole number of control periods.
        """
        plant, laws = self.closed_loops(controllers)
        return simulate_many(
            plant,
            laws,
            self.reference,
            self.duration,
            q0=self.q0,
            dq0=self.dq0,
            options=self.options.replace(**overrides),
        )

    def verdict(self, outcome: Outcome, spec: TrackingSpec | None = None) -> Verdict:
        """Judge a run of this problem against ``spec`` (this problem's when None).

        Args:
            outcome: What :meth:`run` returned or :meth:`run_many` gave.
            spec: The spec; the problem's own when None.

        Raises:
            ConfigurationError: If there is no spec, or the run's settled
                error was measured from another settle time than the spec's.
        """
        spec = self.spec if spec is None else spec
        if spec is None:
            raise ConfigurationError(
                "this problem has no spec: pass spec=TrackingSpec(...)"
            )
        metrics = outcome if isinstance(outcome, RunFailed) else outcome.metrics
        return spec.verdict(metrics, self.nominal.dof_names)

    def run(
        self, controller: str | Controller, **overrides: Any
    ) -> SimulationLog | RunSummary:
        """Simulate one controller (by key or instance) on the true plant.

        Raises:
            SimulationDiverged: If the run diverges.
            ControllerFailed: If the controller raises.
        """
        (outcome,) = self.run_many([controller], **overrides)
        if isinstance(outcome, RunFailed):
            raise outcome
        return outcome


def _check_horizon(reference: Reference, duration: float) -> None:
    """Refuse a run longer than what its reference was solved over.

    Raises:
        ConfigurationError: Naming both, and how to build the reference.
    """
    horizon = getattr(reference, "horizon", math.inf)
    if horizon < math.inf and float(duration) > horizon * (1.0 + HORIZON_SLACK):
        raise ConfigurationError(
            f"duration ({duration:g} s) is longer than the reference's horizon "
            f"({horizon:g} s), the span it was solved over: build it with "
            f"horizon={duration:g} (or more)"
        )
