"""``robust-ctrl track``: every designed law tracking on an arm."""

from __future__ import annotations

import argparse

from robust_ctrl.cli.arguments import path
from robust_ctrl.cli.output_files import (
    check_json,
    distinct_outputs,
    png_output,
    report_stream,
    write_json,
    writing,
)
from robust_ctrl.cli.parsers import add_controllers, add_declared, add_robot_run
from robust_ctrl.cli.robot import (
    check_feasible,
    load_robot,
    robot_problem,
    uncertainty_from,
)
from robust_ctrl.cli.runs import check_run, distinct
from robust_ctrl.closed_loop.track import (
    TRUE_ARMS,
    declared_member,
    format_track,
    run_track,
    track_to_json,
)
from robust_ctrl.outputs import atomic_write

SUMMARY = "every designed law tracking on an arm: errors beside the design's"
DESCRIPTION = """\
The tracking benchmark of one arm: design every law (or --controllers) as
the design command does, run them together for --duration s on the true
arm, by default the heaviest member of the declared set (as the paper's
benchmark runs its SCARA at +15 %; --true-arm), and print
per law and joint the settled error (max |e| over the second half), the
fraction of the time at an effort limit, the torque's total variation
(chattering) and its energy, with the design's predicted settled error
beside the measured one where the design predicts it (SMC with a boundary
layer). With --path, each law's settled task-space error (the frame's
largest distance from its path over the second half, in mm) is printed
beside the joint errors (and in --json, in m). --json and --plot (IAE
bars) also write files; they are checked before anything runs. A
reference the arm cannot follow is refused before any run, with a centre
pose where it fits."""


def build(parser: argparse.ArgumentParser) -> None:
    """Add the tracking's options (besides the robot options) to its parser."""
    add_controllers(parser)
    add_declared(parser)
    parser.add_argument(
        "--true-arm",
        choices=TRUE_ARMS,
        default="heavy",
        help="the arm simulated: the heaviest member of the declared set (every "
        "link's mass +mass, friction at its upper bound, +friction or the HI "
        "of --viscous and --coulomb, the full payload, as the paper's +15 %%), "
        "the lightest, or the nominal arm (default %(default)s)",
    )
    add_robot_run(parser, 2.0)
    outputs = parser.add_argument_group("outputs")
    outputs.add_argument(
        "--json",
        type=path,
        metavar="PATH",
        help="also write the results as JSON to this file (its folder must "
        "exist; '-': to stdout, the report then goes to stderr; default: none)",
    )
    outputs.add_argument(
        "--plot",
        type=path,
        metavar="PNG",
        help="also save the IAE per joint and law to this .png file, not "
        "replaced if it exists unless --overwrite; needs matplotlib "
        "(default: none)",
    )
    outputs.add_argument(
        "--overwrite",
        action="store_true",
        help="replace --plot if it exists",
    )


def run(args: argparse.Namespace) -> int:
    """Design and run the laws ``args`` asks for; print the errors, write the files.

    Returns:
        The exit status, 0.

    Raises:
        RobustCtrlError: On an option refused, naming it.
    """
    names = distinct(args.controllers)
    check_json(args.json)
    plot = png_output(args)
    distinct_outputs([("--json", args.json), ("--plot", plot)])
    robot = load_robot(args)
    declared = uncertainty_from(args, robot)
    true = declared_member(robot, declared, args.true_arm)
    problem = robot_problem(args, robot, declared, names, true)
    check_run(problem, "--duration, --control-period")
    check_feasible(problem)
    result = run_track(problem, names)
    report = report_stream(args.json)
    print(format_track(result), file=report)
    print(
        f"{len(names)} run{'s' * (len(names) > 1)} of {problem.duration:g} s "
        "simulated together in "
        f"{result.seconds:.2f} s",
        file=report,
    )
    if args.json is not None:
        write_json(args.json, track_to_json(result))
    if plot is not None:
        from robust_ctrl.visualization.plots import iae_bars

        figure = iae_bars(
            {law.name: law.metrics.iae for law in result.runs if law.metrics},
            robot=problem.nominal,
            conditions=f"{problem.nominal.name}, {problem.duration:g} s at "
            f"{problem.control_period:g} s",
        )
        with writing("--plot", plot), atomic_write(plot, "wb") as handle:
            figure.savefig(handle, format="png", dpi=120)
        print(f"wrote {plot}", file=report)
    return 0
