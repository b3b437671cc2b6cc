"""The robot model and its physics data: what the plant is made of.

:class:`RobotModel` (a Pinocchio model with geometry, friction and rotors,
checked on every load path: :mod:`.checks`, :mod:`.loading`), its rigid-body
dynamics (:mod:`.dynamics`), what a model-based law may know
(:mod:`.nominal`), the true plant of eq. (1) (:mod:`.plant`), joint friction
(:mod:`.friction`, :mod:`.sign`), joint motors (:mod:`.motor`), the model
data a URDF lacks as the uncertainty names it (:mod:`.model_data`:
stiction, motors, armature), disturbances, joint limits, units per degree
of freedom and the declared uncertainty (:mod:`.uncertainty`).
"""

from robust_ctrl.model.checks import check_model
from robust_ctrl.model.disturbance import SinusoidalDisturbance
from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.friction import CoulombModel, JointFriction, friction_torque
from robust_ctrl.model.limits import JointLimits
from robust_ctrl.model.model_data import (
    MODEL_DATA,
    model_values,
    static_following,
    with_model_data,
)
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
    "MODEL_DATA",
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
    "model_values",
    "paper_uncertainty",
    "scale_links",
    "sgn",
    "static_following",
    "with_friction",
    "with_model_data",
]
