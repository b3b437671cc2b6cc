"""``robust-ctrl design``: every law designed for an arm, and the report."""

from __future__ import annotations

import argparse

from robust_ctrl.analysis.feasibility import with_proposal
from robust_ctrl.cli.arguments import path
from robust_ctrl.cli.output_files import check_json, report_stream, write_json
from robust_ctrl.cli.parsers import add_controllers, add_declared, add_robot_run
from robust_ctrl.cli.robot import load_robot, robot_problem, uncertainty_from
from robust_ctrl.cli.runs import check_run, distinct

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
        help="also write the report as JSON to this file (its folder made if "
        "missing; '-': to stdout, the report then goes to stderr; default: "
        "none)",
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
        data = problem.design.to_json()
        data["refusal"] = None if refusal is None else str(refusal)
        write_json(args.json, data)
    return 0
