"""Simulation speed, printed as ratios measured side by side in one run.

    python benchmarks/speed.py [--duration 2] [--skip-mujoco] [--skip-campaign]
                               [--skip-drake] [--only-compiled-loop]
                               [--only-drake] [--only-friction] [--json PATH]

Both physics engines run side by side: ``python`` (numpy around ``pin.aba``)
and ``native`` (the compiled ``robust_ctrl.native._stepper``), after a check that
they give the same trajectory.

1. One closed-loop step against the bare ``pin.aba`` calls it makes, and
   the same without the controller's own Python work.
2. Every registered controller (10) on one plant: sequential, batched row
   by row, through ``pin.abaInParallel``, natively on one and two threads.
3. MuJoCo (``pip install 'robust_ctrl[mujoco]'``) stepping the twin of the
   true arm (:func:`robust_ctrl.mujoco.run_in_mujoco`) with the same Python
   controller through ``OnlineController`` and RK4 at the same step, checked
   to follow the same trajectory before it is timed. Its time is MuJoCo's
   stepping plus the law's own compute + advance (the whole loop through
   ``OnlineController``, whose per-call checks cost more, printed beside).
4. Campaign throughput (64 draws x the 10 controllers, tasks of 16 draws) on 1
   and 2 worker processes and through Dask, and a worker's peak memory.
5. The whole IAE benchmark against the bare ABA calls it needs: its
   simulations, and the ``robust-ctrl benchmark`` command end to end.
6. The compiled loop against its physical limit: one run's cost per
   run-step (set-up included) over four ABA calls timed inside the
   extension (``Body.time_aba``, no Python in between), on the SCARA and
   on UR5; and a mixed batch (9 built-in laws + 1 user law in Python)
   against the all-built-in batch. ``--only-compiled-loop`` runs this
   section alone (about a minute).
7. Per simulated second on example-robot-data's UR5 (computed torque, kp
   100, kd 20, 0.1 sin t on every joint, 1 kHz, no friction, the same
   URDF): Drake's ``InverseDynamicsController`` on its continuous plant
   (default integrator, the controller evaluated at every stage) and on a
   1 ms discrete plant, when ``pydrake`` is importable (the ``bench``
   extra); ours with ``physics_step="auto"``, fixed RK4 1e-4 s and
   semi-implicit Euler 1e-3 s; each trajectory's max difference from a
   fixed 1e-5 s RK4 run; and an 8-run batch against eight single calls.
   Beside the UR5, as figures: the Kinova Jaco2 (three continuous joints,
   about its neutral pose) on the same law and reference, automatic and
   fixed RK4 1e-4 s steps, and its automatic step's cost over the UR5's.
   ``--only-drake`` runs this section alone, ``--skip-drake`` skips it.
8. The automatic step under Coulomb friction (issue 29's audit: UR5,
   armature 0.05, masses x 1.15, 1 kg payload, viscous 0.5 and Coulomb
   2 N m per joint, 1 kHz, computed torque, compiled engine): wall time per
   control period over one C++ ABA call, against ``FRICTION_BASELINE``
   (``benchmarks/friction_reference.py``),
   the same ratio on the code before Coulomb events were located to the
   tolerance (target: within 1.5x of it), and the same run without Coulomb
   friction beside it. ``--only-friction`` runs this section alone.

Timings are the best of a few repeats; the machine is shared and noisy, so
only ratios measured in the same run are meaningful. Each target of the speed
work is printed beside its figure: met or not, and by how much.

``--json PATH`` (checked before anything is timed) writes::

    {"conditions": {...}, "aba_call_s": s, "checks": {...},
     "ratios": {NAME: {"value": x, "aba_call_s": s or null}, ...},
     "figures": {NAME: x, ...},
     "targets": [{"name", "value", "limit", "comparison", "met"}, ...]}

where ``aba_call_s`` of a ratio is the bare ``pin.aba`` call time taken
around that timing (the mean of just before and just after; null for a ratio
of two of our own timings). ``conditions.load_average_1_min`` is the
machine's load at the start and at the end, ``conditions.sections`` each
section's before and after it: a section that ran with the load above
``LOAD_LIMIT`` (1.5) is run once more and its second figures kept
(``reruns`` 1), rather than failing; its load is reported either way.
``<law>`` is ``pd``, ``adaptive_additive`` or ``smc_sgn``, ``<engine>``
``python`` or ``native``. The ratios:

- ``closed_loop.<law>.<engine>``: wall time per step of one closed loop over
  its 4 bare ABA calls (natively the law runs compiled, in the loop);
  ``closed_loop_own_work_removed.<law>.python`` the same less the
  controller's own numpy compute + advance.
- ``eight_controllers.<row>``: per run-step over 4 ABA calls, ``<row>`` one of
  ``sequential_native``, ``batched_python_rows``,
  ``batched_python_aba_in_parallel``, ``batched_native_1_thread``,
  ``batched_native_2_threads``.
- ``mujoco.ours_over_mujoco.<engine>``: our wall time over MuJoCo's.
- ``campaign.per_run_step.1_worker``: one worker's wall time per run-step
  (pool start-up and each draw's set-up included) over 4 ABA calls, for a
  campaign of 64 draws x the 10 controllers x ``--duration`` in tasks of 16
  draws; ``campaign.2_over_1_workers``: throughput of 2 workers over 1;
  ``campaign.dask_over_1_worker``: a 2-worker Dask LocalCluster over 1 worker.
- ``iae_benchmark.simulations.<engine>``: the benchmark's 10 runs of 6 s over
  their bare ABA calls; ``iae_benchmark.command``: ``robust-ctrl benchmark``
  end to end, timed as a subprocess, over the same ABA calls.
- ``closed_loop.<robot>.<law>.vs_cpp_aba`` (``<robot>`` ``scara`` or
  ``ur5``): one native run's wall time per run-step, set-up included, over
  four C++ ABA calls timed in the extension; ``mixed_batch.vs_builtin``: the
  wall time of 9 built-in laws + 1 Python law over that of the 10 built-in
  laws, both batched on the native engine.

The figures: ``campaign.draws_per_s.1_worker``, ``campaign.draws_per_s.2_workers``,
``campaign.draws_per_s.dask``, ``campaign.worker_peak_rss_mib`` (peak
resident set of the worker of a one-worker campaign of one task, 16 draws x
10 controllers x 6 s, metrics only, run from a fresh interpreter, from
``resource.getrusage(RUSAGE_CHILDREN)``) and
``campaign.parent_peak_rss_mib`` (that interpreter's own). The checks:
``engines_max_q_gap_rad`` and ``mujoco_max_q_gap_rad``.

Targets: ``closed_loop.<law>.native`` <= 2.0, ``iae_benchmark.simulations.native``
<= 1.5, ``iae_benchmark.command`` <= 1.7, ``campaign.per_run_step.1_worker``
<= 1.0, ``campaign.2_over_1_workers`` >= 1.9, ``campaign.dask_over_1_worker``
>= 1.8, ``campaign.worker_peak_rss_mib`` <= 300 and
``mujoco.ours_over_mujoco.native`` <= 1.0,
``closed_loop.<robot>.pd.vs_cpp_aba`` and ``.adaptive_additive.`` <= 1.3,
``.smc_sgn.`` <= 1.45 (SMC also pays a nominal RNEA per period) and
``mixed_batch.vs_builtin`` <= 1.5. The Python engine's ratios of the same
names (``.python``) are figures, kept in ``figures`` beside ``ratios`` and
outside the target list: it is the fallback, not held to these. A target
whose section was skipped (or whose optional dependency is missing) has
``value`` and ``met`` null.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import math
import os
import platform
import subprocess
import sys
import time
import warnings

import numpy as np
import pinocchio as pin

from robust_ctrl.campaign.montecarlo import run_campaign
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.simulation import simulate_many
from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.controllers.base import Controller, TrackingState
from robust_ctrl.engine.options import RunOptions
from robust_ctrl.engine.physics import usable_cores
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.mujoco import run_in_mujoco
from robust_ctrl.native import extension as native
from robust_ctrl.outputs import atomic_write, check_output_file
from robust_ctrl.paper.scenario import PaperScenario

REPEATS = 3
#: Draws of the throughput campaign: two tasks of TASK_DRAWS per worker, so
#: that pool start-up is amortised and two workers share the work evenly.
DRAWS = 64
#: Draws per campaign task (the target is stated for tasks of >= 16).
TASK_DRAWS = 16
#: Duration of the runs whose worker memory is measured, in s (the paper's).
MEMORY_DURATION = 6.0
LAWS = ("pd", "adaptive_additive", "smc_sgn")
#: Targets of the compiled loop over four C++ ABA calls, per law.
VS_CPP_ABA = {"pd": 1.3, "adaptive_additive": 1.3, "smc_sgn": 1.45}
#: Calls of one C++ ABA timing (inside the extension).
CPP_ABA_CALLS = 200_000


class Record:
    """The ratios, figures and targets of one run, printed and kept for JSON."""

    def __init__(self) -> None:
        self.ratios: dict[str, dict[str, float | None]] = {}
        self.figures: dict[str, float] = {}
        self.targets: list[dict] = []
        #: per section: the 1-minute load before and after it, and its reruns
        self.loads: dict[str, dict[str, float]] = {}

    def ratio(self, name: str, value: float, aba: float | None) -> float:
        self.ratios[name] = {"value": value, "aba_call_s": aba}
        return value

    def target(
        self, name: str, value: float | None, limit: float | None, comparison: str
    ) -> str:
        """Record a target; returns its verdict for the printed line."""
        if value is None or limit is None:
            met = None
            verdict = "skipped" if value is None else "no limit"
        else:
            met = value <= limit if comparison == "<=" else value >= limit
            margin = abs(value / limit - 1.0) * 100.0
            side = "under" if value < limit else "over"
            verdict = (
                f"target {comparison} {limit:g}: {'met' if met else 'NOT met'}, "
                f"{margin:.0f}% {side} the limit"
            )
        self.targets.append(
            {
                "name": name,
                "value": value,
                "limit": limit,
                "comparison": comparison,
                "met": met,
            }
        )
        return verdict

    def engine_target(
        self, engine: str, name: str, value: float | None, limit: float, comparison: str
    ) -> str:
        """A target of the native engine; the Python engine's value is a figure.

        The Python engine is the fallback, not held to the speed targets: its
        ratio is kept among the figures (when measured), outside the targets.
        """
        if engine != "python":
            return self.target(name, value, limit, comparison)
        if value is None:
            return "skipped"
        self.figures[name] = value
        return "a figure: the Python engine has no target"


#: The 1-minute load average above which a section's figures are not trusted:
#: the section is run once more (and its load reported either way).
LOAD_LIMIT = 1.5


def measured(record: Record, name: str, section, skipped: bool = False) -> None:
    """Run ``section()``; once more if the load was above LOAD_LIMIT around it.

    The second run's ratios, figures and targets replace the first's; the
    load before and after the run kept is in ``record.loads[name]``. A
    ``skipped`` section only records its targets as skipped: no load.
    """
    if skipped:
        section()
        return
    for attempt in range(2):
        mark = len(record.targets)
        before = os.getloadavg()[0]
        section()
        after = os.getloadavg()[0]
        record.loads[name] = {"before": before, "after": after, "reruns": attempt}
        if max(before, after) <= LOAD_LIMIT or attempt == 1:
            break
        print(
            f"  (load {before:.2f} -> {after:.2f}, above {LOAD_LIMIT:g}: "
            f"section {name!r} once more)"
        )
        del record.targets[mark:]
    print(f"  (load {before:.2f} before, {after:.2f} after)")


def best_of(function, repeats: int = REPEATS) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def aba_call_time(model: pin.Model, calls: int = 20000) -> float:
    data = model.createData()
    rng = np.random.default_rng(0)
    q, v, tau = rng.uniform(-1, 1, (3, model.nv))

    def loop():
        for _ in range(calls):
            pin.aba(model, data, q, v, tau)

    return best_of(loop) / calls


def against_aba(model: pin.Model, timed):
    """(result of ``timed()``, bare ABA time measured just before and after).

    The machine's speed drifts by tens of percent over minutes, so each
    ratio gets its own baseline, taken around the timing it divides.
    """
    before = aba_call_time(model)
    result = timed()
    return result, 0.5 * (before + aba_call_time(model))


def controller_work(problem, name: str, steps: int) -> float:
    """Seconds per period of a controller's own compute + advance."""
    controller = problem.controller(name)
    r = problem.reference.sample(0.1)
    q, dq = r.q + 0.01, r.dq - 0.02
    x = TrackingState(0.1, q, dq, r, r.q - q, r.dq - dq)

    def loop():
        for _ in range(steps):
            controller.compute(x)
            controller.advance(x, problem.control_period)

    return best_of(loop) / steps


