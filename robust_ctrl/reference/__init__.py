"""Reference trajectories q_d(t), dq_d(t), ddq_d(t), in joint space and task space.

:mod:`.base` (what every reference is), :mod:`.joint_space` (the sinusoid of
eq. 67-70, a quintic, a sampled spline), :mod:`.poses` (named poses and the
default reference of an arm), :mod:`.paths` (a frame's circle, line,
waypoints), :mod:`.frame_task` (the joint motion that follows a frame's
path) and :mod:`.task_space` (a path as a joint reference).
"""

from robust_ctrl.reference.base import Reference, ReferencePoint
from robust_ctrl.reference.frame_task import FrameTask, frame_positions
from robust_ctrl.reference.joint_space import Quintic, SampledTrajectory, Sinusoid
from robust_ctrl.reference.paths import CirclePath, LinePath, TaskPath, WaypointPath
from robust_ctrl.reference.poses import default_reference, named_poses
from robust_ctrl.reference.task_space import TaskSpaceReference

__all__ = [
    "CirclePath",
    "FrameTask",
    "LinePath",
    "Quintic",
    "Reference",
    "ReferencePoint",
    "SampledTrajectory",
    "Sinusoid",
    "TaskPath",
    "TaskSpaceReference",
    "WaypointPath",
    "default_reference",
    "frame_positions",
    "named_poses",
]
