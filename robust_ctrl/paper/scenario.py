"""The paper's Section 6 experiment, with every [open] choice as an option.

Reference (eq. 67-70), Table 2's SCARA, 15 % uncertainty on links 1-3,
Section 6's gains, 6 s, IAE (eq. 71); Table 3 for comparison.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, Literal, get_args

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.analysis.report import DesignReport
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.pd_smc import DEFAULT_PD_SMC_GAIN
from robust_ctrl.controllers.registry import controller_names, registration
from robust_ctrl.controllers.section6 import (
    PAPER_DURATION,
    PAPER_GAMMA,
    paper_reference,
)
from robust_ctrl.controllers.smc import DEFAULT_SMC_GAIN
from robust_ctrl.design.basis import DesignBasis
from robust_ctrl.engine.options import CarriesRunOptions, RunOptions
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.friction import CoulombModel
from robust_ctrl.model.uncertainty import (
    PAPER_UNCERTAINTY_LEVEL,
    PAPER_UNCERTAINTY_SIGN,
    UncertaintyDistribution,
    paper_uncertainty,
)
from robust_ctrl.robots.scara import load_scara

# PAPER_DURATION and paper_reference live in controllers/section6.py beside the
# gains, so that a law designed on the paper's scenario (super-twisting) does
# not import this module

InitialState = Literal["on_reference", "at_rest_on_reference", "at_rest_at_zero"]

#: Table 3 of the paper: IAE per link.
TABLE_3 = {
    "proposed": (0.0122, 0.0176, 0.0031, 0.0017),
    "smc": (0.0142, 0.0197, 0.0052, 0.0030),
}
#: The paper does not state the initial state ([open]). Starting on the
#: reference keeps the reaching transient out of the IAE: an initial error of
#: 0.1 rad decaying at gamma = 5 alone costs 0.1 / 5 = 0.02 rad s, more than
#: any entry of Table 3.
DEFAULT_INITIAL_STATE: InitialState = "on_reference"


@dataclass(frozen=True, init=False)
class PaperScenario(CarriesRunOptions):
    """Section 6 under stated conditions.

    Attributes:
        uncertainty_sign: +1 (true arm 15 % heavier and more frictional) or -1.
        uncertainty_level: Relative size of the perturbation.
        initial_state: ``"on_reference"`` (q_d(0), dq_d(0)),
            ``"at_rest_on_reference"`` (q_d(0), 0) or ``"at_rest_at_zero"``.
        duration: Simulated time, in s.
        options: How the runs are simulated (:class:`RunOptions`; its control
            period is :data:`robust_ctrl.engine.options.DEFAULT_PERIOD`, whose physics
            step defaults to the control period). Its fields also read as
            attributes: ``control_period``, ``physics_step`` (the step
            taken), ``integrator``, ``coulomb_sign``, ``engine``; the engine
            is not a modelling choice: the engines compute the same arithmetic.
        coulomb_model: ``"sign"`` (the paper's) or ``"smooth"``.
        smc_gain: SMC switching gain k, in N m ([open] in the paper).
        pd_smc_gain: PD-SMC switching gain k, in N m ([open] in the paper).

    The constructor also takes any :class:`RunOptions` field by name
    (``PaperScenario(control_period=2e-4, engine="python")``) and folds it
    into ``options``.

    Raises:
        ConfigurationError: On an unknown initial state or run option.
    """

    uncertainty_sign: int
    uncertainty_level: float
    initial_state: InitialState
    duration: float
    options: RunOptions
    coulomb_model: CoulombModel
    smc_gain: float
    pd_smc_gain: float

    def __init__(
        self,
        uncertainty_sign: int = PAPER_UNCERTAINTY_SIGN,
        uncertainty_level: float = PAPER_UNCERTAINTY_LEVEL,
        initial_state: InitialState = DEFAULT_INITIAL_STATE,
        duration: float = PAPER_DURATION,
        options: RunOptions | None = None,
        *,
        coulomb_model: CoulombModel = "sign",
        smc_gain: float = DEFAULT_SMC_GAIN,
        pd_smc_gain: float = DEFAULT_PD_SMC_GAIN,
        **run_options: Any,
    ) -> None:
        if initial_state not in get_args(InitialState):
            raise ConfigurationError(
                "initial_state must be 'on_reference', 'at_rest_on_reference' or "
                f"'at_rest_at_zero', got {initial_state!r}"
            )
        fields = {
            "uncertainty_sign": uncertainty_sign,
            "uncertainty_level": uncertainty_level,
            "initial_state": initial_state,
            "duration": duration,
            "options": (RunOptions() if options is None else options).replace(
                **run_options
            ),
            "coulomb_model": coulomb_model,
            "smc_gain": smc_gain,
            "pd_smc_gain": pd_smc_gain,
        }
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    def initial_conditions(self) -> tuple[FloatArray, FloatArray]:
        """(q0, dq0), each shape (4,)."""
        start = paper_reference().sample(0.0)
        if self.initial_state == "on_reference":
            return start.q, start.dq
        if self.initial_state == "at_rest_on_reference":
            return start.q, np.zeros(4)
        return np.zeros(4), np.zeros(4)

    def parameters(self) -> dict[str, dict[str, Any]]:
        """Section 6's gains of every law, with this scenario's robust gains."""
        parameters = {
            name: dict(registration(name).paper(4)) for name in controller_names()
        }
        for name in ("smc_sgn", "smc_sat"):
            parameters[name]["k"] = np.full(4, self.smc_gain)
        parameters["pd_smc"]["k"] = np.full(4, self.pd_smc_gain)
        return parameters

    def problem(self) -> TrackingProblem:
        """The scenario as a :class:`TrackingProblem`.

        Torques are not limited: the paper states no limits.
        """
        nominal = load_scara()
        q0, dq0 = self.initial_conditions()
        reference = paper_reference()
        # the checks see the paper's 15 % as a declared set around the nominal
        # arm (both signs), never the perturbed arm itself
        declared = UncertaintyDistribution(
            mass=self.uncertainty_level,
            friction=self.uncertainty_level,
            inertia_scaling="none",
        )
        basis = DesignBasis.build(
            nominal,
            reference,
            declared,
            self.control_period,
            PAPER_GAMMA,
            self.duration,
        )
        design = DesignReport.given(
            basis, self.parameters(), "Section 6's gains", self.physics_step
        )
        return TrackingProblem(
            nominal=nominal,
            true=paper_uncertainty(
                nominal, self.uncertainty_sign, self.uncertainty_level
            ),
            reference=reference,
            design=design,
            duration=self.duration,
            options=self.options,
            coulomb_model=self.coulomb_model,
            effort_limits=False,
            q0=q0,
            dq0=dq0,
        )

    def conditions(self) -> dict[str, object]:
        """The stated conditions as plain data (for tables and JSON).

        One flat mapping: the scenario's fields, the run options (the
        physics step as taken, the sensor as its fields) and q0, dq0.
        """
        q0, dq0 = self.initial_conditions()
        run = asdict(self.options)
        run["physics_step"] = self.options.step
        if self.options.sensor is not None:
            run["sensor"] = {
                name: np.asarray(value).tolist() if name != "velocity" else value
                for name, value in asdict(self.options.sensor).items()
            }
        scenario = {
            name: getattr(self, name) for name in (f.name for f in fields(self))
        }
        del scenario["options"]
        return {**scenario, **run, "q0": q0.tolist(), "dq0": dq0.tolist()}
