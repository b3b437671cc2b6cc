"""Each law's margin in motor lag and in delay, and its chattering, on two arms.

Not in the paper, whose torque reaches the joint at once. On the paper's
SCARA (Section 6's scenario, 6 s at 1e-4 s, the true arm's +15 %) and on
the README's UR5 (armature 0.05 kg m^2, true masses x1.15 and a 1 kg
payload on tool0, declared mass 0.15 and that payload, 2 s at 1 kHz), every
law keeps the gains designed for the ideal motor and is judged by the
design's default spec. For each law:

* the lag margin and the delay margin (:func:`motor_margin`: doubling from
  T / 4, then STEPS geometric bisection steps: the bracket's ends within a
  factor 2^(1 / 2^STEPS), 2.2 % for 5), every joint given the same motor;
* the chattering, per joint, as the share of the commanded torque's power
  above the motor's bandwidth 1 / (2 pi tau_m) over the last second (Welch):
  at the margin lag (where the 1 s window resolves its cutoff), at a typical
  current loop of tau_m = 1 ms (159 Hz), and on the ideal motor above the
  same 159 Hz (what the motor changes).

    python benchmarks/motor_margins.py [--json out/motor_margins.json]
        [--laws smc_sgn pd_smc] [--arms scara ur5] [--workers 2] [--steps 5]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from datetime import UTC, datetime
from functools import cache
from pathlib import Path

import numpy as np

from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.registry import controller_names
from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.errors import ControlPeriodWarning, DesignWarning, RunFailed
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import (
    UncertaintyDistribution,
    add_payload,
    scale_links,
)
from robust_ctrl.outputs import atomic_write
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.robustness import lag_chattering, motor_margin, with_motor_value
from robust_ctrl.robustness.motor_margin import CHATTERING_WINDOW

ARMS = ("scara", "ur5")
#: What each arm's true plant is, beside its design's declared uncertainty.
CONDITIONS = {
    "scara": "the paper's Section 6 (true arm +15 % on masses and friction)",
    "ur5": "the README's UR5 (true masses x1.15, 1 kg payload on tool0)",
}
#: The typical motor: a current loop of about 160 Hz.
TYPICAL_LAG = 1e-3
DEFAULT_STEPS = 5


@cache
def arm(name: str) -> TrackingProblem:
    """The study on ``name``, its spec the design's default."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignWarning)
        if name == "scara":
            problem = PaperScenario().problem()
        else:
            robot = RobotModel.from_example_robot_data("ur5").with_armature(0.05)
            true = add_payload(scale_links(robot, mass=np.full(6, 1.15)), "tool0", 1.0)
            declared = UncertaintyDistribution(
                mass=0.15, payload_frame="tool0", payload_mass=1.0
            )
            problem = TrackingProblem.for_robot(
                robot,
                true=true,
                uncertainty=declared,
                control_period=1e-3,
                duration=2.0,
            )
    if problem.spec is None:
        problem = dataclasses.replace(problem, spec=problem.design.default_spec())
    return problem


def worst(
    shares: np.ndarray | None, log: SimulationLog, names: tuple[str, ...]
) -> dict | None:
    """The largest share and the largest RMS above the cutoff, each with its joint.

    The RMS above the cutoff is sqrt(share x the command's variance over the
    window), N m (N on a prismatic joint): Welch's spectrum sums to about
    the variance, so it is the amplitude of what the motor cannot follow.
    """
    if shares is None:
        return None
    last = log.t >= log.t[-1] - CHATTERING_WINDOW - 0.5 * (log.t[1] - log.t[0])
    rms = np.sqrt(shares * log.tau[last].var(axis=0))
    j, k = int(np.argmax(shares)), int(np.argmax(rms))
    return {
        "max": float(shares[j]),
        "joint": names[j],
        "rms_max": float(rms[k]),
        "rms_joint": names[k],
        "per_joint": shares.tolist(),
        "rms_above_per_joint": rms.tolist(),
    }


def chattering_at(problem: TrackingProblem, law: str, lag: float) -> dict:
    """The run with ``lag`` s on every joint (0: the ideal motor), read at 1 ms."""
    study = with_motor_value(problem, "lag", lag)
    (outcome,) = study.run_many([law], record="full")
    if isinstance(outcome, RunFailed):
        return {"passed": False, "failed": str(outcome), "chattering": None}
    assert isinstance(outcome, SimulationLog)
    return {
        "passed": study.verdict(outcome).passed,
        "chattering": worst(
            lag_chattering(outcome, TYPICAL_LAG), outcome, problem.nominal.dof_names
        ),
    }


