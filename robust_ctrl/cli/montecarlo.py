"""``robust-ctrl montecarlo``: a robustness campaign over random plants."""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from robust_ctrl.campaign.montecarlo import CampaignResult, run_campaign
from robust_ctrl.campaign.scheduler import (
    SCHEDULER_TIMEOUT,
    connect_scheduler,
    parse_scheduler_address,
)
from robust_ctrl.campaign.table import TableFile, campaign_columns, one_line
from robust_ctrl.caps import (
    MAX_ANGLE,
    MAX_DISTURBANCE,
    MAX_DRAWS,
    MAX_PAYLOAD,
    MAX_SCHEDULER_TIMEOUT,
    MAX_TASK_SIZE,
    MAX_WORKERS,
)
from robust_ctrl.cli.arguments import (
    address,
    count,
    fraction,
    non_negative,
    path,
    positive,
)
from robust_ctrl.cli.exits import EXIT_FAILED
from robust_ctrl.cli.output_files import (
    check_json,
    check_output,
    distinct_outputs,
    make_folder_of,
    png_output,
    report_stream,
    write_json,
    writing,
)
from robust_ctrl.cli.parsers import (
    PROG,
    add_controllers,
    add_friction,
    add_progress,
    add_scenario,
    add_spec,
    robot_control_period,
)
from robust_ctrl.cli.robot import (
    check_feasible,
    load_robot,
    refuse_arm_options,
    robot_problem,
    uncertainty_from,
)
from robust_ctrl.cli.runs import (
    check_run,
    check_spec,
    distinct,
    paper_scenario,
    wants_progress,
)
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.errors import ConfigurationError, RobustCtrlError
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.model.units import dof_units
from robust_ctrl.outputs import atomic_write, require
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.robots.scara import load_scara

if TYPE_CHECKING:
    from distributed import Client

SUMMARY = "robustness campaign over random plants around Section 6's SCARA or --robot"
DESCRIPTION = """\
Robustness campaign: draw --runs random plants around the paper's SCARA
(mass and friction factors, payload, disturbance, encoder noise, initial
error, all from one --seed), simulate every chosen controller on each, and
write one row per (draw, controller) to --out (CSV, or Parquet by suffix),
appended as draws finish; then print the IAE statistics per controller
(mean, median, 95th percentile, worst). The controllers keep the gains of
Section 6, designed for the nominal arm. The draws differ from the
benchmark's paper conditions (links 1-3 at exactly +15 %, inertia
unchanged): every link's mass factor is drawn, link 4's included, each
link's rotational inertia scales with its mass (a density change), and the
friction factors are drawn for all four joints. A draw of the default 4
controllers over 6 s costs about 2 s of CPU time; --workers processes share
the draws, in tasks of --task-size draws simulated together. Runs keep only
their metrics (--record metrics). An existing --out is never truncated:
pass --overwrite to replace it or --resume to finish it. With --robot the
draws are around that arm instead, its laws designed for it and for the
drawn set as TrackingProblem.for_robot does (1e-3 s control period unless
told; a payload on --payload-frame; --path for a task-space reference);
a reference the arm cannot follow is refused before any draw, with a
centre pose where it fits. Friction is drawn as factors on the model's
(--friction) or, for a URDF that ships none, within absolute bounds
(--viscous, --coulomb), whose draws get their own columns (viscous_abs_j,
coulomb_abs_j); the true arm's stiction and motors (--stiction,
--stribeck-velocity, --motor-lag, --motor-delay, --torque-resolution, each
LO,HI) are drawn uniformly into stiction_j, motor_lag_j, ... With a spec,
each controller's failure rate is printed with its exact 95 %
Clopper-Pearson interval; --target-failure stops the
campaign once every controller's rate is shown below a target."""

#: Controllers of a campaign unless told: the paper's three and a baseline.
CAMPAIGN_CONTROLLERS = ("smc_sgn", "pd_smc", "adaptive_additive", "computed_torque")