def run_with(problem, names, engine: str, threads: int | None = None):
    """Wall time of ``problem.run_many(names)`` on an engine (and thread count)."""
    staged = dataclasses.replace(problem, engine=engine, threads=threads)
    return best_of(lambda: staged.run_many(names))


#: Runs a one-worker campaign in a fresh interpreter; prints the peak RSS
#: (KiB) of its worker (its only child) and of itself. Its own is VmHWM, not
#: RUSAGE_SELF: Linux carries ru_maxrss across exec, so that would be the
#: size of the process that started it.
RSS_PROBE = """
import re, resource, sys
from pathlib import Path
from robust_ctrl.campaign.montecarlo import run_campaign
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.engine.options import RunOptions
from robust_ctrl.paper import PaperScenario
base = PaperScenario(duration=float(sys.argv[1])).problem()
run_campaign(base, UncertaintyDistribution(), sys.argv[3:], int(sys.argv[2]),
             seed=0, workers=1, task_size=int(sys.argv[2]))
own = re.search(r"VmHWM:\\s*(\\d+)", Path("/proc/self/status").read_text())
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, own.group(1))
"""


def campaign_peak_rss(duration: float, controllers, draws: int):
    """Peak RSS in MiB of a one-task campaign's worker process and of its parent.

    Measured in a fresh interpreter: a worker forked from this one would
    count this process's own memory (the logs above) as its own.
    """
    result = subprocess.run(
        [sys.executable, "-c", RSS_PROBE, str(duration), str(draws), *controllers],
        capture_output=True,
        text=True,
        check=True,
    )
    worker, parent = (int(v) / 1024 for v in result.stdout.split()[-2:])
    return worker, parent


