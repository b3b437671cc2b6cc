"""Continuous joints in the compiled loop: the Kinova Jaco2 beside the UR5.

    python benchmarks/continuous_joints.py [--duration 2] [--json PATH]

The Kinova (example-robot-data's ``kinova``: ``JointModelRUBZ`` on joints 1,
4 and 6, nq 9, nv 6) and the UR5 (six bounded revolute joints), both with
rotors of 0.05 kg m^2, each a designed 1 kHz problem
(``TrackingProblem.for_robot``), computed torque, on the native engine; the
true arm either the nominal one (``exact``: frictionless) or 10 % heavier
with 1-3 N m of Coulomb and 0.5-2 N m s / rad of viscous friction (``off``:
the automatic step locates the velocity sign changes). Per arm, plant and
physics step (automatic, fixed RK4 1e-4 s), the wall time per control
period of one run, set-up included, with:

- ``compiled``: the law's compiled twin in the compiled loop;
- ``python law``: the same law object with its twin withheld (its numpy
  batch, called back from the compiled loop every period), as a user's own
  law runs;
- ``python rows``: every row in Python (``Batch._compiled_loop`` patched to
  decline, the physics still compiled): what a continuous-joint arm ran
  before the compiled loop took continuous joints (robust_ctrl 0.2.0).

Beside them, the C++ ABA call of the arm (``Body.time_aba``, no Python in
between) and the automatic step's substeps per period. Timings are the best
of ``REPEATS``; only ratios taken in the same run mean anything on a shared
machine, so the 1-minute load average is printed before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import time
import warnings
from contextlib import nullcontext
from unittest import mock

import numpy as np

from robust_ctrl.closed_loop.batch import Batch
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.computed_torque import (
    ComputedTorqueBatch,
    ComputedTorqueController,
)
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import scale_links
from robust_ctrl.native import extension as native
from robust_ctrl.outputs import atomic_write, check_output_file

REPEATS = 3
#: Calls of one C++ ABA timing (inside the extension).
CPP_ABA_CALLS = 200_000
ARMS = ("kinova", "ur5")
PLANTS = ("exact", "off")
STEPS = {"auto": "auto", "rk4_1e-4": 1e-4}
#: How each row runs the law: (twin withheld, every row in Python).
WAYS = {
    "python rows": (False, True),
    "python law": (True, False),
    "compiled": (False, False),
}


class TwinlessBatch(ComputedTorqueBatch):
    """Computed torque's numpy batch without its twin (no ``TWIN`` of its own)."""


class PythonComputedTorque(ComputedTorqueController):
    """Computed torque whose batch has no compiled twin: its law runs in Python."""

    @classmethod
    def batch(cls, controllers):
        return TwinlessBatch(controllers)


def problem_of(arm: str, plant: str, duration: float) -> TrackingProblem:
    """The designed 1 kHz problem on ``arm``, its true arm ``plant``."""
    robot = RobotModel.from_example_robot_data(arm).with_armature(0.05)
    true = robot
    if plant == "off":
        true = scale_links(robot, mass=np.full(robot.nv, 1.1))
        true.model.friction[:] = np.linspace(1.0, 3.0, robot.nv)
        true.model.damping[:] = np.linspace(0.5, 2.0, robot.nv)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the design's period warnings
        return TrackingProblem.for_robot(
            robot, true, control_period=1e-3, duration=duration
        )


def law_of(problem: TrackingProblem, python: bool):
    """A fresh computed-torque law of ``problem``; twinless with ``python``."""
    law = problem.controller("computed_torque")
    if python:
        # the same gains and nominal model; only the batch (so the twin) differs
        law.__class__ = PythonComputedTorque
    return law


