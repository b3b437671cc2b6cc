"""Command line: ``robust-ctrl benchmark`` and ``robust-ctrl urdf``."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from robust_ctrl.iae_table import format_report, run_benchmark, save_figures, to_json
from robust_ctrl.paper import CONTROLLER_NAMES, PaperScenario
from robust_ctrl.robots.scara import write_scara_urdf


def _parser() -> argparse.ArgumentParser:
    defaults = PaperScenario()
    parser = argparse.ArgumentParser(prog="robust-ctrl", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    bench = commands.add_parser(
        "benchmark", help="the paper's IAE table (Section 6) beside ours"
    )
    bench.add_argument(
        "--sign",
        type=int,
        choices=(-1, 1),
        default=defaults.uncertainty_sign,
        help="direction of the 15%% uncertainty (default %(default)s)",
    )
    bench.add_argument(
        "--level",
        type=float,
        default=defaults.uncertainty_level,
        help="relative size of the uncertainty (default %(default)s)",
    )
    bench.add_argument(
        "--initial-state",
        default=defaults.initial_state,
        choices=("on_reference", "at_rest_on_reference", "at_rest_at_zero"),
    )
    bench.add_argument(
        "--duration",
        type=float,
        default=defaults.duration,
        help="simulated time in s (default %(default)s)",
    )
    bench.add_argument(
        "--control-period",
        type=float,
        default=defaults.control_period,
        help="zero-order-hold period in s (default %(default)s)",
    )
    bench.add_argument(
        "--physics-step",
        type=float,
        default=None,
        help="integration step in s (default: the control period)",
    )
    bench.add_argument(
        "--integrator",
        default=defaults.integrator,
        choices=("rk4", "semi_implicit_euler"),
    )
    bench.add_argument(
        "--coulomb-sign",
        default=defaults.coulomb_sign,
        choices=("per_stage", "per_step"),
    )
    bench.add_argument(
        "--coulomb-model", default=defaults.coulomb_model, choices=("sign", "smooth")
    )
    bench.add_argument(
        "--smc-gain",
        type=float,
        default=defaults.smc_gain,
        help="SMC switching gain k in N m (default %(default)s)",
    )
    bench.add_argument(
        "--pd-smc-gain",
        type=float,
        default=defaults.pd_smc_gain,
        help="PD-SMC switching gain k in N m (default %(default)s)",
    )
    bench.add_argument(
        "--controllers",
        nargs="+",
        default=list(CONTROLLER_NAMES),
        choices=CONTROLLER_NAMES,
        metavar="NAME",
        help=f"subset of {', '.join(CONTROLLER_NAMES)}",
    )
    bench.add_argument(
        "--json", type=Path, metavar="PATH", help="also write the results as JSON"
    )
    bench.add_argument(
        "--plot",
        type=Path,
        metavar="DIR",
        help="save Figure 7 and the per-link Figures 3-6 as PNG files in DIR",
    )
    urdf = commands.add_parser("urdf", help="write the SCARA URDF (Table 2)")
    urdf.add_argument("path", type=Path)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``robust-ctrl`` console script."""
    args = _parser().parse_args(argv)
    if args.command == "urdf":
        print(write_scara_urdf(args.path))
        return 0
    if args.json is not None and not args.json.parent.is_dir():
        print(f"--json: folder {args.json.parent} does not exist", file=sys.stderr)
        return 2
    if args.plot is not None:
        try:
            args.plot.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            print(f"--plot: cannot create {args.plot}: {error}", file=sys.stderr)
            return 2
    scenario = PaperScenario(
        uncertainty_sign=args.sign,
        uncertainty_level=args.level,
        initial_state=args.initial_state,
        duration=args.duration,
        control_period=args.control_period,
        physics_step=args.physics_step or args.control_period,
        integrator=args.integrator,
        coulomb_sign=args.coulomb_sign,
        coulomb_model=args.coulomb_model,
        smc_gain=args.smc_gain,
        pd_smc_gain=args.pd_smc_gain,
    )
    results = run_benchmark(
        scenario, tuple(args.controllers), keep_logs=bool(args.plot)
    )
    print(format_report(scenario, results))
    if args.json is not None:
        args.json.write_text(json.dumps(to_json(scenario, results), indent=2))
    if args.plot is not None:
        for path in save_figures(results, args.plot):
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