def campaign_section(args, record: Record, model: pin.Model) -> None:
    """Campaign throughput on 1 and 2 workers and through Dask; worker memory."""
    # one worker process per pool start: its import of Pinocchio is part of
    # the cost a user pays, amortised over the draws
    controllers = tuple(CONTROLLER_NAMES)
    print(
        f"\n4. Campaign throughput ({DRAWS} draws x {len(controllers)} controllers "
        f"x {args.duration:g} s, tasks of {TASK_DRAWS} draws)"
    )
    base = PaperScenario(duration=args.duration).problem()
    dist = UncertaintyDistribution()
    run_steps = DRAWS * len(controllers) * round(base.duration / base.control_period)

    def campaign(**where):
        return run_campaign(
            base, dist, controllers, DRAWS, seed=0, task_size=TASK_DRAWS, **where
        )

    walls, abas = {}, {}
    for workers in (1, 2):
        walls[workers], abas[workers] = against_aba(
            model, lambda w=workers: best_of(lambda: campaign(workers=w), 1)
        )
        label = "1_worker" if workers == 1 else f"{workers}_workers"
        rate = record.figures[f"campaign.draws_per_s.{label}"] = DRAWS / walls[workers]
        print(f"  {workers} worker(s): {rate:.2f} draws/s")
    per_step = record.ratio(
        "campaign.per_run_step.1_worker",
        walls[1] / run_steps / (4 * abas[1]),
        abas[1],
    )
    print(
        f"  1 worker per run-step: {walls[1] / run_steps * 1e6:.1f} µs = "
        f"{per_step:.2f}x its 4 ABA calls "
        f"({record.target('campaign.per_run_step.1_worker', per_step, 1.0, '<=')})"
    )
    scaling = record.ratio("campaign.2_over_1_workers", walls[1] / walls[2], None)
    print(
        f"  2 vs 1 workers: {scaling:.2f}x "
        f"({record.target('campaign.2_over_1_workers', scaling, 1.9, '>=')})"
    )
    worker, parent = campaign_peak_rss(MEMORY_DURATION, controllers, TASK_DRAWS)
    record.figures["campaign.worker_peak_rss_mib"] = worker
    record.figures["campaign.parent_peak_rss_mib"] = parent
    print(
        f"  peak RSS of a worker running one task of {TASK_DRAWS} draws x "
        f"{len(controllers)} controllers x {MEMORY_DURATION:g} s (metrics only): "
        f"{worker:.0f} MiB, of the process that forked it {parent:.0f} MiB "
        f"({record.target('campaign.worker_peak_rss_mib', worker, 300.0, '<=')})"
    )
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        print("  Dask: not installed (pip install 'robust_ctrl[dask]')")
        record.target("campaign.dask_over_1_worker", None, 1.8, ">=")
        return
    with (
        LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        Client(cluster) as client,
    ):
        wall = best_of(lambda: campaign(executor=client.get_executor()), 1)
    record.figures["campaign.draws_per_s.dask"] = DRAWS / wall
    dask = record.ratio("campaign.dask_over_1_worker", walls[1] / wall, None)
    print(
        f"  Dask LocalCluster, 2 workers: {DRAWS / wall:.2f} draws/s = "
        f"{dask:.2f}x one worker "
        f"({record.target('campaign.dask_over_1_worker', dask, 1.8, '>=')})"
    )


