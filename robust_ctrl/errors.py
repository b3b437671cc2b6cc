"""The errors and warnings robust_ctrl raises, in one place.

Every error a user can act on derives from :class:`RobustCtrlError`, every
warning from :class:`RobustCtrlWarning`; configuration errors also derive from
``ValueError`` (an argument of the wrong type from ``TypeError``) so that code
catching those keeps working. Anything else the toolkit raises is a bug.
"""

from __future__ import annotations

from typing import Any


class RobustCtrlError(Exception):
    """Base of the errors robust_ctrl raises on purpose."""


class RobustCtrlWarning(UserWarning):
    """Base of the warnings robust_ctrl emits."""


class ConfigurationError(RobustCtrlError, ValueError):
    """An argument or option is out of its range, shape or set of names.

    The message names the parameter and what it expects.
    """


class ArgumentTypeError(RobustCtrlError, TypeError):
    """An argument is not of the type expected; the message names both."""


class MissingFileError(RobustCtrlError, FileNotFoundError):
    """A path the user gave does not exist; the message names it."""


class FolderGivenError(RobustCtrlError, IsADirectoryError):
    """A path the user gave is a folder where a file is expected."""


class UnsupportedModelError(RobustCtrlError, ValueError):
    """The model has a feature the controllers do not handle (e.g. a free base)."""


class InconsistentModelError(RobustCtrlError, ValueError):
    """The model's numbers cannot be a real robot (e.g. a negative mass)."""


class RunFailed(RobustCtrlError):
    """A closed-loop run ended before its duration.

    In a batch (:func:`robust_ctrl.closed_loop.simulate_many`) it is that run's
    result, and the other runs go on; :func:`robust_ctrl.closed_loop.simulate`
    raises it.

    Attributes:
        time: Simulated time at which it ended, in s.
        joint: Index of the first offending degree of freedom (-1 when none).
        log: What was recorded up to (not including) the failing step.
    """

    def __init__(self, message: str, time: float, joint: int, log: Any) -> None:
        super().__init__(message)
        self.time = time
        self.joint = joint
        self.log = log


class SimulationDiverged(RunFailed, RuntimeError):
    """A run left the finite, bounded state space (non-finite or too fast)."""


class ControllerFailed(RunFailed):
    """A controller raised while computing or advancing; the cause is chained."""


class StallError(RobustCtrlError, RuntimeError):
    """An online controller was called after more time than it may integrate.

    Raised by :class:`robust_ctrl.closed_loop.OnlineController` when the time
    since the previous call exceeds its ``max_step`` (a stalled loop, a clock jump);
    the controller is unchanged.

    Attributes:
        t: Time of the refused call, in s.
        previous: Time of the previous call, in s.
        max_step: The longest elapsed time the controller integrates, in s.
    """

    def __init__(self, message: str, t: float, previous: float, max_step: float):
        super().__init__(message)
        self.t = t
        self.previous = previous
        self.max_step = max_step


class CampaignIncomplete(RobustCtrlError):
    """Draws of a campaign never ran, or their results never came back.

    Raised after the finished rows are written: the missing draws (never
    started, cancelled, lost with a Dask scheduler, an executor shut down)
    are not rows, and resuming the campaign runs exactly them.

    Attributes:
        missing: How many draws are missing.
        total: How many draws the campaign has.
    """

    def __init__(self, message: str, missing: int, total: int) -> None:
        super().__init__(message)
        self.missing = missing
        self.total = total


class SearchInterrupted(RobustCtrlError):
    """A worst-case search was interrupted (Ctrl-C); it carries what it found.

    Raised by :func:`~robust_ctrl.robustness.search.worst_case` in place of
    the ``KeyboardInterrupt``, once its workers are ended. Not a
    ``KeyboardInterrupt``: catch it by name to keep the partial result.

    Attributes:
        partial: The worst member among those evaluated before the
            interruption (a ``WorstCase``), or None if none was.
    """

    def __init__(self, message: str, partial: Any) -> None:
        super().__init__(message)
        self.partial = partial


class OutputFull(RobustCtrlError):
    """An output could not be written: the disk is full or a size limit hit.

    The message names the path and says what was kept (the file as it was,
    or, for a campaign, the rows in its ``.partial.csv`` that resuming
    continues from).

    Attributes:
        path: The output.
    """

    def __init__(self, message: str, path: str) -> None:
        super().__init__(message)
        self.path = path


class MeshcatServerError(RobustCtrlError, RuntimeError):
    """The Meshcat server could not be started."""


class ControlPeriodWarning(RobustCtrlWarning):
    """The control period is above the estimated zero-order-hold stability limit."""


class StallWarning(RobustCtrlWarning):
    """An online controller integrated less time than elapsed (``on_stall="clamp"``)."""


class GainConditionWarning(RobustCtrlWarning):
    """Gains break a condition of the paper's stability proofs (e.g. eq. 36)."""


class NativeEngineWarning(RobustCtrlWarning):
    """The compiled engine is missing, so ``"auto"`` runs the Python one."""


class CompiledLoopNotice(RobustCtrlWarning):
    """Part of a batch on the native engine computes in Python, and why.

    Said once per reason: a law without a compiled twin (its runs' torques
    computed in Python, the physics and the other laws compiled), joints the
    compiled loop does not take, or a plant the native engine cannot step (a
    disturbance callback: the whole batch on the Python engine). The
    outcome records what ran (``SimulationLog.engine`` and ``.compiled``).
    """


class DesignWarning(RobustCtrlWarning):
    """A designed controller cannot meet what was asked (bandwidth, rate).

    The message names the joints and the way out: declare the actuators'
    armature, raise the control rate, or lower the bandwidth.
    """


class DesignNotice(RobustCtrlWarning):
    """A design default was chosen for the user (e.g. the control period)."""


class ModelNameWarning(RobustCtrlWarning):
    """A loaded model names another robot than the one asked for.

    example-robot-data's ``"ur3"`` key, for one, loads a model named
    ``"ur5"`` (with the UR5's links and masses).
    """


class InfeasibleReferenceError(RobustCtrlError, ValueError):
    """The reference needs more than a joint allows: torque, position or speed.

    Attributes:
        joints: Names of the joints whose limit is exceeded.
        required: What each needs: worst-case torque over the uncertainty
            set (N m), or the position (rad, m) or speed the reference
            reaches.
        limits: Their limits, in the same unit.
        kinds: Per joint, ``"torque"``, ``"position"`` or ``"velocity"``.
        times: Per joint, when the reference first reaches the worst
            excess, in s (NaN for torque: the worst over the whole set).
        proposed_center: A centre configuration, shape (nq,), at which the
            same reference shape passes the check this one failed, when the
            toolkit found one (:func:`robust_ctrl.analysis.feasibility.propose_center`);
            None otherwise.
    """

    def __init__(
        self,
        message: str,
        joints: list[str],
        required: list[float],
        limits: list[float],
        kinds: list[str] | None = None,
        times: list[float] | None = None,
    ) -> None:
        super().__init__(message)
        self.joints = joints
        self.required = required
        self.limits = limits
        self.kinds = ["torque"] * len(joints) if kinds is None else kinds
        self.times = [float("nan")] * len(joints) if times is None else times
        self.proposed_center: Any = None
