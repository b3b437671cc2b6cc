"""Section 7 of benchmarks/speed.py: per simulated second on the UR5 and the Kinova.

Example-robot-data's UR5 (computed torque, kp 100, kd 20, 0.1 sin t on every
joint, 1 kHz, no friction, the same URDF) against Drake, our automatic step
against its floor (the ABA calls it made and the law's own RNEA calls, each
at its C++ time), an 8-run batch against eight single calls (quiet, and
beside a spinning child pinned to core 0: section 9), and the Kinova Jaco2
(three continuous joints) on the same law and reference as figures.
"""

from __future__ import annotations

import copy
import functools
import math
import multiprocessing
import os
import re
import statistics
import time

import numpy as np
import pinocchio as pin
from speed_record import MEDIAN_OF, Record

from robust_ctrl.closed_loop.batch import Batch
from robust_ctrl.closed_loop.simulation import simulate_many
from robust_ctrl.engine.options import RunOptions
from robust_ctrl.engine.physics import usable_cores
from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.native import extension as native

#: The Drake comparison's case (issue 22): UR5, computed torque, 1 kHz.
UR5_KP, UR5_KD = 100.0, 20.0
UR5_AMPLITUDE = 0.1
UR5_PERIOD = 1e-3
#: Trajectory tolerance of the automatic step against the 1e-5 s RK4 run, rad.
UR5_ACCURACY = 1e-8
#: Runs of the batch-against-calls timing.
UR5_BATCH = 8


def ur5_urdf() -> str:
    """example-robot-data's UR5 URDF without its geometry (Drake needs no meshes)."""
    from example_robot_data.robots_loader import UR5Loader

    with open(UR5Loader().df_path, encoding="utf-8") as handle:
        text = handle.read()
    return re.sub(r"<(visual|collision)\b.*?</\1>", "", text, flags=re.DOTALL)