# --- 7. Per simulated second on the UR5, against Drake -----------------------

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
    import re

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


def ur5_problem(duration: float, arm: str = "ur5"):
    """Ours on the same case: the UR5, computed torque, 0.1 sin t, no friction.

    ``arm`` another example-robot-data arm on the same law and reference
    (about its neutral pose: the Kinova's continuous joints are (cos, sin)).
    """
    from robust_ctrl.controllers.computed_torque import ComputedTorqueController
    from robust_ctrl.model.nominal import NominalModel
    from robust_ctrl.reference.joint_space import Sinusoid

    robot = RobotModel.from_example_robot_data(arm)
    nv = robot.nv
    plant = Plant(RigidBodyDynamics(robot))
    law = ComputedTorqueController(
        NominalModel(robot), np.full(nv, UR5_KP), np.full(nv, UR5_KD)
    )
    if robot.nq == nv:
        reference = Sinusoid(np.zeros(robot.nq), np.full(nv, UR5_AMPLITUDE))
    else:
        reference = Sinusoid(
            pin.neutral(robot.model), np.full(nv, UR5_AMPLITUDE), model=robot.model
        )
    return plant, law, reference


def ours_ur5(
    duration: float, runs: int = 1, calls: int = 1, arm: str = "ur5", **options
):
    """Our run on ``arm`` (``runs`` laws batched, ``calls`` times); (q log, wall s)."""
    plant, law, reference = ur5_problem(duration, arm)
    laws = [copy.deepcopy(law) for _ in range(runs)]

    def once():
        return simulate_many(
            plant,
            laws,
            reference,
            duration,
            options=RunOptions(
                control_period=UR5_PERIOD, check_period=False, **options
            ),
        )

    for _ in range(calls - 1):
        once()
    start = time.perf_counter()
    outcome = once()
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
        """Best of REPEATS of ``unlogged`` (else ``run``); the gap from ``run``."""
        log, wall = run()
        walls = [wall] if unlogged is None else []
        for _ in range(REPEATS - len(walls)):
            walls.append((unlogged or run)()[1])
        gap = float(np.abs(log - reference).max())
        rows[label] = (min(walls) / duration, gap)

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
    _, batch = ours_ur5(duration, runs=UR5_BATCH, calls=REPEATS, physics_step="auto")
    calls = min(
        sum(ours_ur5(duration, physics_step="auto")[1] for _ in range(UR5_BATCH))
        for _ in range(REPEATS)
    )
    ratio = record.ratio(names[2], batch / calls, None)
    print(
        f"  {UR5_BATCH} runs as one batch ({usable_cores()} cores) / "
        f"{UR5_BATCH} single calls = {ratio:.2f} "
        f"({record.target(names[2], ratio, limits[2], '<=')})"
    )


