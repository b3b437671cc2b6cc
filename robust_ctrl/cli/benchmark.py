"""``robust-ctrl benchmark``: the paper's IAE table (Section 6) beside ours."""

from __future__ import annotations

import argparse

from robust_ctrl.caps import MAX_GAIN
from robust_ctrl.cli.arguments import fraction, path, positive
from robust_ctrl.cli.output_files import (
    check_json,
    check_new_folder,
    distinct_outputs,
    report_stream,
    write_json,
    writing,
)
from robust_ctrl.cli.parsers import add_controllers, add_progress, add_scenario
from robust_ctrl.cli.replay import add_replay, check_replay, write_replay
from robust_ctrl.cli.runs import check_run, distinct, paper_scenario, wants_progress
from robust_ctrl.controllers.registry import label
from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.outputs import check_output_folder, require
from robust_ctrl.paper.iae_table import (
    BenchmarkResult,
    figure_files,
    format_report,
    run_benchmark,
    save_figures,
    to_json,
)
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.robots.scara import load_scara

SUMMARY = "the paper's IAE table (Section 6) beside ours"
DESCRIPTION = """\
Run the paper's Section 6 experiment (SCARA of Table 2, true arm 15 %
heavier and more frictional, reference of eq. 67-70) for eight controllers
and print their IAE per link beside the paper's Table 3, then the torque
chattering, control energy, each switching law's zero-order-hold limit
against the control period, whether Table 3 is reproduced, and the speed.
With the defaults (6 s, 1e-4 s period: 8 runs x 60 000 RK4 steps, batched,
the closed loop compiled, on one core) it takes about 6 s (measured on a
shared core; more on a loaded machine); the time grows as --duration /
--physics-step. --json, --plot and --replay (the paper's two laws as a 3D
replay, one page that plays offline) also write files; they are checked
before anything runs."""

#: The laws a --replay shows when both ran: the paper's SMC and its proposed
#: adaptive PD-SMC (Figures 3-6).
REPLAYED = ("smc_sgn", "adaptive_additive")


def build(parser: argparse.ArgumentParser) -> None:
    """Add the benchmark's options to its parser."""
    defaults = PaperScenario()
    parser.add_argument(
        "--sign",
        type=int,
        choices=(-1, 1),
        default=defaults.uncertainty_sign,
        help="direction of the uncertainty: +1 the true arm is heavier and "
        "more frictional than the nominal, -1 lighter (default %(default)s)",
    )
    parser.add_argument(
        "--level",
        type=fraction,
        metavar="FRACTION",
        default=defaults.uncertainty_level,
        help="relative size of the mass and friction uncertainty of links "
        "1-3, in [0, 1) (default %(default)s, i.e. 15 %%)",
    )
    parser.add_argument(
        "--initial-state",
        default=defaults.initial_state,
        choices=("on_reference", "at_rest_on_reference", "at_rest_at_zero"),
        help="where the arm starts: on q_d(0) with dq_d(0), at rest on "
        "q_d(0), or at rest at q = 0 (default %(default)s)",
    )
    parser.add_argument(
        "--smc-gain",
        type=positive(MAX_GAIN),
        default=defaults.smc_gain,
        metavar="N_M",
        help=f"SMC switching gain k in N m, > 0 and <= {MAX_GAIN:g} "
        "(default %(default)s)",
    )
    parser.add_argument(
        "--pd-smc-gain",
        type=positive(MAX_GAIN),
        default=defaults.pd_smc_gain,
        metavar="N_M",
        help=f"PD-SMC switching gain k in N m, > 0 and <= {MAX_GAIN:g} "
        "(default %(default)s)",
    )
    add_controllers(parser)
    add_scenario(parser, defaults)
    outputs = parser.add_argument_group("outputs")
    outputs.add_argument(
        "--json",
        type=path,
        metavar="PATH",
        help="also write the results as JSON to this file (its folder made "
        "if missing; not the --plot folder; '-': to stdout, the report then goes "
        "to stderr; default: none)",
    )
    outputs.add_argument(
        "--plot",
        type=path,
        metavar="DIR",
        help="also save Figure 7 and the per-link Figures 3-6 as PNG files "
        "in DIR, created (after the runs) if needed; figures DIR already "
        "holds are not replaced unless --overwrite; needs matplotlib "
        "(default: none)",
    )
    outputs.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the figures --plot DIR already holds",
    )
    add_replay(
        outputs,
        "the paper's two laws on the SCARA, side by side (SMC sgn and the "
        "additive adaptive PD-SMC; else the first two of --controllers); needs "
        "--record full",
    )
    outputs.add_argument(
        "--one-by-one",
        action="store_true",
        help="run the controllers one after another instead of batched "
        "(same numbers; for timing)",
    )
    add_progress(outputs)


def _check_plot(args: argparse.Namespace) -> None:
    """``--plot DIR``, checked: full logs, matplotlib, no figure replaced silently."""
    if args.record != "full":
        raise ConfigurationError("--plot: the figures need --record full")
    require("matplotlib", "plots", "--plot")
    check_new_folder(args.plot, "--plot")
    existing = [f for f in figure_files(args.plot, load_scara().nv) if f.exists()]
    if existing and not args.overwrite:
        raise ConfigurationError(
            f"--plot: {str(existing[0])!r} exists ({len(existing)} of the "
            "figures do); pass --overwrite to replace them"
        )


def run(args: argparse.Namespace) -> int:
    """Run the benchmark ``args`` asks for; print the report, write the files.

    Returns:
        The exit status, 0.

    Raises:
        RobustCtrlError: On an option refused, naming it.
    """
    names = distinct(args.controllers)
    check_json(args.json)
    if args.plot is not None:
        _check_plot(args)
    replay = check_replay(args)
    if replay is not None and args.record != "full":
        raise ConfigurationError("--replay: the replay needs --record full")
    distinct_outputs(
        [("--json", args.json), ("--plot", args.plot), ("--replay", replay)]
    )
    progress = wants_progress(args)
    paper = paper_scenario(
        args,
        uncertainty_sign=args.sign,
        uncertainty_level=args.level,
        initial_state=args.initial_state,
        smc_gain=args.smc_gain,
        pd_smc_gain=args.pd_smc_gain,
    )
    check_run(paper, "--duration, --control-period")
    result = run_benchmark(
        paper,
        names,
        keep_logs=args.plot is not None or replay is not None,
        batched=not args.one_by_one,
        progress=progress,
    )
    report = report_stream(args.json)
    print(format_report(result), file=report)
    if args.json is not None:
        write_json(args.json, to_json(result))
    if args.plot is not None:
        # made only now, so that a refused or interrupted run leaves nothing
        check_output_folder(args.plot, "--plot")
        with writing("--plot", args.plot):
            for written in save_figures(result, args.plot):
                print(f"wrote {written}", file=report)
    if replay is not None:
        shown = REPLAYED if set(REPLAYED) <= set(names) else names[:2]
        write_replay(
            args,
            load_scara(),
            {label(name): _log(result, name) for name in shown},
            report,
            title="Section 6 on the SCARA, true arm "
            f"{100 * args.sign * args.level:+.0f} % mass and friction",
        )
    return 0


def _log(result: BenchmarkResult, name: str) -> SimulationLog:
    """The kept log of law ``name`` (partial if its run ended early)."""
    log = result.runs[name].log
    assert log is not None  # kept: keep_logs with --record full
    return log
