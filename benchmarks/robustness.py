"""Worst-case search against Monte Carlo, and the paper's margins, on two arms.

On the paper's SCARA (Section 6's gains, 1e-4 s, box +-15 % mass and
friction on every link) and on UR5 (the README's design: armature 0.05 kg
m^2, 1 kHz, mass and friction +-15 %, payload <= 1 kg on tool0), 2 s runs
judged by the design's default spec (settle time 1 s): for each law, the
worst spec violation found by the search with --budget runs against the
worst of --budget and of the larger Monte Carlo samples of the same box;
then the robustness margin of every law on the SCARA (the margin table of
the README and docs/paper.md), with the sufficient margin beside it. Every
figure is measured in this run; the JSON carries a ``targets`` list.

    python benchmarks/robustness.py [--json out.json] [--budget 256]

With ``--peers`` it compares the search instead with Monte Carlo, optuna's
TPE and nevergrad's NGOpt on SCARA boxes whose worst is known
(``benchmarks/search_peers.py``; ``--peers --make-reference`` rebuilds the
known worst cases in ``benchmarks/data/``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import contextmanager

import numpy as np

from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.errors import DesignWarning
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.outputs import atomic_write
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.robustness import TrackingSpec, robustness_margin, worst_case
from robust_ctrl.robustness.search import monte_carlo

LAWS = (
    "smc_sat",
    "pd_smc",
    "adaptive_additive",
    "adaptive_switching",
    "computed_torque",
)
DURATION = 2.0
#: Most of the laws must beat the large Monte Carlo sample too.
MOST = 0.6
#: The second margin's spec: this many times a law's nominal settled error.
DEGRADATION = 2.0


def scara() -> TrackingProblem:
    return PaperScenario(duration=DURATION).problem()


def ur5() -> TrackingProblem:
    robot = RobotModel.from_example_robot_data("ur5").with_armature(0.05)
    declared = UncertaintyDistribution(
        mass=0.15, friction=0.15, payload_frame="tool0", payload_mass=1.0
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignWarning)
        return TrackingProblem.for_robot(
            robot, uncertainty=declared, control_period=1e-3, duration=DURATION
        )


def finite(value: float) -> float | str:
    return value if math.isfinite(value) else "inf"


def compare(name: str, problem: TrackingProblem, args: argparse.Namespace) -> dict:
    spec = problem.spec or problem.design.default_spec()
    print(f"\n== {name}: {problem.design.basis.uncertainty}")
    print(f"   spec: {spec.describe()}")
    header = "".join(f"{'MC ' + str(n):>12}" for n in args.monte_carlo)
    print(f"   {'law':20}{'search':>12}{header}{'s/search run':>14}{'s/MC run':>10}")
    out = {}
    with executor(args) as pool:
        for law in args.laws:
            start = time.perf_counter()
            found = worst_case(
                problem,
                law,
                spec=spec,
                budget=args.budget,
                seed=args.seed,
                executor=pool,
                task_size=args.task_size,
            )
            search = time.perf_counter() - start
            start = time.perf_counter()
            # the first n draws of the largest sample are the campaign of n
            draws = monte_carlo(
                problem,
                law,
                spec=spec,
                runs=max(args.monte_carlo),
                seed=args.seed,
                executor=pool,
                task_size=args.task_size,
            )
            per_mc = (time.perf_counter() - start) / len(draws)
            sampled = {n: max(d.value for d in draws[:n]) for n in args.monte_carlo}
            per_search = search / found.evaluations
            print(
                f"   {law:20}{found.value:>12.4g}"
                + "".join(f"{v:>12.4g}" for v in sampled.values())
                + f"{per_search:>14.3g}{per_mc:>10.3g}"
            )
            out[law] = {
                "search": finite(found.value),
                "evaluations": found.evaluations,
                "member": found.describe(),
                "reason": found.row.get("spec_reason"),
                "monte_carlo": {str(n): finite(v) for n, v in sampled.items()},
                "seconds_per_search_run": per_search,
                "seconds_per_monte_carlo_run": per_mc,
            }
    return out


@contextmanager
def executor(args: argparse.Namespace) -> Iterator[Executor | None]:
    """A process pool of --workers (None: in this process), shut down after."""
    if args.workers <= 1:
        yield None
        return
    with ProcessPoolExecutor(args.workers) as pool:
        yield pool


def margins(problem: TrackingProblem, args: argparse.Namespace) -> dict:
    """Every law's margin under two specs: the design's, and 2x its own nominal error.

    The design's default spec is one bar for every law; the second asks how
    far the box can grow before a law's settled error doubles from what it
    achieves on the nominal arm (at least 1e-4 rad or m per joint).
    """
    common = problem.design.default_spec()
    out: dict = {"design_spec": common.describe(), "laws": {}}
    print(f"\n== margins on the SCARA (budget {args.margin_budget} per alpha)")
    with executor(args) as pool:
        for law in args.laws:
            out["laws"][law] = margins_of(problem, law, common, pool, args)
    return out


def margins_of(
    problem: TrackingProblem,
    law: str,
    common: TrackingSpec,
    pool: Executor | None,
    args: argparse.Namespace,
) -> dict:
    """One law's margin under the design's spec and under twice its nominal error."""
    nominal = problem.run(law, record="metrics").metrics.settled_max_error
    degraded = TrackingSpec(
        max_error=np.maximum(DEGRADATION * nominal, 1e-4),
        settle_time=common.settle_time,
        max_saturation=common.max_saturation,
    )
    entry = {}
    for name, spec in (("design_spec", common), ("twice_nominal", degraded)):
        start = time.perf_counter()
        margin = robustness_margin(
            problem,
            law,
            spec=spec,
            budget=args.margin_budget,
            seed=args.seed,
            executor=pool,
            task_size=args.task_size,
        )
        seconds = time.perf_counter() - start
        print(f"   [{name}] {margin}  [{margin.evaluations} runs, {seconds:.0f} s]")
        breaking = margin.breaking
        entry[name] = {
            "alpha": margin.alpha,
            "at_limit": margin.at_limit,
            "sufficient": margin.sufficient.alpha,
            "sufficient_text": str(margin.sufficient),
            "breaking_alpha": None if breaking is None else breaking.box.alpha,
            "breaking_reason": None
            if breaking is None
            else breaking.row.get("spec_reason"),
            "evaluations": margin.evaluations,
            "seconds": seconds,
        }
    entry["nominal_settled_max_error"] = nominal.tolist()
    return entry


def targets(results: dict) -> list[dict]:
    found = []
    for robot, laws in results["comparison"].items():
        beaten_large = 0
        for law, entry in laws.items():
            search = math.inf if entry["search"] == "inf" else entry["search"]
            sampled = [
                math.inf if v == "inf" else v for v in entry["monte_carlo"].values()
            ]
            found.append(
                {
                    "name": f"search_vs_monte_carlo.{robot}.{law}.same_budget",
                    "value": search - sampled[0],
                    "limit": 0.0,
                    "met": search >= sampled[0],
                }
            )
            beaten_large += search >= sampled[-1]
            ratio = (
                entry["seconds_per_search_run"] / entry["seconds_per_monte_carlo_run"]
            )
            found.append(
                {
                    "name": f"evaluation_cost.{robot}.{law}.vs_campaign_run",
                    "value": ratio,
                    "limit": 1.2,
                    "met": ratio <= 1.2,
                }
            )
        found.append(
            {
                "name": f"search_vs_monte_carlo.{robot}.largest_sample_beaten",
                "value": beaten_large / len(laws),
                "limit": MOST,
                "met": beaten_large / len(laws) >= MOST,
            }
        )
    found.append(
        {
            "name": "wall_time_s",
            "value": results["seconds"],
            "limit": 1500.0,
            "met": results["seconds"] <= 1500.0,
        }
    )
    return found


def main() -> None:
    if "--peers" in sys.argv[1:]:
        from search_peers import main as peers

        peers()
        return
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        epilog="With --peers: the search against Monte Carlo, TPE and NGOpt on "
        "boxes whose worst is known instead (--peers --help lists its options).",
    )
    parser.add_argument("--budget", type=int, default=256)
    parser.add_argument("--monte-carlo", type=int, nargs="+", default=[256, 1024])
    parser.add_argument("--margin-budget", type=int, default=64)
    parser.add_argument("--laws", nargs="+", default=list(LAWS))
    parser.add_argument("--robots", nargs="+", default=["scara", "ur5"])
    parser.add_argument("--no-margins", action="store_true")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--workers",
        type=int,
        default=2,
        help="process pool for the runs of search and Monte Carlo alike "
        "(1: in this process)",
    )
    parser.add_argument(
        "--task-size", type=int, default=8, help="runs per task on the pool"
    )
    parser.add_argument("--json", help="also write the results here")
    args = parser.parse_args()
    start = time.perf_counter()
    problems = {"scara": scara, "ur5": ur5}
    results: dict = {"comparison": {}}
    for name in args.robots:
        results["comparison"][name] = compare(name, problems[name](), args)
    if not args.no_margins:
        results["margins"] = margins(scara(), args)
    results["seconds"] = time.perf_counter() - start
    results["targets"] = targets(results)
    print(f"\nwall time {results['seconds']:.0f} s")
    for target in results["targets"]:
        print(
            f"  {target['name']}: {target['value']:.3g} (limit {target['limit']:g}) "
            + ("met" if target["met"] else "NOT MET")
        )
    if args.json:
        with atomic_write(args.json) as handle:
            json.dump(results, handle, indent=2)


if __name__ == "__main__":
    main()