def kinova_section(duration: float, ur5_auto: float, record: Record) -> None:
    """The Kinova (3 continuous joints) on section 7's case, beside the UR5."""
    reference, _ = ours_ur5(duration, arm="kinova", physics_step=1e-5)
    per_second = {}
    for label, step in (("auto step", "auto"), ("RK4 1e-4 s", 1e-4)):
        log, wall = ours_ur5(duration, arm="kinova", physics_step=step)
        walls = [wall] + [
            ours_ur5(duration, arm="kinova", physics_step=step)[1]
            for _ in range(REPEATS - 1)
        ]
        per_second[label] = min(walls) / duration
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


class UserPD(Controller):
    """A user's own law (no batch, so no compiled twin): PD plus a tanh term."""

    def __init__(self, nv: int) -> None:
        self.nv = nv
        self.gamma = np.full(nv, 5.0)

    def compute(self, x: TrackingState) -> np.ndarray:
        S = self.gamma * x.e + x.de
        return 300.0 * x.e + 60.0 * x.de + 2.0 * np.tanh(S / 0.05)

    def velocity_gain(self, x: TrackingState) -> np.ndarray:
        return np.diag(np.full(self.nv, 60.0))


def cpp_aba_call_time(problem: TrackingProblem) -> float:
    """Seconds per frictionless ABA call of the true arm, timed in C++."""
    body = native.native_body(problem.true.model)
    r = problem.reference.sample(0.1)
    tau = problem.nominal_model().inverse_dynamics(r.q, r.dq, r.ddq)
    return min(body.time_aba(r.q, r.dq, tau, CPP_ABA_CALLS) for _ in range(REPEATS))


