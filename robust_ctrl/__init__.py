"""robust_ctrl: robust trajectory tracking of manipulators on Pinocchio."""

from importlib import metadata as _metadata
from pathlib import Path as _Path

# first: OpenMP settings must be in place before Pinocchio loads libgomp
from robust_ctrl import _openmp  # noqa: F401
from robust_ctrl.analysis.report import DesignReport
from robust_ctrl.closed_loop.online import OnlineController
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.simulation import simulate, simulate_many
from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.controllers.adaptive_pd_smc import AdaptivePDSMC
from robust_ctrl.controllers.base import Controller, TrackingState
from robust_ctrl.controllers.computed_torque import ComputedTorqueController
from robust_ctrl.controllers.pd import PDController, PIDController
from robust_ctrl.controllers.pd_smc import PDSlidingModeController
from robust_ctrl.controllers.registry import make_controller, register
from robust_ctrl.controllers.smc import SlidingModeController
from robust_ctrl.controllers.super_twisting import PDSuperTwisting, SuperTwistingSMC
from robust_ctrl.design.basis import DesignBasis
from robust_ctrl.engine.log import RunSummary, SimulationLog
from robust_ctrl.engine.metrics import TrackingMetrics, integral_absolute_error
from robust_ctrl.engine.options import RunOptions
from robust_ctrl.engine.spec import TrackingSpec, Verdict
from robust_ctrl.errors import (
    ArgumentTypeError,
    CompiledLoopNotice,
    ConfigurationError,
    ControllerFailed,
    ControlPeriodWarning,
    DesignNotice,
    DesignWarning,
    FolderGivenError,
    GainConditionWarning,
    InconsistentModelError,
    InfeasibleReferenceError,
    MeshcatServerError,
    MissingFileError,
    ModelNameWarning,
    NativeEngineWarning,
    RobustCtrlError,
    RobustCtrlWarning,
    RunFailed,
    SimulationDiverged,
    StallError,
    StallWarning,
    UnsupportedModelError,
)
from robust_ctrl.model.friction import JointFriction
from robust_ctrl.model.limits import JointLimits
from robust_ctrl.model.motor import JointMotor
from robust_ctrl.model.nominal import NominalModel
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.paper import PaperScenario, paper_reference
from robust_ctrl.reference.base import ReferencePoint
from robust_ctrl.reference.joint_space import Quintic, SampledTrajectory, Sinusoid
from robust_ctrl.reference.poses import default_reference
from robust_ctrl.reference.task_space import TaskSpaceReference
from robust_ctrl.robots.scara import ScaraParameters, load_scara


def _version() -> str:
    """The installed distribution's version, else the source tree's pyproject's.

    An editable install reports its metadata; a checkout on ``sys.path``
    with no install reads ``pyproject.toml`` beside the package; anything
    else is ``0+unknown`` (a PEP 440 local version, sorting below every
    release).
    """
    try:
        return _metadata.version("robust_ctrl")
    except _metadata.PackageNotFoundError:
        pass
    try:
        import tomllib  # Python >= 3.11; a 3.10 checkout reports 0+unknown

        project = tomllib.loads(
            (_Path(__file__).resolve().parent.parent / "pyproject.toml").read_text()
        )
        return str(project["project"]["version"])
    except (ImportError, OSError, KeyError, ValueError):
        return "0+unknown"


#: The toolkit's version (PEP 440), as ``pip show robust_ctrl`` reports it.
__version__ = _version()

__all__ = [
    "CONTROLLER_NAMES",
    "AdaptivePDSMC",
    "ArgumentTypeError",
    "CompiledLoopNotice",
    "ComputedTorqueController",
    "ConfigurationError",
    "ControlPeriodWarning",
    "Controller",
    "ControllerFailed",
    "DesignBasis",
    "DesignNotice",
    "DesignReport",
    "DesignWarning",
    "FolderGivenError",
    "GainConditionWarning",
    "InconsistentModelError",
    "InfeasibleReferenceError",
    "JointFriction",
    "JointLimits",
    "JointMotor",
    "MeshcatServerError",
    "MissingFileError",
    "ModelNameWarning",
    "NativeEngineWarning",
    "NominalModel",
    "OnlineController",
    "PDController",
    "PDSlidingModeController",
    "PDSuperTwisting",
    "PIDController",
    "PaperScenario",
    "Plant",
    "Quintic",
    "ReferencePoint",
    "RobotModel",
    "RobustCtrlError",
    "RobustCtrlWarning",
    "RunFailed",
    "RunOptions",
    "RunSummary",
    "SampledTrajectory",
    "ScaraParameters",
    "SimulationDiverged",
    "SimulationLog",
    "Sinusoid",
    "SlidingModeController",
    "StallError",
    "StallWarning",
    "SuperTwistingSMC",
    "TaskSpaceReference",
    "TrackingMetrics",
    "TrackingProblem",
    "TrackingSpec",
    "TrackingState",
    "UnsupportedModelError",
    "Verdict",
    "__version__",
    "default_reference",
    "integral_absolute_error",
    "load_scara",
    "make_controller",
    "paper_reference",
    "register",
    "simulate",
    "simulate_many",
]