def one_law(task: tuple[str, str, int]) -> dict:
    """Every figure of one law on one arm."""
    name, law, steps = task
    # the design's notices (the paper's layer on joint 4 is beyond its
    # period's limit) are the design's own table, not this one's
    warnings.simplefilter("ignore", DesignWarning)
    warnings.simplefilter("ignore", ControlPeriodWarning)
    problem = arm(name)
    start = time.perf_counter()
    found = {}
    for quantity in ("lag", "delay"):
        found[quantity] = motor_margin(problem, law, quantity, steps=steps)
    lag = found["lag"]
    at_margin = None
    if lag.chattering is not None:
        # the margin's log is not kept by the search: its run again, to read
        (log,) = with_motor_value(problem, "lag", lag.margin).run_many([law])
        assert isinstance(log, SimulationLog)
        at_margin = worst(lag.chattering, log, problem.nominal.dof_names)
    return {
        "arm": name,
        "law": law,
        **{
            q: {
                "margin": m.margin,
                "failing": m.failing,
                "largest": m.largest,
                "runs": m.runs,
                "tried": [list(pair) for pair in m.tried],
            }
            for q, m in found.items()
        },
        "chattering_at_margin": at_margin,
        "at_typical_lag": chattering_at(problem, law, TYPICAL_LAG),
        "ideal_motor": chattering_at(problem, law, 0.0),
        "seconds": time.perf_counter() - start,
    }


def ms(value: float | None) -> str:
    return "-" if value is None else f"{1e3 * value:.3g} ms"


def share(entry: dict | None) -> str:
    if entry is None:
        return "-"
    return (
        f"{entry['max']:.2f} {entry['joint'].removesuffix('_joint')}, "
        f"{entry['rms_max']:.2g} {entry['rms_joint'].removesuffix('_joint')}"
    )


def table(name: str, rows: list[dict]) -> None:
    problem = arm(name)
    spec = problem.spec
    assert spec is not None
    print(
        f"\n== {name}: {CONDITIONS[name]}, T = {problem.control_period:g} s, "
        f"{problem.duration:g} s"
    )
    print(f"   spec: {spec.describe()}")
    print(
        f"   {'law':20}{'lag margin':>12}{'fails at':>11}{'delay margin':>14}"
        f"{'fails at':>11}  {'chat. margin':40}{'chat. 1 ms':40}{'ideal >159Hz':40}"
    )
    for row in rows:
        lag, delay = row["lag"], row["delay"]
        ideal_fails = lag["margin"] == 0.0 and lag["failing"] == 0.0
        typical = row["at_typical_lag"]
        at_1ms = share(typical["chattering"]) + ("" if typical["passed"] else "*")
        margins = (
            f"{'fails with the ideal motor':>48}"
            if ideal_fails
            else f"{ms(lag['margin']):>12}{ms(lag['failing']):>11}"
            f"{ms(delay['margin']):>14}{ms(delay['failing']):>11}"
        )
        print(
            f"   {row['law']:20}{margins}"
            f"  {share(row['chattering_at_margin']):40} {at_1ms:40} "
            f"{share(row['ideal_motor']['chattering']):40}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--laws", nargs="+", default=list(controller_names()))
    parser.add_argument("--arms", nargs="+", default=list(ARMS), choices=ARMS)
    parser.add_argument("--steps", type=int, default=DEFAULT_STEPS)
    parser.add_argument(
        "--workers", type=int, default=2, help="processes, one law at a time each"
    )
    parser.add_argument("--json", help="also write the results here")
    args = parser.parse_args()
    unknown = sorted(set(args.laws) - set(controller_names()))
    if unknown:
        parser.error(f"--laws: unknown {unknown}; known {list(controller_names())}")
    if args.steps < 1 or args.workers < 1:
        parser.error("--steps and --workers must be >= 1")
    if args.json and Path(args.json).is_dir():
        parser.error(f"--json: {args.json} is a folder")
    start = time.perf_counter()
    load = os.getloadavg()
    tasks = [(name, law, args.steps) for name in args.arms for law in args.laws]
    if args.workers == 1:
        rows = [one_law(t) for t in tasks]
    else:
        with ProcessPoolExecutor(args.workers) as pool:
            rows = list(pool.map(one_law, tasks))
    seconds = time.perf_counter() - start
    for name in args.arms:
        table(name, [r for r in rows if r["arm"] == name])
    print(
        "\n   chattering: the largest joint's share of the commanded torque's power "
        "above 1 / (2 pi tau_m) over the last second (Welch) and its joint, then the "
        "largest RMS above the cutoff (N m; N on a prismatic joint) and its joint, "
        "at the margin lag "
        "(- where the window cannot resolve its cutoff), at tau_m = 1 ms (159 Hz; "
        "* the run fails its spec there), and on the ideal motor above 159 Hz"
    )
    print(
        f"\nwall time {seconds:.0f} s on {args.workers} worker(s), load average "
        f"{load[0]:.1f} at the start, {os.getloadavg()[0]:.1f} at the end "
        f"({os.cpu_count()} cores); bisection: {args.steps} steps, bracket within "
        f"{100 * (2 ** (1 / 2**args.steps) - 1):.1f} %"
    )
    if args.json:
        results = {
            "date": datetime.now(UTC).isoformat(timespec="seconds"),
            "machine": f"{platform.machine()} {platform.processor()} "
            f"{os.cpu_count()} cores, Python {sys.version.split()[0]}",
            "load_average": [load[0], os.getloadavg()[0]],
            "seconds": seconds,
            "workers": args.workers,
            "steps": args.steps,
            "typical_lag": TYPICAL_LAG,
            "rows": rows,
        }
        with atomic_write(args.json) as handle:
            json.dump(results, handle, indent=2)


if __name__ == "__main__":
    main()