def compiled_loop_section(args, record: Record) -> None:
    """Section 6: the compiled loop against C++ ABA, and a mixed batch."""
    print("\n6. The compiled loop against four C++ ABA calls (one run, set-up in)")
    if not native.native_available():
        for robot in ("scara", "ur5"):
            for law, limit in VS_CPP_ABA.items():
                record.target(
                    f"closed_loop.{robot}.{law}.vs_cpp_aba", None, limit, "<="
                )
        record.target("mixed_batch.vs_builtin", None, 1.5, "<=")
        print("  skipped: the native engine was not built")
        return
    ur5 = RobotModel.from_example_robot_data("ur5").with_armature(0.05)
    problems = {
        "scara": PaperScenario(duration=args.duration).problem(),
        # the fixed RK4 step: four ABA calls per step is what the loop is held to
        # (the automatic step's cost per simulated second is section 7's)
        "ur5": TrackingProblem.for_robot(
            ur5, duration=args.duration, control_period=1e-3, physics_step=1e-4
        ),
    }
    for robot, problem in problems.items():
        steps = round(problem.duration / problem.physics_step)
        for law, limit in VS_CPP_ABA.items():
            aba = cpp_aba_call_time(problem)
            wall = run_with(problem, [law], "native", 1)
            aba = 0.5 * (aba + cpp_aba_call_time(problem))
            key = f"closed_loop.{robot}.{law}.vs_cpp_aba"
            ratio = record.ratio(key, wall / steps / (4 * aba), aba)
            print(
                f"  {robot:<6}{law:<18}{wall / steps * 1e6:6.2f} µs/step, C++ ABA "
                f"{aba * 1e6:.3f} µs: {ratio:.2f}x "
                f"({record.target(key, ratio, limit, '<=')})"
            )
    problem = problems["scara"]
    built_in = list(CONTROLLER_NAMES)
    mixed = [n for n in built_in if n != "pid"]

    def batch(user: bool) -> None:
        laws = [problem.controller(n) for n in (mixed if user else built_in)]
        if user:
            laws.append(UserPD(problem.nominal.nv))
        simulate_many(
            problem.plant(),
            laws,
            problem.reference,
            problem.duration,
            options=problem.options.replace(engine="native", threads=1),
        )

    # the user's law is said to run in Python, and the paper's gains' period
    # warnings are the benchmark's to print: neither is timed here
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        alone = best_of(lambda: batch(False))
        together = best_of(lambda: batch(True))
    ratio = record.ratio("mixed_batch.vs_builtin", together / alone, None)
    print(
        f"  mixed batch ({len(mixed)} built-in + 1 Python law) {together:.2f} s "
        f"against {len(built_in)} "
        f"built-in {alone:.2f} s: {ratio:.2f}x "
        f"({record.target('mixed_batch.vs_builtin', ratio, 1.5, '<=')})"
    )


