"""The robot model and its physics data: what the plant is made of.

:class:`RobotModel` (a Pinocchio model with geometry, friction and rotors,
checked on every load path: :mod:`.checks`, :mod:`.loading`), its rigid-body
dynamics (:mod:`.dynamics`), what a model-based law may know
(:mod:`.nominal`), the true plant of eq. (1) (:mod:`.plant`), joint friction
(:mod:`.friction`, :mod:`.sign`), joint motors (:mod:`.motor`),
disturbances, joint limits, units per degree of freedom and the declared
uncertainty (:mod:`.uncertainty`).
"""

from robust_ctrl.model.checks import check_model
from robust_ctrl.model.disturbance import SinusoidalDisturbance
from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.friction import CoulombModel, JointFriction, friction_torque
from robust_ctrl.model.limits import JointLimits
from robust_ctrl.model.motor import JointMotor
from robust_ctrl.model.nominal import NominalModel
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.sign import sgn
from robust_ctrl.model.uncertainty import (
    UncertaintyDistribution,
    add_payload,
    paper_uncertainty,
    scale_links,
    with_friction,
)
from robust_ctrl.model.units import DofUnits, dof_units

__all__ = [
    "CoulombModel",
    "DofUnits",
    "JointFriction",
    "JointLimits",
    "JointMotor",
    "NominalModel",
    "Plant",
    "RigidBodyDynamics",
    "RobotModel",
    "SinusoidalDisturbance",
    "UncertaintyDistribution",
    "add_payload",
    "check_model",
    "dof_units",
    "friction_torque",
    "paper_uncertainty",
    "scale_links",
    "sgn",
    "with_friction",
]
