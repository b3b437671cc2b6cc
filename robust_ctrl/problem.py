"""A tracking study on any fixed-base Pinocchio robot, in three lines.

robot = RobotModel.from_example_robot_data("ur5")
problem = TrackingProblem.for_robot(robot, true=add_payload(robot, "tool0", 1.0))
log = problem.run("adaptive_additive")
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from robust_ctrl._validation import FloatArray, as_positive
from robust_ctrl.controllers.base import Controller
from robust_ctrl.controllers.factory import CONTROLLER_NAMES, make_controller
from robust_ctrl.friction import CoulombModel, JointFriction
from robust_ctrl.gains import Gains
from robust_ctrl.model import RobotModel
from robust_ctrl.nominal import NominalModel
from robust_ctrl.physics import CoulombSign, Engine, Integrator
from robust_ctrl.plant import Disturbance, Plant
from robust_ctrl.reference import Reference, default_reference
from robust_ctrl.sensor import Sensor
from robust_ctrl.simulation import (
    DEFAULT_COULOMB_SIGN,
    SimulationDiverged,
    SimulationLog,
    largest_stable_period,
    simulate_many,
)

#: Fraction of the estimated stability limit used for the default period.
PERIOD_SAFETY = 0.2
#: Longest default control period, in s (1 kHz, a common servo rate).
MAX_DEFAULT_PERIOD = 1e-3


def _round_down_125(value: float) -> float:
    """Largest number of the form {1, 2, 5} x 10^k not above ``value``."""
    exponent = math.floor(math.log10(value))
    for mantissa in (5.0, 2.0, 1.0):
        candidate = mantissa * 10.0**exponent
        if candidate <= value * (1 + 1e-12):
            return candidate
    return 10.0 ** (exponent - 1) * 5.0


@dataclass(frozen=True)
class TrackingProblem:
    """Nominal model, true plant, reference, gains and timing of one study.

    Build it with :meth:`for_robot`, which fills every default from the robot.

    Attributes:
        nominal: What model-based controllers know.
        true: The robot actually simulated.
        reference: Desired trajectory.
        gains: Gains of every controller.
        duration: Simulated time, in s.
        control_period: Zero-order-hold period, in s.
        physics_step: Integration step, in s.
        integrator: ``"rk4"`` or ``"semi_implicit_euler"``.
        coulomb_sign: See :func:`robust_ctrl.simulation.simulate`.
        coulomb_model: ``"sign"`` or ``"smooth"``, for plant and nominal model.
        effort_limits: Clip torques to the true model's ``effortLimit``.
        q0: Initial configuration (nq,); the reference's when None.
        dq0: Initial velocity (nv,); the reference's when None.
        disturbance: tau_d(t, q, dq), or None.
        sensor: Measurement model, or None for exact measurement.
        engine: Physics engine, ``"auto"``, ``"native"`` or ``"python"``
            (:func:`robust_ctrl.physics.make_physics`).
    """

    nominal: RobotModel
    true: RobotModel
    reference: Reference
    gains: Gains
    duration: float
    control_period: float
    physics_step: float
    integrator: Integrator = "rk4"
    coulomb_sign: CoulombSign = DEFAULT_COULOMB_SIGN
    coulomb_model: CoulombModel = "sign"
    effort_limits: bool = True
    q0: FloatArray | None = None
    dq0: FloatArray | None = None
    disturbance: Disturbance | None = None
    sensor: Sensor | None = None
    engine: Engine = "auto"

    @classmethod
    def for_robot(
        cls,
        nominal: RobotModel,
        true: RobotModel | None = None,
        reference: Reference | None = None,
        gains: Gains | None = None,
        duration: float = 5.0,
        control_period: float | None = None,
        physics_step: float | None = None,
        **options: Any,
    ) -> TrackingProblem:
        """A study with defaults scaled to ``nominal``.

        Args:
            nominal: Nominal robot.
            true: True robot (e.g. from :mod:`robust_ctrl.uncertainty`);
                ``nominal`` when None.
            reference: Trajectory; :func:`default_reference` when None.
            gains: Gains; :meth:`Gains.scaled_to` the nominal robot when None.
            duration: Simulated time, in s; > 0.
            control_period: In s; when None, a fifth of the estimated
                zero-order-hold stability limit of the stiffest controller,
                rounded down to 1-2-5 and capped at 1 ms.
            physics_step: In s; ``control_period`` when None.
            **options: Other fields (integrator, coulomb_sign, ...).

        Returns:
            The problem.

        Raises:
            ValueError: If ``true`` does not have the nominal model's joints.
        """
        true = nominal if true is None else true
        if (true.nq, true.nv, true.dof_names) != (
            nominal.nq,
            nominal.nv,
            nominal.dof_names,
        ):
            raise ValueError(
                f"true model joints {true.dof_names} differ from the nominal "
                f"model's {nominal.dof_names}"
            )
        reference = default_reference(nominal.model) if reference is None else reference
        if (reference.nq, reference.nv) != (nominal.nq, nominal.nv):
            raise ValueError(
                f"reference has (nq, nv) = ({reference.nq}, {reference.nv}); the "
                f"model has ({nominal.nq}, {nominal.nv})"
            )
        gains = Gains.scaled_to(nominal, reference) if gains is None else gains
        problem = cls(
            nominal,
            true,
            reference,
            gains,
            as_positive("duration", duration),
            control_period or MAX_DEFAULT_PERIOD,
            physics_step or control_period or MAX_DEFAULT_PERIOD,
            **options,
        )
        if control_period is None:
            period = problem.recommended_period()
            problem = dataclasses.replace(
                problem, control_period=period, physics_step=physics_step or period
            )
        return problem

    def plant(self) -> Plant:
        """The true robot as a plant (ABA, friction, disturbance, limits).

        A joint whose ``effortLimit`` is 0 (unknown in its URDF) is unlimited.
        """
        limits = np.where(self.true.effort_limit > 0.0, self.true.effort_limit, np.inf)
        use_limits = self.effort_limits and bool(np.any(np.isfinite(limits)))
        return Plant.from_model(
            self.true,
            self.coulomb_model,
            self.disturbance,
            limits if use_limits else None,
        )

    def nominal_model(self) -> NominalModel:
        """The nominal model handed to model-based controllers."""
        return NominalModel(
            self.nominal, JointFriction.from_model(self.nominal, self.coulomb_model)
        )

    def controller(self, name: str) -> Controller:
        """A fresh controller by key (see ``CONTROLLER_NAMES``)."""
        return make_controller(name, self.nominal_model(), self.gains)

    def recommended_period(self, names: tuple[str, ...] = CONTROLLER_NAMES) -> float:
        """:data:`PERIOD_SAFETY` times the smallest stability limit over ``names``."""
        plant = self.plant()
        times = np.linspace(0.0, 2.0 * np.pi, 12)
        limit = min(
            largest_stable_period(plant, self.controller(n), self.reference, times)
            for n in names
        )
        return min(MAX_DEFAULT_PERIOD, _round_down_125(PERIOD_SAFETY * limit))

    def run_many(
        self, controllers: Sequence[str | Controller]
    ) -> list[SimulationLog | SimulationDiverged]:
        """Simulate several controllers in lockstep on the true plant.

        Same numbers as :meth:`run` for each, with one batched physics.

        Returns:
            Per controller its log, or the :class:`SimulationDiverged` that
            ended it.
        """
        laws = [self.controller(c) if isinstance(c, str) else c for c in controllers]
        return simulate_many(
            self.plant(),
            laws,
            self.reference,
            self.duration,
            q0=self.q0,
            dq0=self.dq0,
            control_period=self.control_period,
            physics_step=self.physics_step,
            integrator=self.integrator,
            coulomb_sign=self.coulomb_sign,
            sensor=self.sensor,
            engine=self.engine,
        )

    def run(self, controller: str | Controller) -> SimulationLog:
        """Simulate one controller (by key or instance) on the true plant.

        Raises:
            SimulationDiverged: If the run diverges.
        """
        (outcome,) = self.run_many([controller])
        if isinstance(outcome, SimulationDiverged):
            raise outcome
        return outcome
