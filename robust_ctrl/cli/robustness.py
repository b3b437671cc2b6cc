"""``robust-ctrl robustness``: each law's margin and worst case over the box."""

from __future__ import annotations

import argparse
import json

from robust_ctrl.cli.arguments import count, fraction, non_negative, path
from robust_ctrl.cli.output_files import writing
from robust_ctrl.cli.parsers import (
    MAX_PAYLOAD,
    MAX_RUNS,
    MAX_WORKERS,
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
from robust_ctrl.outputs import atomic_write, check_output_file
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.robots.scara import load_scara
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
TrackingProblem.for_robot does (1e-3 s control period unless told)."""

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
#: Largest --budget of a worst-case search.
MAX_BUDGET = 100_000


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
        type=count(1, MAX_RUNS),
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
    outputs = parser.add_argument_group("outputs")
    outputs.add_argument(
        "--workers",
        type=count(1, MAX_WORKERS),
        metavar="N",
        default=1,
        help="process pool for the runs; 1: in this process, one batch per "
        "generation (default %(default)s)",
    )
    outputs.add_argument(
        "--json",
        type=path,
        metavar="PATH",
        help="also write the study as JSON to this file (default: none)",
    )
    add_progress(outputs)
    robot_control_period(parser)


def run(args: argparse.Namespace) -> int:
    """Run the study ``args`` asks for; print it, write its JSON.

    Returns:
        The exit status, 0.

    Raises:
        RobustCtrlError: On an option refused, naming it.
    """
    names = distinct(args.controllers)
    if args.json is not None:
        check_output_file(args.json, "--json")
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
    spec = args.spec or problem.design.default_spec()
    executor = None
    if args.workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        executor = ProcessPoolExecutor(args.workers)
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
            executor=executor,
            progress=progress,
        )
    finally:
        if executor is not None:
            executor.shutdown()
    print(format_study(study))
    if args.json is not None:
        with writing("--json", args.json), atomic_write(args.json) as handle:
            json.dump(study_to_json(study), handle, indent=2)
    return 0
