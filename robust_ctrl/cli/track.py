"""``robust-ctrl track``: every designed law tracking on an arm."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from typing import Any

from robust_ctrl.cli.arguments import path
from robust_ctrl.cli.exits import EXIT_SPEC_FAILED
from robust_ctrl.cli.output_files import (
    check_json,
    distinct_outputs,
    png_output,
    report_stream,
    write_json,
    writing,
)
from robust_ctrl.cli.parsers import (
    PROG,
    add_controllers,
    add_declared,
    add_robot_run,
    add_spec,
)
from robust_ctrl.cli.replay import (
    add_replay,
    check_replay,
    recorded_runs,
    write_replay,
)
from robust_ctrl.cli.robot import (
    check_feasible,
    load_robot,
    robot_problem,
    uncertainty_from,
    with_declared_data,
)
from robust_ctrl.cli.runs import check_run, check_spec, distinct
from robust_ctrl.closed_loop.track import (
    TITLE,
    TRUE_ARMS,
    TrackResult,
    TrackRun,
    declared_member,
    format_track,
    run_track,
    track_to_json,
)
from robust_ctrl.controllers.registry import label
from robust_ctrl.engine.spec import TrackingSpec, Verdict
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
beside the joint errors (and in --json, in m). With --spec, each law's
run is judged against it and a table gives its verdict (pass or FAIL, the
clause and joint that broke); with --fail-on-spec the command exits with
status 4 when a run fails it. --json, --plot (IAE bars) and --replay (a 3D
page) also write files; they are checked before anything runs. A reference
the arm cannot follow is refused before any run, with a centre pose where it
fits."""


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
        "of --viscous and --coulomb, the full payload, the HI of --stiction, "
        "--stribeck-velocity, --motor-lag, --motor-delay and "
        "--torque-resolution, as the paper's +15 %%), the lightest (every LO), "
        "or the nominal arm (default %(default)s)",
    )
    add_robot_run(parser, 2.0)
    judged = parser.add_argument_group("pass or fail")
    add_spec(judged, "no verdict, or the design's default spec with --fail-on-spec")
    judged.add_argument(
        "--fail-on-spec",
        action="store_true",
        help=f"exit with status {EXIT_SPEC_FAILED} when a run fails the spec "
        "(--spec, or the design's default spec, printed with the verdicts), "
        "after the report and the files are written; 0 when every run passes",
    )
    outputs = parser.add_argument_group("outputs")
    outputs.add_argument(
        "--json",
        type=path,
        metavar="PATH",
        help="also write the results as JSON to this file (its folder made if "
        "missing; '-': to stdout, the report then goes to stderr; default: none)",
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
    add_replay(outputs, "each law's run on the true arm, side by side (run again)")


def run(args: argparse.Namespace) -> int:
    """Design and run the laws ``args`` asks for; print the errors, write the files.

    Returns:
        The exit status: 0, or :data:`EXIT_SPEC_FAILED` when a run fails the
        spec and ``--fail-on-spec`` was given.

    Raises:
        RobustCtrlError: On an option refused, naming it.
    """
    names = distinct(args.controllers)
    check_json(args.json)
    plot = png_output(args)
    replay = check_replay(args)
    distinct_outputs([("--json", args.json), ("--plot", plot), ("--replay", replay)])
    robot = load_robot(args)
    check_spec(args.spec, args.duration, robot.nv)
    declared = uncertainty_from(args, robot)
    true = with_declared_data(
        declared_member(robot, declared, args.true_arm), robot, declared, args.true_arm
    )
    problem = robot_problem(args, robot, declared, names, true)
    check_run(problem, "--duration, --control-period")
    check_feasible(problem)
    spec: TrackingSpec | None = args.spec
    if spec is None and args.fail_on_spec:
        spec = problem.design.default_spec()
    if spec is not None:
        # the problem takes the spec's settle time as its runs'
        problem = dataclasses.replace(problem, spec=spec)
    result = run_track(problem, names)
    verdicts = None if spec is None else judged_runs(result, spec)
    report = report_stream(args.json)
    print(format_track(result), file=report)
    print(
        f"{len(names)} run{'s' * (len(names) > 1)} of {problem.duration:g} s "
        "simulated together in "
        f"{result.seconds:.2f} s",
        file=report,
    )
    if spec is not None and verdicts is not None:  # (both or neither)
        print(format_verdicts(spec, result.runs, verdicts), file=report)
    if args.json is not None:
        write_json(args.json, _with_verdicts(track_to_json(result), spec, verdicts))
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
    if replay is not None:
        write_replay(
            args, problem.nominal, recorded_runs(problem, names, report), report
        )
    failed = [
        run.name
        for run, verdict in zip(result.runs, verdicts or [], strict=False)
        if not verdict.passed
    ]
    if args.fail_on_spec and failed:
        print(
            f"{PROG}: {len(failed)} of {len(result.runs)} runs fail the spec "
            f"({', '.join(failed)}): exit status {EXIT_SPEC_FAILED}",
            file=sys.stderr,
        )
        return EXIT_SPEC_FAILED
    return 0


def judged_runs(result: TrackResult, spec: TrackingSpec) -> list[Verdict]:
    """Each run's verdict against ``spec``, in the order of ``result.runs``.

    A run that failed fails the spec, its reason the failure.
    """
    names = result.problem.nominal.dof_names
    return [
        Verdict(False, math.inf, (f"the run failed: {run.failure}",))
        if run.metrics is None
        else spec.verdict(run.metrics, names)
        for run in result.runs
    ]


def format_verdicts(
    spec: TrackingSpec, runs: tuple[TrackRun, ...], verdicts: list[Verdict]
) -> str:
    """The verdicts as a table: a row per law, pass or FAIL, the clause ratio.

    The ratio is the spec's violation (the largest measured over allowed,
    <= 1 passes).
    """
    titles = [f"{label(run.name)} [{run.name}]" for run in runs]
    width = max(TITLE, *(len(title) + 2 for title in titles))
    lines = [
        f"spec: {spec.describe()}",
        f"  {'law':<{width}}{'verdict':<9}{'ratio':>9}  why",
    ]
    for title, verdict in zip(titles, verdicts, strict=True):
        lines.append(
            f"  {title:<{width}}"
            f"{'pass' if verdict.passed else 'FAIL':<9}{verdict.value:>9.3g}  "
            + "; ".join(verdict.reasons)
        )
    return "\n".join(line.rstrip() for line in lines)


def _with_verdicts(
    data: dict[str, Any], spec: TrackingSpec | None, verdicts: list[Verdict] | None
) -> dict[str, Any]:
    """``data`` with the spec and, per run, montecarlo's verdict columns.

    ``verdict`` ("pass", "fail", or "" without a spec), ``spec_value`` (the
    violation, null for a failed run or without a spec) and ``spec_reason``.
    """
    data["spec"] = None if spec is None else spec.describe()
    for k, entry in enumerate(data["runs"].values()):
        verdict = None if verdicts is None else verdicts[k]
        entry["verdict"] = (
            "" if verdict is None else ("pass" if verdict.passed else "fail")
        )
        entry["spec_value"] = (
            verdict.value
            if verdict is not None and math.isfinite(verdict.value)
            else None
        )
        entry["spec_reason"] = "" if verdict is None else "; ".join(verdict.reasons)
    return data