def build(parser: argparse.ArgumentParser) -> None:
    """Add the campaign's options (besides the robot options) to its parser."""
    defaults = PaperScenario()
    parser.add_argument(
        "--runs",
        type=count(1, MAX_DRAWS),
        metavar="N",
        required=True,
        help=f"number of random plants drawn, >= 1 and <= {MAX_DRAWS} (required)",
    )
    parser.add_argument(
        "--out",
        type=path,
        required=True,
        metavar="PATH",
        help="table to write, .csv or .parquet (required)",
    )
    existing = parser.add_mutually_exclusive_group()
    existing.add_argument(
        "--overwrite",
        action="store_true",
        help="replace --out, and --plot, if they exist",
    )
    existing.add_argument(
        "--resume",
        action="store_true",
        help="continue the campaign in --out, skipping the draws it holds",
    )
    parser.add_argument(
        "--seed",
        type=count(0),
        metavar="N",
        default=0,
        help="seed of every draw, >= 0 (default %(default)s)",
    )
    add_controllers(parser, CAMPAIGN_CONTROLLERS)
    add_spec(parser, "no verdict")
    parser.add_argument(
        "--target-failure",
        type=_target,
        metavar="RATE",
        help="stop once every controller's failure rate (a run failing --spec, "
        "diverged or failed) is below RATE, in (0, 1), at 95 %% confidence "
        "(one-sided Clopper-Pearson, Bonferroni over looks at 16, 20, 25, ... "
        "draws up to --runs, which stays the cap); the table is the same for "
        "any --workers; needs --spec (or --robot's default spec) "
        "(default: run all --runs)",
    )
    drawn = parser.add_argument_group("what is drawn (uniformly, per draw)")
    drawn.add_argument(
        "--mass",
        type=fraction,
        metavar="FRACTION",
        default=0.15,
        help="half-width of the mass factors 1 +- mass of every link (link 4 "
        "too; rotational inertia scales with mass), in [0, 1) "
        "(default %(default)s)",
    )
    add_friction(
        drawn,
        "half-width of the viscous and Coulomb friction factors of every "
        "joint, in [0, 1)",
    )
    drawn.add_argument(
        "--payload",
        type=non_negative(MAX_PAYLOAD),
        default=0.0,
        metavar="KG",
        help=f"largest payload in kg, in [0, {MAX_PAYLOAD:g}], on --payload-frame "
        "(tool0 on the SCARA) (default %(default)s)",
    )
    drawn.add_argument(
        "--disturbance",
        type=non_negative(MAX_DISTURBANCE),
        default=0.0,
        metavar="N_M",
        help="largest amplitude of a sinusoidal disturbance per joint in N m, "
        f"in [0, {MAX_DISTURBANCE:g}] (default %(default)s)",
    )
    drawn.add_argument(
        "--noise",
        type=non_negative(MAX_ANGLE),
        default=0.0,
        metavar="RAD",
        help="encoder noise standard deviation in rad, in [0, pi] "
        "(default %(default)s)",
    )
    drawn.add_argument(
        "--initial-error",
        type=non_negative(MAX_ANGLE),
        default=0.0,
        metavar="RAD",
        help="half-width of a uniform initial position error in rad, in "
        "[0, pi] (default %(default)s)",
    )
    # a campaign records metrics only (run_campaign sees to it)
    add_scenario(parser, defaults, recording=False)
    where = parser.add_argument_group("where it runs")
    where.add_argument(
        "--workers",
        type=count(1, MAX_WORKERS),
        metavar="N",
        default=os.cpu_count() or 1,
        help=f"process-pool size, >= 1 and <= {MAX_WORKERS} (4 x the CPU "
        "count) (default: the CPU count, %(default)s)",
    )
    where.add_argument(
        "--task-size",
        type=count(1, MAX_TASK_SIZE),
        metavar="N",
        help=f"draws simulated together in one batch, >= 1 and <= {MAX_TASK_SIZE}; "
        "the table does not depend on it, a larger task is faster per draw "
        "and loses more to a killed worker (default: 16, or fewer so that "
        "every worker gets one)",
    )
    add_scheduler(where)
    outputs = parser.add_argument_group("outputs")
    outputs.add_argument(
        "--plot",
        type=path,
        metavar="PNG",
        help="also save the IAE distributions per controller and joint to "
        "this .png file, not replaced if it exists unless --overwrite; needs "
        "matplotlib (default: none)",
    )
    outputs.add_argument(
        "--json",
        type=path,
        metavar="PATH",
        help="also write the statistics, each controller's failure rate and "
        "the --target-failure outcome as JSON to this file, - for standard "
        "output (the report then goes to stderr) (default: none)",
    )
    add_progress(outputs)
    robot_control_period(parser)