def drake_run(urdf: str, duration: float, time_step: float, logged: bool = True):
    """Drake's InverseDynamicsController on the UR5; returns (q log, wall s).

    ``time_step`` 0 is Drake's continuous plant under the default integrator
    (the controller evaluated at every stage); > 0 its discrete plant, the
    controller sampled once per step. With ``logged`` q is logged every
    control period (which makes the continuous integrator stop there, so
    it is timed unlogged, the q log then None).
    """
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.controllers import InverseDynamicsController
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput, Multiplexer, Sine

    def arm(step: float) -> MultibodyPlant:
        plant = MultibodyPlant(time_step=step)
        Parser(plant).AddModelsFromString(urdf, "urdf")
        plant.Finalize()
        return plant

    builder = DiagramBuilder()
    plant = builder.AddSystem(arm(time_step))
    nv = plant.num_velocities()
    control = builder.AddSystem(
        InverseDynamicsController(
            arm(0.0),
            kp=np.full(nv, UR5_KP),
            ki=np.zeros(nv),
            kd=np.full(nv, UR5_KD),
            has_reference_acceleration=True,
        )
    )
    sine = builder.AddSystem(
        Sine(np.full(nv, UR5_AMPLITUDE), np.ones(nv), np.zeros(nv))
    )
    desired = builder.AddSystem(Multiplexer([nv, nv]))
    builder.Connect(sine.get_output_port(0), desired.get_input_port(0))
    builder.Connect(sine.get_output_port(1), desired.get_input_port(1))
    builder.Connect(desired.get_output_port(0), control.get_input_port_desired_state())
    builder.Connect(
        sine.get_output_port(2), control.get_input_port_desired_acceleration()
    )
    builder.Connect(
        plant.get_state_output_port(), control.get_input_port_estimated_state()
    )
    builder.Connect(control.get_output_port_control(), plant.get_actuation_input_port())
    logger = (
        LogVectorOutput(plant.get_state_output_port(), builder, UR5_PERIOD)
        if logged
        else None
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant.SetPositionsAndVelocities(
        plant.GetMyMutableContextFromRoot(context),
        np.concatenate([np.zeros(nv), np.full(nv, UR5_AMPLITUDE)]),
    )
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    if logger is None:
        return None, wall
    return logger.FindLog(context).data()[:nv].T, wall


#: SMC on the same case (the floor's second law): gamma = kp / kd, a switching
#: gain of 2 N m under sgn.
UR5_GAMMA, UR5_SMC_GAIN = UR5_KP / UR5_KD, 2.0


@functools.cache
def ur5_problem(arm: str = "ur5", law: str = "computed_torque"):
    """Ours on the same case: the UR5, computed torque, 0.1 sin t, no friction.

    ``arm`` another example-robot-data arm on the same law and reference
    (about its neutral pose: the Kinova's continuous joints are (cos, sin));
    ``law`` ``"smc_sgn"`` for SMC (sgn switching) instead. Loaded once (a
    URDF takes a third of a second): each run resets its copy of the law.
    """
    from robust_ctrl.controllers.computed_torque import ComputedTorqueController
    from robust_ctrl.controllers.smc import SlidingModeController
    from robust_ctrl.model.nominal import NominalModel
    from robust_ctrl.reference.joint_space import Sinusoid

    robot = RobotModel.from_example_robot_data(arm)
    nv = robot.nv
    plant = Plant(RigidBodyDynamics(robot))
    if law == "smc_sgn":
        controller = SlidingModeController(
            NominalModel(robot),
            np.full(nv, UR5_GAMMA),
            np.full(nv, UR5_SMC_GAIN),
            switching="sign",
        )
    else:
        controller = ComputedTorqueController(
            NominalModel(robot), np.full(nv, UR5_KP), np.full(nv, UR5_KD)
        )
    if robot.nq == nv:
        reference = Sinusoid(np.zeros(robot.nq), np.full(nv, UR5_AMPLITUDE))
    else:
        reference = Sinusoid(
            pin.neutral(robot.model), np.full(nv, UR5_AMPLITUDE), model=robot.model
        )
    return plant, controller, reference


def ur5_options(**options) -> RunOptions:
    return RunOptions(control_period=UR5_PERIOD, check_period=False, **options)


def ours_ur5(duration: float, runs: int = 1, arm: str = "ur5", **options):
    """Our run on ``arm`` (``runs`` laws batched); (q log of the first, wall s)."""
    plant, law, reference = ur5_problem(arm)
    laws = [copy.deepcopy(law) for _ in range(runs)]
    start = time.perf_counter()
    outcome = simulate_many(
        plant, laws, reference, duration, options=ur5_options(**options)
    )
    wall = time.perf_counter() - start
    return outcome[0].q, wall


def drake_section(args, record: Record) -> None:
    """UR5 per simulated second: Drake, our automatic and fixed steps."""
    names = (
        "per_simulated_second.ur5.vs_drake_discrete",
        "per_simulated_second.ur5.auto_vs_fixed",
        "batch.ur5.8_runs_vs_8_calls",
    )
    limits = (0.4, 0.3, 0.6)
    print(
        "\n7. UR5, computed torque (kp 100, kd 20) on 0.1 sin t, 1 kHz, no "
        f"friction, {args.duration:g} s: per simulated second"
    )
    if not native.native_available():
        print("  native engine not built: skipped")
        for name, limit in zip(names, limits, strict=True):
            record.target(name, None, limit, "<=")
        return
    duration = args.duration
    reference, _ = ours_ur5(duration, physics_step=1e-5)
    rows: dict[str, tuple[float, float]] = {}

    def timed(label: str, run, unlogged=None) -> None:
        """Median of MEDIAN_OF of ``unlogged`` (else ``run``); the gap from ``run``."""
        log, wall = run()
        walls = [wall] if unlogged is None else []
        for _ in range(MEDIAN_OF - len(walls)):
            walls.append((unlogged or run)()[1])
        gap = float(np.abs(log - reference).max())
        rows[label] = (statistics.median(walls) / duration, gap)

    try:
        import pydrake  # noqa: F401

        have_drake = True
    except ImportError:
        have_drake = False
        print(
            "  pydrake not importable (pip install 'robust_ctrl[bench]'): Drake skipped"
        )
    if have_drake:
        urdf = ur5_urdf()
        for label, step in (
            ("Drake, continuous plant (default integrator)", 0.0),
            ("Drake, discrete plant 1 ms", UR5_PERIOD),
        ):
            timed(
                label,
                lambda s=step: drake_run(urdf, duration, s),
                lambda s=step: drake_run(urdf, duration, s, logged=False),
            )
    timed("ours, auto step", lambda: ours_ur5(duration, physics_step="auto"))
    timed("ours, RK4 1e-4 s", lambda: ours_ur5(duration, physics_step=1e-4))
    timed(
        "ours, semi-implicit Euler 1e-3 s",
        lambda: ours_ur5(duration, integrator="semi_implicit_euler"),
    )
    for label, (per_second, gap) in rows.items():
        print(
            f"  {label:<46}{per_second * 1e3:7.1f} ms per simulated s, "
            f"max |q - q(RK4 1e-5 s)| = {gap:.1e} rad"
        )
        record.figures[f"per_simulated_second.ur5.ms.{label}"] = per_second * 1e3
    kinova_section(duration, rows["ours, auto step"][0], record)
    auto, auto_gap = rows["ours, auto step"]
    accurate = auto_gap <= UR5_ACCURACY
    if not accurate:
        print(f"  auto step off the reference by more than {UR5_ACCURACY:g} rad")
    discrete = rows.get("Drake, discrete plant 1 ms")
    value = None
    if discrete is not None:
        value = (
            record.ratio(names[0], auto / discrete[0], None) if accurate else math.inf
        )
    print(
        f"  auto / Drake discrete = {'n/a' if value is None else f'{value:.2f}'} "
        f"({record.target(names[0], value, limits[0], '<=')})"
    )
    fixed = record.ratio(names[1], auto / rows["ours, RK4 1e-4 s"][0], None)
    value = fixed if accurate else math.inf
    print(
        f"  auto / fixed 1e-4 s = {fixed:.2f} "
        f"({record.target(names[1], value, limits[1], '<=')})"
    )
    ratio = record.ratio(names[2], batch_over_calls(duration), None)
    print(
        f"  {UR5_BATCH} runs as one batch ({usable_cores()} cores) / "
        f"{UR5_BATCH} single calls = {ratio:.2f} (median of {MEDIAN_OF}; "
        f"{record.target(names[2], ratio, limits[2], '<=')})"
    )
    floor_section(duration, record)


def batch_over_calls(duration: float) -> float:
    """Median of MEDIAN_OF rounds of (8-run batch) / (8 single calls), auto step.

    Each round times the batch and the calls one after the other, so that a
    change of the machine's load falls on both alike.
    """
    ratios = []
    for _ in range(MEDIAN_OF):
        batch = ours_ur5(duration, runs=UR5_BATCH, physics_step="auto")[1]
        calls = sum(
            ours_ur5(duration, physics_step="auto")[1] for _ in range(UR5_BATCH)
        )
        ratios.append(batch / calls)
    return statistics.median(ratios)


#: Most a period of the automatic step may cost over its floor (issue 31,
#: item 2): (wall time per period) / floor - 1.
FLOOR_LIMIT = 0.15
#: Calls of one C++ ABA or RNEA timing.
FLOOR_CALLS = 20_000


def cpp_times(body, r, tau) -> tuple[float, float]:
    """Seconds per C++ ABA call at (r.q, r.dq, tau) and RNEA call at r, best of 3."""
    return (
        min(body.time_aba(r.q, r.dq, tau, FLOOR_CALLS) for _ in range(3)),
        min(body.time_rnea(r.q, r.dq, r.ddq, FLOOR_CALLS) for _ in range(3)),
    )


def floor_section(duration: float, record: Record) -> None:
    """The automatic step's cost per period against its floor, per law.

    The floor is what a period really does: the ABA calls its physics made
    (``Stepper.aba_calls``: every stage of every substep tried, rejected
    ones included) and the law's own RNEA calls
    (:func:`robust_ctrl.native.nominal_calls`), each at its C++ time
    (``Body.time_aba``, ``Body.time_rnea``, no Python between calls). The
    wall time is the whole ``simulate_many`` call (set-up and recording in),
    median of MEDIAN_OF; the compiled loop's own share is a figure beside.
    """
    for law in ("computed_torque", "smc_sgn"):
        plant, controller, reference = ur5_problem("ur5", law)
        body = native.native_body(plant.dynamics.model)
        r = reference.sample(0.1)
        tau = body.rnea(r.q[None], r.dq[None], r.ddq[None])[0]

        periods = round(duration / UR5_PERIOD)
        rows = []  # per run: (wall s, loop s, aba s, rnea s, aba calls, rnea calls)
        for _ in range(MEDIAN_OF):
            aba_before, rnea_before = cpp_times(body, r, tau)
            counted = native.nominal_calls()
            laws = [copy.deepcopy(controller)]
            start = time.perf_counter()
            batch = Batch(
                plant,
                laws,
                reference,
                duration,
                None,
                None,
                ur5_options(physics_step="auto"),
            )
            batch.run()
            wall = time.perf_counter() - start
            made = native.nominal_calls()
            aba_after, rnea_after = cpp_times(body, r, tau)
            rows.append(
                (
                    wall / periods,
                    batch.loop.seconds / periods,
                    0.5 * (aba_before + aba_after),
                    0.5 * (rnea_before + rnea_after),
                    batch.physics.stepper.aba_calls(0) / periods,
                    sum(made[k] - counted.get(k, 0) for k in made) / periods,
                )
            )
        # each run over the floor at the C++ times measured around it
        overs = [w / (n * a + m * b) - 1.0 for w, _, a, b, n, m in rows]
        loop_overs = [x / (n * a + m * b) - 1.0 for _, x, a, b, n, m in rows]
        wall, loop, aba, rnea, aba_calls, rnea_calls = (
            statistics.median(column) for column in zip(*rows, strict=True)
        )
        floor = aba_calls * aba + rnea_calls * rnea
        key = f"per_period.ur5.auto.{law}"
        over = record.ratio(f"{key}.over_floor", statistics.median(overs), aba)
        loop_over = statistics.median(loop_overs)
        for name, value in (
            ("aba_calls", aba_calls),
            ("rnea_calls", rnea_calls),
            ("cpp_aba_us", aba * 1e6),
            ("cpp_rnea_us", rnea * 1e6),
            ("floor_us", floor * 1e6),
            ("wall_us", wall * 1e6),
            ("loop_us", loop * 1e6),
            ("loop_over_floor", loop_over),
            ("over_floor.min", min(overs)),
        ):
            record.figures[f"{key}.{name}"] = value
        print(
            f"  auto step, {law:<16}{wall * 1e6:6.2f} µs per period (loop "
            f"{loop * 1e6:.2f}) over its floor {floor * 1e6:.2f} µs = "
            f"{aba_calls:.2f} ABA x {aba * 1e6:.3f} + {rnea_calls:.2f} RNEA x "
            f"{rnea * 1e6:.3f} µs: {over:+.2f}, min {min(overs):+.2f} (loop alone "
            f"{loop_over:+.2f}; "
            f"{record.target(f'{key}.over_floor', over, FLOOR_LIMIT, '<=')})"
        )


#: Most an 8-run batch may cost over eight single calls while a child spins
#: on core 0 (issue 31, item 4).
BUSY_LIMIT = 1.0


def spin() -> None:
    """Hold core 0 until terminated."""
    os.sched_setaffinity(0, {0})
    while True:
        pass


def busy_section(args, record: Record) -> None:
    """Section 9: the 8-run batch against 8 single calls beside a busy core."""
    name = "batch.ur5.8_runs_vs_8_calls.busy_core"
    print(
        f"\n9. {UR5_BATCH} UR5 runs (section 7's, auto step) as one batch "
        "against single calls, a child spinning on core 0"
    )
    if not native.native_available() or usable_cores() < 2:
        print("  skipped: needs the native engine and two usable cores")
        record.target(name, None, BUSY_LIMIT, "<=")
        return
    child = multiprocessing.get_context("spawn").Process(target=spin, daemon=True)
    child.start()
    try:
        time.sleep(0.5)
        ratio = record.ratio(name, batch_over_calls(args.duration), None)
    finally:
        child.terminate()
        child.join()
    print(
        f"  batch / single calls = {ratio:.2f} (median of {MEDIAN_OF}; "
        f"{record.target(name, ratio, BUSY_LIMIT, '<=')}; the child's spin is "
        "in the load)"
    )


def kinova_section(duration: float, ur5_auto: float, record: Record) -> None:
    """The Kinova (3 continuous joints) on section 7's case, beside the UR5."""
    reference, _ = ours_ur5(duration, arm="kinova", physics_step=1e-5)
    per_second = {}
    for label, step in (("auto step", "auto"), ("RK4 1e-4 s", 1e-4)):
        log, wall = ours_ur5(duration, arm="kinova", physics_step=step)
        walls = [wall] + [
            ours_ur5(duration, arm="kinova", physics_step=step)[1]
            for _ in range(MEDIAN_OF - 1)
        ]
        per_second[label] = statistics.median(walls) / duration
        gap = float(np.abs(log - reference).max())
        print(
            f"  {'Kinova, ours, ' + label:<46}{per_second[label] * 1e3:7.1f} ms per "
            f"simulated s, max |q - q(RK4 1e-5 s)| = {gap:.1e} rad"
        )
        record.figures[f"per_simulated_second.kinova.ms.ours, {label}"] = (
            per_second[label] * 1e3
        )
    ratio = per_second["auto step"] / ur5_auto
    record.figures["per_simulated_second.kinova_over_ur5.auto"] = ratio
    fixed = per_second["auto step"] / per_second["RK4 1e-4 s"]
    record.figures["per_simulated_second.kinova.auto_vs_fixed"] = fixed
    print(
        f"  Kinova / UR5 per simulated second, auto step = {ratio:.2f}; "
        f"Kinova auto / fixed 1e-4 s = {fixed:.2f} (figures)"
    )
