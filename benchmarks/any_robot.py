"""The controllers on real arms at 1 kHz, gains designed from a declared uncertainty.

For UR5, UR10 and Panda (fingers locked), each with 0.05 kg m^2 of armature on
every joint: the true plant has every link 15 % heavier and carries a 1 kg
payload on its last frame; the design knows only the nominal arm and the
declared set (mass and friction +-15 %, payload <= 1 kg on that frame); the
controllers run at 1 kHz over a physics step of 1e-4 s for 2 s. Printed: the
max |e| after 1 s per controller beside its target, and the binding
constraints of the design report. Then the same arms without armature, and
the Talos arm (gripper locked), whose reference is infeasible.

    python benchmarks/any_robot.py [--robots ur5 ur10 panda talos_arm]
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.controllers.registry import label
from robust_ctrl.errors import (
    DesignWarning,
    InfeasibleReferenceError,
    SimulationDiverged,
)
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import (
    UncertaintyDistribution,
    add_payload,
    scale_links,
)

PERIOD = 1e-3
DURATION = 2.0
SETTLED = 1.0
ARMATURE = 0.05
#: (payload frame, locked joints) per robot.
ROBOTS = {
    "ur5": ("tool0", None),
    "ur10": ("tool0", None),
    "panda": ("panda_hand_tcp", ["panda_finger_joint1", "panda_finger_joint2"]),
    "talos_arm": ("gripper_left_motor_single_link", ["gripper_left_joint"]),
}
#: Targets of max |e| after 1 s, in rad.
TARGETS = {
    "smc_sat": 1e-2,
    "adaptive_additive": 5e-2,
    "adaptive_switching": 5e-2,
    "computed_torque": 5e-2,
}


def study(name: str, armature: float) -> None:
    frame, locked = ROBOTS[name]
    robot = RobotModel.from_example_robot_data(name, locked_joints=locked)
    if armature > 0.0:
        robot = robot.with_armature(armature)
    true = add_payload(
        scale_links(robot, mass=np.full(len(robot.joint_names), 1.15)), frame, 1.0
    )
    declared = UncertaintyDistribution(
        mass=0.15,
        friction=0.15,
        payload_frame=frame,
        payload_mass=1.0,
        inertia_scaling="none",
    )
    print(
        f"\n== {name}, armature {armature:g} kg m^2 (armature in the URDF: "
        f"{np.array2string(np.array(robot.model.armature), precision=3)})"
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DesignWarning)
        problem = TrackingProblem.for_robot(
            robot,
            true=true,
            uncertainty=declared,
            control_period=PERIOD,
            duration=DURATION,
        )
    for warning in caught:
        print(f"  design: {warning.message}")
    design = problem.design
    print(
        f"  control period {problem.control_period:g} s, physics step "
        f"{problem.physics_step:g} s"
    )
    for law, report in design.laws.items():
        capped = [
            j
            for j, b in zip(design.joint_names, report.binding, strict=True)
            if b == "zoh"
        ]
        print(
            f"  {law:20s} T lambda_max {report.zoh:5.3f}  binding: "
            + (f"rate caps {', '.join(capped)}" if capped else "bandwidth and layer")
        )
    try:
        outcomes = problem.run_many(list(CONTROLLER_NAMES))
    except InfeasibleReferenceError as error:
        print(f"  not run: {error}")
        return
    print(f"  {'controller':34s}{'max|e| after 1 s':>18s}{'target':>10s}  met")
    for law, outcome in zip(CONTROLLER_NAMES, outcomes, strict=True):
        target = TARGETS.get(law)
        if isinstance(outcome, SimulationDiverged):
            print(f"  {label(law):34s}{'diverged':>18s}  {outcome}")
            continue
        late = outcome.t >= SETTLED
        error = float(np.abs(outcome.e[late]).max())
        verdict = "" if target is None else ("yes" if error <= target else "NO")
        shown = "" if target is None else f"{target:g}"
        print(f"  {label(law):34s}{error:>18.3g}{shown:>10s}  {verdict}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--robots",
        nargs="+",
        default=list(ROBOTS),
        choices=list(ROBOTS),
        help="arms to study (default: all)",
    )
    args = parser.parse_args()
    for name in args.robots:
        if name != "talos_arm":
            study(name, ARMATURE)
    for name in args.robots:
        if name != "talos_arm":
            study(name, 0.0)
    if "talos_arm" in args.robots:
        study("talos_arm", 0.0)


if __name__ == "__main__":
    main()
