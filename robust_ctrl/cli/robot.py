"""The arm the robot options name, and the study they ask for on it.

The robot commands (design, track, and montecarlo and robustness with
``--robot``) load the arm, its reference and its uncertainty here, each
refusal naming the option at fault.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robust_ctrl.analysis.feasibility import with_proposal
from robust_ctrl.cli.arguments import MODEL_DATA_OPTIONS
from robust_ctrl.cli.run_options import run_options_from
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.engine.options import RunOptions
from robust_ctrl.errors import ConfigurationError, RobustCtrlError
from robust_ctrl.model.model_data import with_model_data
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.reference.base import Reference
from robust_ctrl.reference.poses import default_reference, named_poses
from robust_ctrl.reference.task_space import TaskSpaceReference
from robust_ctrl.robots.scara import load_scara

#: --robot for the toolkit's own arm (the paper's SCARA, urdf/scara.urdf).
SCARA = "scara"


def refuse_arm_options(args: argparse.Namespace) -> None:
    """Refuse the arm options a command without ``--robot`` would ignore.

    Without ``--robot``, montecarlo and robustness run the paper's scenario
    (its SCARA, reference and Section 6 gains), which none of them changes.

    Raises:
        ConfigurationError: Naming the first such option given.
    """
    given = {
        "--package-dir": bool(args.package_dir),
        "--locked-joints": bool(args.locked_joints),
        "--fixed-base": args.fixed_base,
        "--armature": args.armature is not None,
        "--reference": bool(args.reference),
    }
    for option, present in given.items():
        if present:
            raise ConfigurationError(
                f"{option}: needs --robot; without it {args.command} runs the "
                "paper's Section 6 scenario (its SCARA, reference and gains), "
                f"which {option} would not change (--robot {SCARA}: the SCARA "
                "with its laws designed for it)"
            )


def load_robot(args: argparse.Namespace) -> RobotModel:
    """The arm ``--robot`` names, loaded as its options say (warnings shown).

    Args:
        args: The parsed command line.

    Returns:
        The arm, its joints locked and its armature set as told.

    Raises:
        ConfigurationError: If the arm cannot be loaded as told; the message
            names the option at fault.
    """
    if args.robot is not None and not args.robot.strip():
        raise ConfigurationError(
            f"--robot: empty; give an example-robot-data name, a .urdf file or {SCARA}"
        )
    name = args.robot or SCARA
    locked = args.locked_joints
    is_file = name.lower().endswith(".urdf") or Path(name).exists()
    if args.package_dir and not is_file:
        raise ConfigurationError(
            f"--package-dir: only a URDF --robot has package:// meshes to look "
            f"up; {name!r} is not a .urdf file"
        )
    try:
        if name == SCARA:
            robot = load_scara()
            if locked:
                robot = robot.locked(locked)
        elif is_file:
            dirs = [str(d) for d in args.package_dir or []]
            robot = RobotModel.from_urdf(
                Path(name), dirs or None, locked, args.fixed_base
            )
        else:
            robot = RobotModel.from_example_robot_data(name, locked, args.fixed_base)
    except RobustCtrlError as error:
        message = str(error)
        if message.startswith(("locked_joints", "joint_names")):
            raise ConfigurationError(
                "--locked-joints:" + message.partition(":")[2]
            ) from error
        if "floating-base models are not supported" in message:
            # the library's remedy names its keywords; say the options instead
            raise ConfigurationError(
                f"--robot: {message.partition('. To control')[0]}: pass "
                "--fixed-base to lock a floating root joint, or --locked-joints "
                "to freeze it at 0"
            ) from error
        raise ConfigurationError(f"--robot: {message}") from error
    if robot.nv == 0:
        option = "--locked-joints" if locked else "--robot"
        raise ConfigurationError(
            f"{option}: {robot.name!r} has no moving joint left (nv = 0): "
            "nothing to control"
        )
    if args.armature is not None:
        robot = robot.with_armature(args.armature)
    return robot


def _reference(args: argparse.Namespace, robot: RobotModel) -> Reference:
    """The reference ``--path`` or ``--reference`` asks for on ``robot``."""
    values: dict[str, Any] = args.reference
    if args.task_path is not None:
        if values:
            raise ConfigurationError(
                "--path: the task-space path is the reference; --reference (a "
                "joint sinusoid) cannot be given with it (pose=... in --path "
                "sets the arm's posture)"
            )
        return _task_reference(args.task_path, robot, args.duration)
    try:
        return default_reference(
            robot,
            amplitude=values.get("amplitude", 0.1),
            frequency=values.get("frequency", 1.0),
            center=values.get("center"),
        )
    except ConfigurationError as error:
        raise ConfigurationError(f"--reference: {error}") from error


def _task_reference(
    values: dict[str, Any], robot: RobotModel, duration: float
) -> TaskSpaceReference:
    """The task-space reference of ``--path`` (what ``path_argument`` read).

    Solved over ``duration`` (--duration, in s) only: a path longer than the
    run costs no more than the run.
    """
    values = dict(values)
    kind, frame = values.pop("kind"), values.pop("frame")
    pose = values.pop("pose", None)
    if isinstance(pose, str):
        poses = named_poses(robot)
        if pose not in poses:
            raise ConfigurationError(
                f"--path: {robot.name!r} has no pose {pose!r} (its named poses: "
                f"{', '.join(sorted(poses)) or 'none'}); give '[q1 q2 ...]'"
            )
        pose = poses[pose]
    common = {
        "pose": pose,
        "orientation": values.pop("orientation", False),
        "horizon": duration,
    }
    try:
        if kind == "circle":
            return TaskSpaceReference.circle(robot, frame, **values, **common)
        if kind == "line":
            duration = values.pop("move_time", 1.0)
            return TaskSpaceReference.line(
                robot, frame, **values, duration=duration, **common
            )
        points = np.asarray(values.get("points", []), dtype=float)
        if points.size % 3 or "times" not in values:
            raise ConfigurationError(
                "waypoints need points '[x1 y1 z1 x2 y2 z2 ...]' (3 N numbers, "
                "in m) and times '[t1 t2 ...]' (N, in s)"
            )
        return TaskSpaceReference.waypoints(
            robot, frame, points.reshape(-1, 3), values["times"], **common
        )
    except ConfigurationError as error:
        raise ConfigurationError(f"--path: {error}") from error


def uncertainty_from(
    args: argparse.Namespace, robot: RobotModel, **fields: Any
) -> UncertaintyDistribution:
    """The uncertainty a command declares or draws, from its options.

    The one place the uncertainty options are read: ``--mass``,
    ``--friction`` or the absolute ``--viscous`` and ``--coulomb`` (a
    relative factor beside absolute bounds is refused: both would declare
    the same coefficients), ``--payload`` on ``--payload-frame`` (tool0 on
    the SCARA), the true arm's stiction and motors (``--stiction``,
    ``--stribeck-velocity``, ``--motor-lag``, ``--motor-delay``,
    ``--torque-resolution``: a value or a range each, checked against the
    arm here), and the command's own ``fields`` (a campaign's disturbance,
    noise, initial error; a box's inertia reading).

    Args:
        args: The parsed command line.
        robot: The arm the uncertainty is of.
        **fields: The command's own fields of the distribution.

    Returns:
        The declared or drawn set.

    Raises:
        ConfigurationError: If the options contradict each other or name a
            frame ``robot`` lacks.
    """
    absolute = [
        option
        for option, bounds in (("--viscous", args.viscous), ("--coulomb", args.coulomb))
        if bounds is not None
    ]
    if absolute and args.friction is not None and args.friction > 0.0:
        raise ConfigurationError(
            f"--friction: a relative factor ({args.friction:g}) and "
            f"{' and '.join(absolute)} (absolute bounds) both declare the friction "
            "coefficients: give one (--friction 0, or leave it out, with "
            "absolute bounds)"
        )
    frame = None
    if args.payload_frame is not None and not args.payload > 0.0:
        # a frame alone declares nothing: the user meant a payload
        raise ConfigurationError(
            f"--payload-frame: {args.payload_frame!r} carries no payload; give "
            "--payload KG > 0 with it"
        )
    if args.payload > 0.0:
        frame = args.payload_frame or ("tool0" if args.robot in (None, SCARA) else None)
        if frame is None:
            raise ConfigurationError(
                "--payload-frame: give the frame that carries --payload on "
                f"{robot.name!r} (e.g. its tool or last link)"
            )
        if not robot.model.existFrame(frame):
            raise ConfigurationError(
                f"--payload-frame: {robot.name!r} has no frame {frame!r}"
            )
    data = {
        option.removeprefix("--").replace("-", "_"): option
        for option, _, _ in MODEL_DATA_OPTIONS
    }
    declared = UncertaintyDistribution(
        mass=args.mass,
        friction=args.friction,
        payload_frame=frame,
        payload_mass=args.payload,
        viscous=args.viscous,
        coulomb=args.coulomb,
        **{name: getattr(args, name) for name in data},
        **fields,
    )
    try:
        declared.data_bounds(robot)
    except ConfigurationError as error:
        name = str(error).partition(" ")[0]
        option = data.get(name)
        if option is None:
            raise
        raise ConfigurationError(f"{option}: {error}") from error
    return declared


def with_declared_data(
    arm: RobotModel,
    nominal: RobotModel,
    declared: UncertaintyDistribution,
    which: str,
) -> RobotModel:
    """``arm`` (a member of ``declared``) with its declared stiction and motors.

    Args:
        arm: The true arm :func:`~robust_ctrl.closed_loop.track.declared_member`
            built (masses, friction, payload).
        nominal: The nominal arm the bounds are of.
        declared: The declared set.
        which: ``"heavy"`` (every declared datum at its upper end, as the
            friction), ``"light"`` (lower ends) or ``"nominal"`` (``arm``
            itself: the nominal's).

    Returns:
        The true arm.
    """
    if which == "nominal":
        return arm
    end = 1 if which == "heavy" else 0
    bounds = declared.data_bounds(nominal)
    return with_model_data(arm, {name: pair[end] for name, pair in bounds.items()})


def robot_problem(
    args: argparse.Namespace,
    robot: RobotModel,
    uncertainty: UncertaintyDistribution,
    controllers: Sequence[str],
    true: RobotModel | None = None,
) -> TrackingProblem:
    """The study of ``robot`` the options ask for, designed as for_robot does.

    Args:
        args: The parsed command line.
        robot: The nominal arm.
        uncertainty: The set the laws are designed to hold.
        controllers: The laws to design.
        true: The arm simulated; ``robot`` when None.

    Returns:
        The designed problem.

    Raises:
        ConfigurationError: If the reference or the run options are refused.
    """
    return TrackingProblem.for_robot(
        robot,
        true,
        reference=_reference(args, robot),
        uncertainty=uncertainty,
        control_period=args.control_period,
        duration=args.duration,
        # a robot's study integrates as finely as its plant needs, unless told
        physics_step="auto" if args.physics_step is None else args.physics_step,
        controllers=controllers,
        options=run_options_from(args, RunOptions()),
        coulomb_model=args.coulomb_model,
    )


def check_feasible(problem: TrackingProblem) -> None:
    """Refuse a reference the runs would refuse, with a centre that fits.

    Raises:
        ConfigurationError: Naming ``--reference``, with the proposal.
    """
    error = problem.design.infeasibility_error(torque=problem.effort_limits)
    if error is not None:
        refusal = with_proposal(
            error, problem.design.basis, problem.reference, problem.effort_limits
        )
        raise ConfigurationError(f"--reference: {refusal}") from refusal