def timed_run(
    problem: TrackingProblem, python: bool, rows: bool, step
) -> tuple[float, object]:
    """Best wall time of REPEATS runs (fresh law each), and the last log."""
    walls, log = [], None
    for _ in range(REPEATS):
        law = law_of(problem, python)
        declined = (
            mock.patch.object(Batch, "_compiled_loop", lambda self: None)
            if rows
            else nullcontext()
        )
        with warnings.catch_warnings(), declined:
            warnings.simplefilter("ignore")  # the twin withheld is said
            start = time.perf_counter()
            log = problem.run(law, engine="native", physics_step=step)
            walls.append(time.perf_counter() - start)
    return min(walls), log


def cpp_aba(problem: TrackingProblem) -> float:
    """Seconds per frictionless ABA call of the true arm, timed in C++."""
    body = native.native_body(problem.true.model)
    r = problem.reference.sample(0.1)
    tau = problem.nominal_model().inverse_dynamics(r.q, r.dq, r.ddq)
    return min(body.time_aba(r.q, r.dq, tau, CPP_ABA_CALLS) for _ in range(REPEATS))


def section(arm: str, plant: str, duration: float, figures: dict) -> None:
    """Time one arm on one plant at every step and way; into ``figures``."""
    problem = problem_of(arm, plant, duration)
    periods = round(duration / problem.options.control_period)
    aba = cpp_aba(problem)
    figures[f"{arm}.cpp_aba_us"] = aba * 1e6
    print(
        f"\n{arm}, {plant} plant (nq {problem.nominal.nq}, nv "
        f"{problem.nominal.nv}): C++ ABA {aba * 1e6:.2f} µs"
    )
    for step_name, step in STEPS.items():
        per = {}
        for label, (python, rows) in WAYS.items():
            wall, log = timed_run(problem, python, rows, step)
            per[label] = wall / periods
            name = label.replace(" ", "_")
            figures[f"{arm}.{plant}.{step_name}.{name}_us_per_period"] = (
                per[label] * 1e6
            )
            substeps = getattr(log, "substeps", None)
            extra = (
                ""
                if substeps is None
                else f", {substeps.mean:.2f} substeps/period "
                f"({substeps.rejected} rejected)"
            )
            print(
                f"  {step_name:<9}{label:<12}{per[label] * 1e6:8.1f} µs/period{extra}"
            )
        for label in ("python rows", "python law"):
            ratio = per[label] / per["compiled"]
            name = label.replace(" ", "_")
            figures[f"{arm}.{plant}.{step_name}.{name}_over_compiled"] = ratio
            print(f"  {step_name:<9}{label} / compiled = {ratio:.1f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--json", metavar="PATH", help="also write the figures here")
    args = parser.parse_args()
    try:
        json_path = (
            None if args.json is None else check_output_file(args.json, "--json")
        )
    except ConfigurationError as error:
        parser.error(str(error))
    if not native.native_available():
        parser.error("the native engine was not built: nothing to compare")
    load_before = os.getloadavg()[0]
    print(
        f"computed torque, 1 kHz, {args.duration:g} s, native engine; "
        f"load {load_before:.2f} (1 min) on {os.cpu_count()} cores"
    )
    figures: dict[str, float] = {}
    for plant in PLANTS:
        for arm in ARMS:
            section(arm, plant, args.duration, figures)
    print()
    for plant in PLANTS:
        for way in WAYS:
            name = way.replace(" ", "_")
            ratio = (
                figures[f"kinova.{plant}.auto.{name}_us_per_period"]
                / figures[f"ur5.{plant}.auto.{name}_us_per_period"]
            )
            figures[f"kinova_over_ur5.{plant}.auto.{name}"] = ratio
            print(f"Kinova / UR5 per period, {plant} plant, auto, {way}: {ratio:.2f}x")
    load_after = os.getloadavg()[0]
    print(f"load {load_after:.2f} (1 min) after")
    if json_path is not None:
        payload = {
            "conditions": {
                "duration_s": args.duration,
                "load_average_1_min": [load_before, load_after],
                "cores": os.cpu_count(),
            },
            "figures": {k: float(np.round(v, 6)) for k, v in figures.items()},
        }
        with atomic_write(json_path) as out:
            out.write(json.dumps(payload, indent=2) + "\n")


if __name__ == "__main__":
    main()
