"""``robust-ctrl robustness``: each law's margin and worst case over the box."""

from __future__ import annotations

import argparse
import sys

from robust_ctrl.caps import MAX_BUDGET, MAX_DRAWS, MAX_PAYLOAD, MAX_WORKERS
from robust_ctrl.cli.arguments import count, fraction, non_negative, path
from robust_ctrl.cli.exits import EXIT_INTERRUPTED
from robust_ctrl.cli.montecarlo import (
    add_scheduler,
    check_resume,
    check_scheduler,
    scheduler_client,
    table_output,
)
from robust_ctrl.cli.output_files import (
    check_json,
    distinct_outputs,
    make_folder_of,
    report_stream,
    write_json,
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
from robust_ctrl.cli.replay import (
    add_replay,
    check_replay,
    worst_member_runs,
    write_replay,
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
from robust_ctrl.controllers.registry import label
from robust_ctrl.errors import ConfigurationError, SearchInterrupted
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.robots.scara import load_scara
from robust_ctrl.robustness.record import search_columns
from robust_ctrl.robustness.reference_box import (
    CIRCLE_KEYS,
    SINUSOID_KEYS,
    ReferenceBox,
    check_bounds,
)
from robust_ctrl.robustness.study import format_study, run_study, study_to_json

SUMMARY = "margins and worst cases of each law over the declared box"
DESCRIPTION = """\
How robust is each law on the paper's SCARA (Section 6's gains)? For every
chosen controller: the robustness margin alpha found (the largest scale of
the declared box, alpha = 1 being +-15 % mass and friction on every link,
whose worst case found still meets --spec), found by bisection on alpha
with a worst-case search at each (vertices, a Latin hypercube, then CMA-ES,
--budget runs each, every generation one batch); beside it the sufficient
margin the continuous-time theory guarantees where it has one (SMC: k above
the model mismatch; PD-SMC: k above |rho|), the worst member of the
declared box and why it fails or holds, and Monte Carlo's worst over the
same box at the same budget. The default spec is the design's: settled
error (after half the duration) at most 5 % of each joint's motion, at most
5 % of the time at an effort limit, joint limits held. With the defaults (5
laws, --budget 32, 2 s runs) it takes a few minutes on one core. With
--robot the study is of that arm, its laws designed for it and the box as
TrackingProblem.for_robot does (1e-3 s control period unless told). A
range LO,HI of --stiction, --stribeck-velocity, --motor-lag, --motor-delay
or --torque-resolution is a dimension of the box per joint. The runs go
through the campaign's machinery (--workers, --scheduler): a
killed worker's runs run again, a run lost for good ends the study with
exit status 3 and one line. With --out every run is a campaign row written
as it finishes, and --resume continues a stopped study (Ctrl-C, kill -9, a
lost worker or scheduler) to the result an uninterrupted one gives.
--replay writes a 3D page of the first law on the nominal arm beside its
worst member found."""

#: Controllers of a robustness study unless told: SMC with a layer (sgn
#: chatters at any margin), PD-SMC, both adaptive readings, a baseline.
ROBUSTNESS_CONTROLLERS = (
    "smc_sat",
    "pd_smc",
    "adaptive_additive",
    "adaptive_switching",
    "computed_torque",
)
#: Duration of a robustness study's runs unless told, in s: 2 s with the
#: settle time at 1 s, enough to settle at Section 6's gains.
ROBUSTNESS_DURATION = 2.0


def build(parser: argparse.ArgumentParser) -> None:
    """Add the study's options (besides the robot options) to its parser."""
    add_controllers(parser, ROBUSTNESS_CONTROLLERS)
    search = parser.add_argument_group("search")
    search.add_argument(
        "--budget",
        type=count(1, MAX_BUDGET),
        default=32,
        metavar="N",
        help="runs per worst-case search, and Monte Carlo draws beside it "
        "(default %(default)s)",
    )
    search.add_argument(
        "--steps",
        type=count(0, 20),
        default=4,
        metavar="N",
        help="bisection searches on alpha once it is bracketed, <= 20 "
        "(default %(default)s)",
    )
    search.add_argument(
        "--monte-carlo",
        type=count(1, MAX_DRAWS),
        nargs="*",
        default=[],
        metavar="N",
        help="further Monte Carlo sample sizes to compare with (default: the "
        "budget only)",
    )
    search.add_argument(
        "--seed",
        type=count(0),
        metavar="N",
        default=0,
        help="seed of every search and draw, >= 0 (default %(default)s)",
    )
    add_spec(search, "the design's default spec, printed with the results")
    search.add_argument(
        "--reference-box",
        type=reference_box,
        metavar="KEY=LOW:HIGH,...",
        help="also search the reference: factors of the nominal sinusoid's "
        f"{' and '.join(SINUSOID_KEYS)} (every joint's together), e.g. "
        "amplitude=0.5:1.5,frequency=0.5:2, or of a --path circle's radius "
        "and angular speed, and offsets of its centre in m (center_x, "
        "center_y, center_z), e.g. radius=0.8:1.2,speed=0.5:1.5,"
        "center_x=-0.02:0.02; the gains stay designed for the "
        "nominal reference and the spec is the nominal one's, in absolute "
        "units; infeasible candidates are moved to the feasible point nearest "
        "them (default: the reference is fixed)",
    )
    box = parser.add_argument_group("the declared box (alpha = 1)")
    box.add_argument(
        "--mass",
        type=fraction,
        metavar="FRACTION",
        default=0.15,
        help="half-width of the mass factors per link, in [0, 1) (default "
        "%(default)s; inertias keep their value, as the paper's)",
    )
    add_friction(
        box,
        "half-width of the viscous and Coulomb factors, in [0, 1)",
    )
    box.add_argument(
        "--payload",
        type=non_negative(MAX_PAYLOAD),
        default=0.0,
        metavar="KG",
        help=f"largest payload in kg, in [0, {MAX_PAYLOAD:g}], on --payload-frame "
        "(tool0 on the SCARA) (default %(default)s)",
    )
    defaults = PaperScenario(duration=ROBUSTNESS_DURATION)
    add_scenario(parser, defaults, recording=False)
    where = parser.add_argument_group("where it runs")
    where.add_argument(
        "--workers",
        type=count(1, MAX_WORKERS),
        metavar="N",
        default=1,
        help="process pool for the runs (the campaign's: a killed worker's "
        "runs run again, Ctrl-C and the end of this process end every "
        "worker); 1: in this process, one batch per generation (default "
        "%(default)s)",
    )
    add_scheduler(where)
    outputs = parser.add_argument_group("outputs")
    outputs.add_argument(
        "--out",
        type=path,
        metavar="PATH",
        help="table of every run, .csv or .parquet, appended to as runs "
        "finish (a campaign table keyed by law, search and member), so that "
        "--resume continues a study that was stopped (default: none)",
    )
    existing = outputs.add_mutually_exclusive_group()
    existing.add_argument(
        "--overwrite",
        action="store_true",
        help="replace --out if it exists",
    )
    existing.add_argument(
        "--resume",
        action="store_true",
        help="continue the study in --out: its runs are not run again, and "
        "the result (and --json) is an uninterrupted study's but the wall times",
    )
    outputs.add_argument(
        "--json",
        type=path,
        metavar="PATH",
        help="also write the study as JSON to this file (its folder made if "
        "missing; '-': to stdout, the report then goes to stderr; default: "
        "none)",
    )
    add_replay(
        outputs,
        "the first law of --controllers on the nominal arm beside its worst "
        "member found (both run again)",
    )
    add_progress(outputs)
    robot_control_period(parser)


def reference_box(text: str) -> dict[str, tuple[float, float]]:
    """``amplitude=0.5:1.5,frequency=0.5:2``: factor ranges by key."""
    bounds: dict[str, tuple[float, float]] = {}
    for part in text.split(","):
        key, equals, span = part.strip().partition("=")
        low, colon, high = span.partition(":")
        if not equals or not colon:
            raise argparse.ArgumentTypeError(
                f"expected KEY=LOW:HIGH,... (keys {', '.join(SINUSOID_KEYS)}; "
                f"of a circle {', '.join(CIRCLE_KEYS)}), "
                f"got {part!r}"
            )
        if key in bounds:
            raise argparse.ArgumentTypeError(f"{key!r} is given twice")
        try:
            bounds[key] = (float(low), float(high))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected numbers LOW:HIGH for {key!r}, got {span!r}"
            ) from None
    try:
        return check_bounds(bounds)
    except ConfigurationError as error:
        raise argparse.ArgumentTypeError(
            str(error).removeprefix("reference_box: ")
        ) from None


def run(args: argparse.Namespace) -> int:
    """Run the study ``args`` asks for; print it, write its JSON.

    Returns:
        The exit status: 0, or :data:`EXIT_INTERRUPTED` after Ctrl-C in a
        search (one line on stderr: the worst found so far and the runs it
        took).

    Raises:
        RobustCtrlError: On an option refused, naming it.
    """
    names = distinct(args.controllers)
    check_json(args.json)
    out = None
    if args.out is not None:
        out = table_output(args)
    elif args.overwrite or args.resume:
        raise ConfigurationError(
            f"{'--resume' if args.resume else '--overwrite'} needs --out: the "
            "table of the study's runs"
        )
    replay = check_replay(args)
    distinct_outputs([("--out", out), ("--json", args.json), ("--replay", replay)])
    check_scheduler(args)
    progress = wants_progress(args)
    if args.robot is None:
        refuse_arm_options(args)
        declared = uncertainty_from(args, load_scara(), inertia_scaling="none")
        paper = paper_scenario(args)
        check_run(paper, "--duration, --control-period")
        problem = paper.problem()
    else:
        robot = load_robot(args)
        declared = uncertainty_from(args, robot, inertia_scaling="none")
        problem = robot_problem(args, robot, declared, names)
        check_run(problem, "--duration, --control-period")
        check_feasible(problem)
    check_spec(args.spec, args.duration, problem.nominal.nv)
    # the nominal motion's spec, held for every candidate reference: a
    # larger amplitude must not loosen its thresholds
    spec = args.spec or problem.design.default_spec()
    references = None
    if args.reference_box is not None:
        try:
            references = ReferenceBox.of(args.reference_box, problem)
        except ConfigurationError as error:
            raise ConfigurationError(
                "--reference-box: " + str(error).removeprefix("reference_box: ")
            ) from None
    if out is not None and args.resume:
        nominal = problem.nominal
        check_resume(out, search_columns(nominal.nv, len(nominal.joint_names)))
    if out is not None:
        # the table is written as runs finish: its folder is made now
        make_folder_of(out, "--out")
    client = scheduler_client(args)
    try:
        study = run_study(
            problem,
            names,
            spec,
            declared,
            args.budget,
            args.seed,
            steps=args.steps,
            samples_of=args.monte_carlo,
            executor=client.get_executor() if client else None,
            workers=args.workers,
            scheduler_timeout=args.scheduler_timeout,
            out=out,
            overwrite=args.overwrite,
            resume=args.resume,
            progress=progress,
            reference_box=references,
        )
    except SearchInterrupted as stopped:
        print(f"{PROG}: {_interrupted(stopped, out)}", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if client is not None:
            client.close()
    report = report_stream(args.json)
    print(format_study(study), file=report)
    if args.json is not None:
        write_json(args.json, study_to_json(study))
    if replay is not None:
        shown = study.laws[0]
        write_replay(
            args,
            problem.nominal,
            worst_member_runs(problem, shown.law, shown.worst.problem, report),
            report,
            title=f"{problem.nominal.name}: worst member found for "
            f"{label(shown.law)} (violation {shown.worst.value:.3g}; <= 1 passes)",
        )
    return 0


def _interrupted(stopped: SearchInterrupted, out: object) -> str:
    """One line: the interrupted search's worst so far and its runs."""
    saved = "" if out is None else f"; the runs done are in {out} (--resume continues)"
    worst = stopped.partial
    if worst is None:
        return f"{stopped}{saved}"
    verdict = "meets the spec" if worst.value <= 1.0 else "FAILS the spec"
    return (
        f"interrupted: worst found so far for {label(worst.law)} at alpha "
        f"{worst.box.alpha:.3g}: violation {worst.value:.3g} ({verdict}) after "
        f"{worst.evaluations} of {worst.budget} runs, at {worst.describe()}{saved}"
    )
