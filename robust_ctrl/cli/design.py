"""``robust-ctrl design``: every law designed for an arm, and the report."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from robust_ctrl.analysis.feasibility import with_proposal
from robust_ctrl.analysis.report import DesignReport
from robust_ctrl.cli.arguments import path
from robust_ctrl.cli.output_files import check_json, report_stream, write_json
from robust_ctrl.cli.parsers import add_controllers, add_declared, add_robot_run
from robust_ctrl.cli.robot import load_robot, robot_problem, uncertainty_from
from robust_ctrl.cli.runs import check_run, distinct
from robust_ctrl.controllers.registry import registration
from robust_ctrl.design.basis import ZOH_LIMIT

SUMMARY = "design every law for an arm and print the report"
DESCRIPTION = """\
Design every law (or --controllers) for one arm, as
TrackingProblem.for_robot does, and print the design report: per joint the
inertia over the declared set, the torque the reference needs against the
effort limit and the model mismatch; per law its gains, the zero-order-hold
check at --control-period (1e-3 s unless told) and what bound each gain.
The arm is --robot (an example-robot-data name, a .urdf file, or scara,
the toolkit's own, the default); the declared set --mass, --friction (or
the absolute --viscous and --coulomb) and --payload on --payload-frame;
the reference --reference, or --path for a frame's path in task space
(a circle, a line, waypoints, by inverse kinematics). A reference the
arm cannot follow (torque or joint limits) is reported with a centre pose
where the same reference fits, found and checked by the toolkit. --json
also writes the report's numbers as JSON. Runs nothing: about a second."""


def build(parser: argparse.ArgumentParser) -> None:
    """Add the design's options (besides the robot options) to its parser."""
    add_controllers(parser)
    add_declared(parser)
    add_robot_run(parser, 5.0)
    outputs = parser.add_argument_group("outputs")
    outputs.add_argument(
        "--json",
        type=path,
        metavar="PATH",
        help="also write the report as JSON to this file ('-': to stdout, the "
        "report then goes to stderr; default: none)",
    )


def run(args: argparse.Namespace) -> int:
    """Design the laws ``args`` asks for and print the report.

    A reference the arm cannot follow is reported, not refused: the report
    is what shows why.

    Returns:
        The exit status, 0.

    Raises:
        RobustCtrlError: On an option refused, naming it.
    """
    names = distinct(args.controllers)
    check_json(args.json)
    robot = load_robot(args)
    problem = robot_problem(args, robot, uncertainty_from(args, robot), names)
    check_run(problem, "--duration, --control-period")
    report = report_stream(args.json)
    print(problem.design, file=report)
    error = problem.design.infeasibility_error(torque=problem.effort_limits)
    refusal = None
    if error is not None:
        refusal = with_proposal(
            error, problem.design.basis, problem.reference, problem.effort_limits
        )
        print(f"\nA run would be refused: {refusal}", file=report)
    if args.json is not None:
        data = design_to_json(problem.design)
        data["refusal"] = None if refusal is None else str(refusal)
        write_json(args.json, data)
    return 0


def _plain(value: Any) -> Any:
    """A gain or a bound as JSON: arrays as lists, NaN and inf as null."""
    if isinstance(value, str | bool | int) and not isinstance(value, np.bool_):
        return value
    array = np.asarray(value)
    if array.dtype.kind in "fiu":
        plain = [float(v) if np.isfinite(v) else None for v in array.ravel()]
        return plain[0] if array.ndim == 0 else plain
    return str(value)


def design_to_json(design: DesignReport) -> dict[str, Any]:
    """The numbers of the design report as plain data (NaN and inf as null).

    Per joint (in ``dof_names`` order, SI units as printed: kg m^2 or kg,
    N m or N): the inertia over the declared set, the armature, the torque
    the reference needs, the effort limit (null where unknown) and the
    model mismatch; per law its gains, the zero-order-hold check, the bound
    its switching gain must exceed, its torque envelope, the bandwidth it
    reaches and what bound each gain.

    Args:
        design: The report (``problem.design``).
    """
    b = design.basis
    names = design.joint_names
    u = b.uncertainty
    viscous, coulomb = u.friction_bounds(b.nominal)
    overdriven = design.overdriven()
    laws: dict[str, Any] = {}
    for name, law in design.laws.items():
        bound = registration(name).bound
        laws[name] = {
            "label": law.label,
            "parameters": {k: _plain(v) for k, v in law.parameters.items()},
            "zoh": _plain(law.zoh),
            "zoh_limit": ZOH_LIMIT,
            "zoh_stable": bool(law.zoh < ZOH_LIMIT),
            "zoh_term": law.zoh_term,
            "zoh_joint": names[law.zoh_joint],
            "bound": bound,
            "bound_values": None if bound is None else _plain(getattr(b, bound)),
            "envelope": _plain(law.envelope),
            "exceeds_effort_limit": [names[j] for j in overdriven.get(name, [])],
            "bandwidth": _plain(law.reached),
            "binding": list(law.binding),
            "notes": list(law.notes),
        }
    return {
        "robot": b.nominal.name,
        "source": design.source,
        "dof_names": names,
        "control_period": b.control_period,
        "physics_step": design.physics_step,
        "step_tolerance": (
            None if design.step_tolerance is None else list(design.step_tolerance)
        ),
        "bandwidth": b.bandwidth,
        "uncertainty": {
            "mass": u.mass,
            "friction": u.friction,
            "viscous": [_plain(viscous[0]), _plain(viscous[1])],
            "coulomb": [_plain(coulomb[0]), _plain(coulomb[1])],
            "payload_mass": u.payload_mass,
            "payload_frame": u.payload_frame,
        },
        "diagonal_coupling": b.diagonal_coupling,
        "full_coupling": b.full_coupling,
        "joints": {
            "inertia_min": _plain(b.inertia_low),
            "inertia_max": _plain(b.inertia),
            "inertia_effective": _plain(b.inertia_effective),
            "armature": _plain(b.nominal.armature),
            "required_torque": _plain(b.required_torque),
            "effort_limit": _plain(design.effort_limit()),
            "mismatch": _plain(b.mismatch),
            "infeasible": [names[j] for j in design.infeasible()],
        },
        "default_spec": design.default_spec().describe(),
        "laws": laws,
    }