def friction_section(args, record: Record) -> None:
    """Section 8: the automatic step under Coulomb friction, per C++ ABA call."""
    from friction_reference import FRICTION_BASELINE, audit_cost

    print("\n8. Automatic step under Coulomb friction (issue 29's audit, UR5)")
    key = "auto_step.ur5_coulomb.vs_cpp_aba"
    if not native.native_available():
        record.target(key, None, None, "<=")
        print("  skipped: the native engine was not built")
        return
    for coulomb in (0.0, 2.0):
        wall, aba, periods = audit_cost(args.duration, coulomb)
        ratio = wall / periods / aba
        name = key if coulomb else "auto_step.ur5_no_coulomb.vs_cpp_aba"
        record.ratio(name, ratio, aba)
        limit = None if FRICTION_BASELINE is None else 1.5 * FRICTION_BASELINE
        verdict = record.target(key, ratio, limit, "<=") if coulomb else "a figure"
        print(
            f"  Coulomb {coulomb:g} N m: {wall / periods * 1e6:7.1f} µs per period, "
            f"C++ ABA {aba * 1e6:.3f} µs: {ratio:6.1f} ABA calls ({verdict})"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--skip-mujoco", action="store_true")
    parser.add_argument("--skip-campaign", action="store_true")
    parser.add_argument("--skip-drake", action="store_true")
    parser.add_argument(
        "--only-drake", action="store_true", help="run section 7 alone (Drake)"
    )
    parser.add_argument(
        "--only-compiled-loop",
        action="store_true",
        help="run section 6 alone (the compiled loop's limits)",
    )
    parser.add_argument(
        "--only-friction",
        action="store_true",
        help="run section 8 alone (the automatic step under Coulomb friction)",
    )
    parser.add_argument(
        "--json", metavar="PATH", help="also write every ratio and target here"
    )
    args = parser.parse_args()
    try:
        json_path = (
            None if args.json is None else check_output_file(args.json, "--json")
        )
    except ConfigurationError as error:
        parser.error(str(error))
    if not native.native_available():
        print("native engine not built: only the Python engine is timed")
    engines = ("python", "native") if native.native_available() else ("python",)
    record = Record()
    checks: dict[str, float] = {}
    # a shared machine's other work makes every ratio noisy: say how busy
    load_before = os.getloadavg()[0]
    aba_first = None
    if args.only_drake:
        measured(record, "7. Drake", lambda: drake_section(args, record))
    elif args.only_compiled_loop:
        measured(
            record, "6. compiled loop", lambda: compiled_loop_section(args, record)
        )
    elif args.only_friction:
        measured(record, "8. friction", lambda: friction_section(args, record))
    else:
        aba_first = all_sections(args, record, checks, engines)
    if json_path is not None:
        document = {
            "conditions": {
                "duration_s": args.duration,
                "engines": list(engines),
                "campaign_draws": DRAWS,
                "repeats": REPEATS,
                "python": platform.python_version(),
                "pinocchio": pin.__version__,
                "cpus": os.cpu_count(),
                "load_average_1_min": [load_before, os.getloadavg()[0]],
                "only_compiled_loop": args.only_compiled_loop,
                "only_drake": args.only_drake,
                "only_friction": args.only_friction,
                "sections": record.loads,
            },
            "aba_call_s": aba_first,
            "checks": checks,
            "ratios": record.ratios,
            "figures": record.figures,
            "targets": record.targets,
        }
        with atomic_write(json_path) as handle:
            json.dump(document, handle, indent=2)
            handle.write("\n")
        print(f"\nwrote {json_path}")


def all_sections(args, record: Record, checks: dict, engines) -> float:
    """Sections 1 to 7; returns the first bare pin.aba call time, in s."""
    scenario = PaperScenario(duration=args.duration)
    problem = scenario.problem()
    steps = round(args.duration / problem.physics_step)
    model = problem.true.model
    aba_first = aba_call_time(model)
    print(f"bare pin.aba call from Python: {aba_first * 1e6:.2f} µs")

    names = list(CONTROLLER_NAMES)
    logs = {e: dataclasses.replace(problem, engine=e).run_many(names) for e in engines}
    gap = checks["engines_max_q_gap_rad"] = max(
        float(np.abs(a.q - b.q).max())
        for a, b in zip(logs["python"], logs[engines[-1]], strict=True)
    )
    print(
        f"engines agree: max |q_python - q_native| over {len(names)} runs = "
        f"{gap:.1e} rad"
    )

    def closed_loops() -> None:
        print("\n1. One closed loop (RK4, 4 ABA calls per step)")
        for name in LAWS:
            own = controller_work(problem, name, 20000)
            for engine in engines:
                wall, aba = against_aba(
                    model, lambda n=name, e=engine: run_with(problem, [n], e)
                )
                per_step = wall / steps
                key = f"closed_loop.{name}.{engine}"
                ratio = record.ratio(key, per_step / (4 * aba), aba)
                line = (
                    f"  {name:<18} {engine:<7}{per_step * 1e6:7.1f} µs/step = "
                    f"{ratio:4.1f}x its ABA calls "
                    f"({record.engine_target(engine, key, ratio, 2.0, '<=')})"
                )
                if engine == "python":
                    # natively the law is compiled: its numpy work is not run
                    bare = record.ratio(
                        f"closed_loop_own_work_removed.{name}.{engine}",
                        (per_step - own) / (4 * aba),
                        aba,
                    )
                    line += f"; without the controller's own {own * 1e6:.1f} µs: {bare:4.1f}x"
                print(line)

    measured(record, "1. one closed loop", closed_loops)

    def all_laws() -> None:
        print(f"\n2. {len(names)} controllers on one plant (per run-step)")
        runs = len(names)
        per = steps * runs
        aba_before = aba_call_time(model)
        rows = {
            "sequential_native": best_of(
                lambda: [
                    dataclasses.replace(problem, engine="native").run(n) for n in names
                ],
                1,
            )
            if "native" in engines
            else None,
            "batched_python_rows": run_with(problem, names, "python"),
        }
        plant = problem.plant()
        parallel_plant = Plant(
            RigidBodyDynamics(problem.true, parallel_batches=True), plant.friction
        )
        rows["batched_python_aba_in_parallel"] = best_of(
            lambda: simulate_many(
                parallel_plant,
                [problem.controller(n) for n in names],
                problem.reference,
                args.duration,
                q0=problem.q0,
                dq0=problem.dq0,
                engine="python",
            )
        )
        if "native" in engines:
            rows["batched_native_1_thread"] = run_with(problem, names, "native", 1)
            rows["batched_native_2_threads"] = run_with(problem, names, "native", 2)
        aba = 0.5 * (aba_before + aba_call_time(model))
        labels = {
            "sequential_native": "sequential, native",
            "batched_python_rows": "batched, python row by row",
            "batched_python_aba_in_parallel": "batched, python pin.abaInParallel",
            "batched_native_1_thread": "batched, native 1 thread (default)",
            "batched_native_2_threads": "batched, native 2 threads",
        }
        for key, wall in rows.items():
            if wall is not None:
                ratio = record.ratio(
                    f"eight_controllers.{key}", wall / per / (4 * aba), aba
                )
                print(
                    f"  {labels[key]:<36}{wall / per * 1e6:6.1f} µs = "
                    f"{ratio:4.1f}x the ABA calls of one run-step"
                )

    measured(record, "2. every law on one plant", all_laws)

    def mujoco() -> None:
        if args.skip_mujoco:
            for engine in engines:
                record.engine_target(
                    engine, f"mujoco.ours_over_mujoco.{engine}", None, 1.0, "<="
                )
        else:
            print("\n3. MuJoCo RK4 with the same Python controller (adaptive_additive)")
            ours = logs["python"][names.index("adaptive_additive")]
            log = run_in_mujoco(problem, "adaptive_additive", args.duration)
            gap = checks["mujoco_max_q_gap_rad"] = float(np.abs(log.q - ours.q).max())
            print(
                f"  trajectory check: max |q_mujoco - q_pinocchio| = {gap:.2e} (tolerance 1e-6)"
            )
            if gap > 1e-6:
                print("  MISMATCH: timing skipped")
                for engine in engines:
                    record.engine_target(
                        engine, f"mujoco.ours_over_mujoco.{engine}", None, 1.0, "<="
                    )
            else:
                fastest = min(
                    (
                        run_in_mujoco(problem, "adaptive_additive", args.duration)
                        for _ in range(REPEATS)
                    ),
                    key=lambda run: run.step_time,
                )
                # MuJoCo's side is its stepping plus the bare law's compute +
                # advance, as ours is: OnlineController's checks are a user loop's
                # cost, not the simulator's
                periods = round(args.duration / problem.control_period)
                law = periods * controller_work(problem, "adaptive_additive", periods)
                wall_mj = fastest.step_time + law
                print(
                    f"  MuJoCo's loop through OnlineController: "
                    f"{fastest.wall_time / args.duration:.3f} s per simulated second, "
                    f"of which mj_step {fastest.step_time / args.duration:.3f} s; "
                    f"with the bare law {wall_mj / args.duration:.3f} s"
                )
                for engine in engines:
                    wall = run_with(problem, ["adaptive_additive"], engine)
                    key = f"mujoco.ours_over_mujoco.{engine}"
                    ratio = record.ratio(key, wall / wall_mj, None)
                    print(
                        f"  per simulated second: ours ({engine}) {wall / args.duration:.3f} s, "
                        f"MuJoCo {wall_mj / args.duration:.3f} s: ours / MuJoCo = "
                        f"{ratio:.2f} ({record.engine_target(engine, key, ratio, 1.0, '<=')})"
                    )

    measured(record, "3. MuJoCo", mujoco, skipped=args.skip_mujoco)

    def campaign() -> None:
        if args.skip_campaign:
            record.target("campaign.per_run_step.1_worker", None, 1.0, "<=")
            record.target("campaign.2_over_1_workers", None, 1.9, ">=")
            record.target("campaign.worker_peak_rss_mib", None, 300.0, "<=")
            record.target("campaign.dask_over_1_worker", None, 1.8, ">=")
        else:
            campaign_section(args, record, model)

    measured(record, "4. campaign", campaign, skipped=args.skip_campaign)

    def iae_benchmark() -> None:
        print(f"\n5. The whole IAE benchmark ({len(names)} controllers x 6 s, batched)")
        full = PaperScenario().problem()
        calls = 4 * round(full.duration / full.physics_step) * len(names)
        for engine in engines:
            wall, aba = against_aba(model, lambda e=engine: run_with(full, names, e))
            key = f"iae_benchmark.simulations.{engine}"
            ratio = record.ratio(key, wall / (calls * aba), aba)
            print(
                f"  simulations, {engine:<7}{wall:5.1f} s = {ratio:.1f}x "
                f"its {calls / 1e6:.2f} M bare ABA calls ({calls * aba:.1f} s; "
                f"{record.engine_target(engine, key, ratio, 1.5, '<=')})"
            )
        command = [sys.executable, "-m", "robust_ctrl.cli", "benchmark"]

        def whole_command() -> float:
            start = time.perf_counter()
            subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
            return time.perf_counter() - start

        wall, aba = against_aba(model, whole_command)
        ratio = record.ratio("iae_benchmark.command", wall / (calls * aba), aba)
        print(
            f"  'robust-ctrl benchmark' end to end (import, runs, metrics, bounds, "
            f"report): {wall:.1f} s = {ratio:.1f}x "
            f"({record.target('iae_benchmark.command', ratio, 1.7, '<=')})"
        )

    measured(record, "5. IAE benchmark", iae_benchmark)

    measured(record, "6. compiled loop", lambda: compiled_loop_section(args, record))
    if args.skip_drake:
        for name, limit in (
            ("per_simulated_second.ur5.vs_drake_discrete", 0.4),
            ("per_simulated_second.ur5.auto_vs_fixed", 0.3),
            ("batch.ur5.8_runs_vs_8_calls", 0.6),
        ):
            record.target(name, None, limit, "<=")
    else:
        measured(record, "7. Drake", lambda: drake_section(args, record))
    measured(record, "8. friction", lambda: friction_section(args, record))
    return aba_first


if __name__ == "__main__":
    main()
