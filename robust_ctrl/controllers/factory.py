"""Build any benchmark controller by name from a gain set."""

from __future__ import annotations

from robust_ctrl.controllers.adaptive_pd_smc import AdaptivePDSMC
from robust_ctrl.controllers.base import Controller
from robust_ctrl.controllers.computed_torque import ComputedTorqueController
from robust_ctrl.controllers.pd import PDController, PIDController
from robust_ctrl.controllers.pd_smc import PDSlidingModeController
from robust_ctrl.controllers.smc import SlidingModeController
from robust_ctrl.gains import Gains
from robust_ctrl.nominal import NominalModel

#: Controller keys, in table order. Model-based ones need a nominal model.
CONTROLLER_NAMES = (
    "smc_sgn",
    "smc_sat",
    "pd_smc",
    "adaptive_additive",
    "adaptive_switching",
    "pd",
    "pid",
    "computed_torque",
)
MODEL_BASED = ("smc_sgn", "smc_sat", "computed_torque")


def make_controller(name: str, nominal: NominalModel, gains: Gains) -> Controller:
    """The controller ``name`` with ``gains``.

    Model-free laws only read ``nominal.nv`` from the nominal model.

    Args:
        name: One of :data:`CONTROLLER_NAMES`.
        nominal: Nominal model (used by SMC and computed torque only).
        gains: Gains of shape (nv,) each.

    Returns:
        A fresh controller.

    Raises:
        ValueError: If ``name`` is unknown or the gains do not fit the model.
    """
    nv = nominal.nv
    if gains.nv != nv:
        raise ValueError(f"gains are for nv = {gains.nv}, the model has nv = {nv}")
    g = gains
    if name in ("smc_sgn", "smc_sat"):
        return SlidingModeController(
            nominal, g.gamma, g.smc_k, "sign" if name == "smc_sgn" else "sat", g.phi
        )
    if name == "pd_smc":
        return PDSlidingModeController(nv, g.kp, g.kd, g.pd_smc_k, g.phi, g.gamma)
    if name in ("adaptive_additive", "adaptive_switching"):
        return AdaptivePDSMC(
            nv,
            g.kp,
            g.kd,
            g.adaptation_rate,
            g.rho0,
            "additive" if name == "adaptive_additive" else "switching_gain",
            g.phi,
            g.gamma,
        )
    if name == "pd":
        return PDController(nv, g.kp, g.kd)
    if name == "pid":
        return PIDController(nv, g.kp, g.pid_ki, g.kd)
    if name == "computed_torque":
        return ComputedTorqueController(nominal, g.ct_kp, g.ct_kd)
    raise ValueError(f"unknown controller {name!r}; choose from {CONTROLLER_NAMES}")
