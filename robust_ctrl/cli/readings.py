"""``robust-ctrl readings``: the paper's readings side by side, with verdicts."""

from __future__ import annotations

import argparse
import warnings

from robust_ctrl.caps import MAX_DURATION
from robust_ctrl.cli.arguments import path, positive
from robust_ctrl.cli.output_files import check_json, report_stream, write_json
from robust_ctrl.cli.parsers import add_progress
from robust_ctrl.cli.runs import check_run, distinct, wants_progress
from robust_ctrl.paper.readings import (
    ALL_READINGS,
    format_readings,
    readings_to_json,
    run_readings,
)
from robust_ctrl.paper.scenario import PaperScenario

SUMMARY = "the paper's readings side by side, each claim's verdict computed"
DESCRIPTION = """\
Run the paper's documented readings side by side (docs/paper.md): each
reading fixes one open point of the paper differently from the benchmark's
default (sign of the adaptation, SMC's friction compensation, sgn or sat,
initial state, direction of the uncertainty, adaptation rate scale,
Coulomb timing) and runs SMC and both adaptive laws on it. Then print one
verdict table: per reading, per claim of the paper (C1 the proposed law
beats SMC on every link; C2 its summed IAE is about 30 % of SMC's; C3 the
IAE values have Table 3's magnitudes; C4 its torque is smoother), whether
the simulated numbers reproduce it, with the number the verdict rests on.
The paper's own Table 3 is checked the same way in the first row. The nine
readings at the paper's 6 s took 19 s end to end (18 s of CPU, native
engine; measured on a shared 2-core machine, more when it is loaded), with
a progress bar per reading."""


def build(parser: argparse.ArgumentParser) -> None:
    """Add the readings' options to their parser."""
    names = [r.name for r in ALL_READINGS]
    parser.add_argument(
        "--readings",
        nargs="+",
        default=names,
        choices=names,
        metavar="NAME",
        help=f"readings to run, among {', '.join(names)} (default: all)",
    )
    parser.add_argument(
        "--duration",
        type=positive(MAX_DURATION),
        default=PaperScenario().duration,
        metavar="SECONDS",
        help="simulated time of each run in s, a whole number of control "
        f"periods, at most {MAX_DURATION:g} (default %(default)s, the "
        "paper's; Table 3's verdict C3 is only meaningful at 6 s)",
    )
    parser.add_argument(
        "--engine",
        default="auto",
        choices=("auto", "native", "python"),
        help="physics engine: compiled, numpy, or compiled where it can "
        "(default %(default)s; same numbers)",
    )
    parser.add_argument(
        "--json",
        type=path,
        metavar="PATH",
        help="also write the verdicts and every IAE as JSON to this file "
        "(its folder made if missing; '-': to stdout, the report then goes to "
        "stderr; default: none)",
    )
    add_progress(parser)


def run(args: argparse.Namespace) -> int:
    """Run the readings ``args`` asks for; print the verdicts, write the JSON.

    Returns:
        The exit status, 0.

    Raises:
        RobustCtrlError: On an option refused, naming it.
    """
    check_json(args.json)
    wanted = distinct(args.readings, "--readings")
    chosen = [r for r in ALL_READINGS if r.name in wanted]
    for reading in chosen:
        check_run(reading.paper_scenario(args.duration, args.engine))
    progress = wants_progress(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = run_readings(
            chosen, duration=args.duration, engine=args.engine, progress=progress
        )
    report = report_stream(args.json)
    print(format_readings(result), file=report)
    # the simulator's warnings, once each, under the table they qualify
    raised = dict.fromkeys(f"{type(w.message).__name__}: {w.message}" for w in caught)
    if raised:
        print("\nWarnings the runs raised:", file=report)
        print("\n".join(f"  {line}" for line in raised), file=report)
    if args.json is not None:
        write_json(args.json, readings_to_json(result))
    return 0