def _target(text: str) -> float:
    """A failure rate in (0, 1)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(
            f"expected a failure rate in (0, 1) (0.01 is 1 %), got {text!r}"
        )
    return value


def add_scheduler(group: Any) -> None:
    """Add ``--scheduler`` and ``--scheduler-timeout`` (montecarlo, robustness)."""
    group.add_argument(
        "--scheduler",
        type=address,
        metavar="ADDRESS",
        help="run on this Dask scheduler instead (tcp://host:port, "
        "tls://host:port or host:port); needs robust_ctrl[dask] (default: a "
        "local process pool)",
    )
    group.add_argument(
        "--scheduler-timeout",
        type=positive(MAX_SCHEDULER_TIMEOUT),
        default=SCHEDULER_TIMEOUT,
        metavar="SECONDS",
        help="how long to wait for --scheduler to answer, and to come back "
        f"once lost, in s, at most {MAX_SCHEDULER_TIMEOUT:g} (default "
        "%(default)s)",
    )


def check_scheduler(args: argparse.Namespace) -> None:
    """Refuse a malformed ``--scheduler``, or one without distributed, now."""
    if args.scheduler is not None:
        parse_scheduler_address(args.scheduler)
        require("distributed", "dask", "--scheduler")


def scheduler_client(args: argparse.Namespace) -> Client | None:
    """The Dask client of ``--scheduler`` (None without one); close it after."""
    if args.scheduler is None:
        return None
    client = connect_scheduler(args.scheduler, args.scheduler_timeout)
    # a lost scheduler is the one line of CampaignIncomplete, not the
    # client's traceback of every reconnection it tried
    logging.getLogger("distributed.client").setLevel(logging.CRITICAL)
    return client


def table_output(args: argparse.Namespace) -> Path:
    """``--out``, checked: a known suffix, writable, never truncated silently."""
    out: Path = args.out
    if str(out) == "-":
        raise ConfigurationError(
            "--out: a campaign table cannot go to standard output ('-'): it is "
            "appended to as draws finish and replaced at the end; give a file"
        )
    suffix = out.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise ConfigurationError(
            f"--out: {str(out)!r} must end in .csv or .parquet, got "
            f"{suffix or 'no suffix'!r}"
        )
    if suffix == ".parquet":
        require("pyarrow", "data", "--out *.parquet")
    check_output(out, "--out")
    if out.exists() and not (args.overwrite or args.resume):
        raise ConfigurationError(
            f"--out: {str(out)!r} exists; pass --overwrite to replace it or "
            "--resume to continue it"
        )
    return out


def check_resume(out: Path, columns: list[str]) -> None:
    """Read the table ``--resume`` continues, so that a file that is none fails now.

    The library's own reading would let pyarrow's or the codec's message out
    as it is. A ``--resume`` with nothing to resume is refused: a mistyped
    path would start the night's campaign again from its first draw.
    """
    table = TableFile(out, columns)
    if not out.exists() and not table.log.exists():
        raise ConfigurationError(
            f"--out: nothing to resume at {str(out)!r} (neither it nor "
            f"{table.log.name!r} exists); drop --resume to start"
        )
    try:
        table.read()
    except RobustCtrlError:
        raise
    except (ValueError, OSError) as error:
        raise ConfigurationError(
            f"--out: cannot resume {str(out)!r}: it is not a readable campaign "
            f"table ({one_line(str(error))})"
        ) from error


def _campaign_base(
    args: argparse.Namespace, names: tuple[str, ...]
) -> tuple[TrackingProblem, UncertaintyDistribution]:
    """The problem the draws vary and the set they come from, checked."""
    drawn = {
        "disturbance": args.disturbance,
        "position_noise": args.noise,
        "initial_error": args.initial_error,
    }
    if args.robot is None:
        refuse_arm_options(args)
        distribution = uncertainty_from(args, load_scara(), **drawn)
        paper = paper_scenario(args)
        check_run(paper, "--duration, --control-period")
        return paper.problem(), distribution
    robot = load_robot(args)
    distribution = uncertainty_from(args, robot, **drawn)
    # the gains hold the set the draws come from
    base = robot_problem(args, robot, distribution, names)
    check_run(base, "--duration, --control-period")
    check_feasible(base)
    return base, distribution


def run(args: argparse.Namespace) -> int:
    """Run the campaign ``args`` asks for; write its table, print its statistics.

    Returns:
        The exit status: 0, or :data:`EXIT_FAILED` when every run failed
        with an error.

    Raises:
        RobustCtrlError: On an option refused, naming it.
        CampaignIncomplete: If the executor lost draws (``--resume`` runs
            them).
    """
    names = distinct(args.controllers)
    out = table_output(args)
    plot = png_output(args)
    check_json(args.json)
    distinct_outputs([("--out", out), ("--plot", plot), ("--json", args.json)])
    check_scheduler(args)
    progress = wants_progress(args)
    base, distribution = _campaign_base(args, names)
    check_spec(args.spec, args.duration, base.nominal.nv)
    if args.target_failure is not None and args.spec is None and base.spec is None:
        raise ConfigurationError(
            "--target-failure needs --spec: a failure is a run that fails it"
        )
    if args.resume:
        nominal = base.nominal
        check_resume(out, campaign_columns(nominal.nv, len(nominal.joint_names)))
    # the table is written as draws finish: its folder is made now
    make_folder_of(out, "--out")
    client = scheduler_client(args)
    try:
        result = run_campaign(
            base,
            distribution,
            names,
            args.runs,
            args.seed,
            executor=client.get_executor() if client else None,
            workers=None if client else args.workers,
            task_size=args.task_size,
            out=out,
            overwrite=args.overwrite,
            resume=args.resume,
            progress=progress,
            spec=args.spec,
            scheduler_timeout=args.scheduler_timeout,
            target_failure=args.target_failure,
        )
    finally:
        if client is not None:
            client.close()
    report = report_stream(args.json)
    print(
        result.format_summary(
            dof_names=base.nominal.dof_names, units=dof_units(base.nominal.model)
        ),
        file=report,
    )
    if args.spec is not None:
        passed = sum(r["verdict"] == "pass" for r in result.rows)
        print(
            f"spec ({args.spec.describe()}): {passed} of {len(result.rows)} runs "
            "pass (verdict and spec_reason columns)",
            file=report,
        )
    print(
        f"wrote {out} ({len(result.rows)} rows, {len(result.failures())} "
        "diverged or failed)",
        file=report,
    )
    if args.json is not None:
        write_json(args.json, _to_json(result, args))
    if plot is not None:
        from robust_ctrl.visualization.plots import campaign_figure

        values = {name: result.values(name) for name in result.controllers}
        figure = campaign_figure(
            values,
            robot=base.nominal,
            conditions=(
                f"{args.runs} draws (seed {args.seed}), mass ±{args.mass:.0%}, "
                f"{_friction_words(distribution)}, {args.duration:g} s"
            ),
        )
        with writing("--plot", plot), atomic_write(plot, "wb") as handle:
            figure.savefig(handle, format="png", dpi=120)
        print(f"wrote {plot}", file=report)
    if result.rows and all(r["status"] == "failed" for r in result.rows):
        # a diverged run is a result; a campaign of errors only is not one
        print(
            f"{PROG}: every run failed with an error (see the message column "
            f"of {out}); first: {result.rows[0]['message']}",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return 0


def _to_json(result: CampaignResult, args: argparse.Namespace) -> dict:
    """The campaign's statistics, failure rates and stop as plain data."""

    def listed(values: np.ndarray) -> list[float | None]:
        return [float(v) if math.isfinite(v) else None for v in values]

    rates = result.failure_rates()
    laws = {}
    for name, stats in result.summary().items():
        laws[name] = {
            "runs_finished": stats.runs,
            "diverged_or_failed": stats.failed,
            **{
                f"iae_{key}": listed(getattr(stats, key))
                for key in ("mean", "median", "p95", "worst")
            },
            "failure": rates[name].to_json() if name in rates else None,
        }
    return {
        "runs": args.runs,
        "seed": args.seed,
        "draws": len({r["draw"] for r in result.rows}),
        "spec": str(result.rows[0]["spec"]) if result.rows else None,
        "out": str(args.out),
        "laws": laws,
        "target": None if result.target is None else result.target.to_json(),
    }


def _friction_words(distribution: UncertaintyDistribution) -> str:
    """The drawn friction in a few words, for a figure's conditions."""
    words = [
        f"{name} in [{np.min(bounds[0]):g}, {np.max(bounds[1]):g}] {unit}"
        for name, unit, bounds in (
            ("viscous", "N m s/rad", distribution.viscous),
            ("Coulomb", "N m", distribution.coulomb),
        )
        if bounds is not None
    ]
    if distribution.friction > 0.0 or not words:
        words.insert(0, f"friction ±{distribution.friction:.0%}")
    return ", ".join(words)
