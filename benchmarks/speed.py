"""Simulation speed, printed as ratios measured side by side in one run.

    python benchmarks/speed.py [--duration 2] [--skip-mujoco] [--skip-campaign]
                               [--skip-drake] [--only-compiled-loop]
                               [--only-drake] [--only-friction] [--json PATH]

Run it with the checkout first on the path (``PYTHONPATH=.``, or from an
install of it): as a script, its own folder comes first, not the current one.
Both physics engines run side by side: ``python`` (numpy around ``pin.aba``)
and ``native`` (the compiled ``robust_ctrl.native._stepper``), after a check that
they give the same trajectory.

1. One closed-loop step against the bare ``pin.aba`` calls it makes, and
   the same without the controller's own Python work.
2. Every registered controller (``CONTROLLER_NAMES``) on one plant:
   sequential, batched row by row, through ``pin.abaInParallel``, natively
   on one and two threads.
3. MuJoCo (``pip install 'robust_ctrl[mujoco]'``) stepping the twin of the
   true arm (:func:`robust_ctrl.mujoco.run_in_mujoco`) with the same Python
   controller through ``OnlineController`` and RK4 at the same step, checked
   to follow the same trajectory before it is timed. Its time is MuJoCo's
   stepping plus the law's own compute + advance (the whole loop through
   ``OnlineController``, whose per-call checks cost more, printed beside).
4. Campaign throughput (64 draws x every registered controller, tasks of 16
   draws) on 1 and 2 worker processes and through Dask, and a worker's peak
   memory.
5. The whole IAE benchmark against the bare ABA calls it needs: its
   simulations, and the ``robust-ctrl benchmark`` command end to end.
6. The compiled loop per RK4 step against its physical limit, four ABA
   calls timed inside the extension (``Body.time_aba``, no Python in
   between), on the SCARA and on the UR5: the time one run spends in the
   compiled loop (``SlicedLoop.seconds``) per step, and beside it the whole
   run's (set-up, the reference's sampling and the recording in); and a
   mixed batch (every built-in law but PID + 1 user law in Python) against
   the all-built-in batch. ``--only-compiled-loop`` runs this section alone
   (about a minute).
7. Per simulated second on example-robot-data's UR5 (computed torque, kp
   100, kd 20, 0.1 sin t on every joint, 1 kHz, no friction, the same
   URDF): Drake's ``InverseDynamicsController`` on its continuous plant
   (default integrator, the controller evaluated at every stage) and on a
   1 ms discrete plant, when ``pydrake`` is importable (the ``bench``
   extra); ours with ``physics_step="auto"``, fixed RK4 1e-4 s and
   semi-implicit Euler 1e-3 s; each trajectory's max difference from a
   fixed 1e-5 s RK4 run; an 8-run batch against eight single calls; and
   the automatic step's cost per period against its floor, for computed
   torque and SMC (sgn, gamma 5, k 2 N m): the ABA calls its physics made
   (``Stepper.aba_calls``, rejected substeps included) and the law's RNEA
   calls (:func:`robust_ctrl.native.nominal_calls`), each at its C++ time
   (``Body.time_aba``, ``Body.time_rnea``). Beside the UR5, as figures: the
   Kinova Jaco2 (three continuous joints, about its neutral pose) on the
   same law and reference, automatic and fixed RK4 1e-4 s steps, and its
   automatic step's cost over the UR5's.
8. The automatic step under Coulomb friction (issue 29's audit: UR5,
   armature 0.05, masses x 1.15, 1 kg payload, viscous 0.5 and Coulomb
   2 N m per joint, 1 kHz, computed torque, compiled engine): wall time per
   control period over one C++ ABA call, against ``FRICTION_BASELINE``
   (``benchmarks/friction_reference.py``),
   the same ratio on the code before Coulomb events were located to the
   tolerance (target: within 1.5x of it), and the same run without Coulomb
   friction beside it. ``--only-friction`` runs this section alone.
9. Section 7's 8-run batch against eight single calls while a child process
   spins on core 0 (pinned there), the way other work holds a core of a
   shared machine; last, so that no other section's load reading carries
   its spinner. ``--only-drake`` runs sections 7 and 9 alone,
   ``--skip-drake`` skips them.

Targets are the median of ``MEDIAN_OF`` (5) timings (those of issue 31) or
the best of ``REPEATS`` (3), the Python engine's figures one timing; the machine is shared and noisy, so only ratios measured
in the same run are meaningful. Each target of the speed work is printed
beside its figure: met or not, and by how much; the last line gives the
script's wall time and the sections that ran above the load limit.

``--json PATH`` (checked before anything is timed) writes::

    {"conditions": {...}, "aba_call_s": s, "checks": {...},
     "ratios": {NAME: {"value": x, "aba_call_s": s or null}, ...},
     "figures": {NAME: x, ...},
     "targets": [{"name", "value", "limit", "comparison", "met", "section"}, ...]}

where ``aba_call_s`` of a ratio is the bare ABA call time taken around that
timing (the mean of just before and just after; from Python for sections 1
to 5, in C++ for 6 and 7; null for a ratio of two of our own timings).
``conditions.load_average_1_min`` is the machine's load at the start and at
the end, ``conditions.sections`` each section's before and after it and its
wall time (``seconds``) and ``others``, the cores other processes kept busy
meanwhile (``speed_record.other_work``): a section that ran with the load
above ``LOAD_LIMIT`` (1.5) while other work took more than
``OTHER_WORK_LIMIT`` (0.5) of a core is run once more and its second
figures kept (``reruns`` 1, the first run's load and time as
``first_run``), rather than failing; its load is reported either way, and
``conditions.sections_above_load_limit`` lists the sections whose kept run
was still disturbed so (section 9 is never rerun: its spinning child is its
own load, and counts as this script's work). Each
target names its ``section``. ``conditions.wall_time_s`` is the script's.
``<law>`` is ``pd``, ``adaptive_additive`` or ``smc_sgn``, ``<engine>``
``python`` or ``native``. The ratios:

- ``closed_loop.<law>.<engine>``: wall time per step of one closed loop over
  its 4 bare ABA calls (natively the law runs compiled, in the loop);
  ``closed_loop_own_work_removed.<law>.python`` the same less the
  controller's own numpy compute + advance.
- ``every_controller.<row>``: per run-step over 4 ABA calls, ``<row>`` one of
  ``sequential_native``, ``batched_python_rows``,
  ``batched_python_aba_in_parallel``, ``batched_native_1_thread``,
  ``batched_native_2_threads``.
- ``mujoco.ours_over_mujoco.<engine>``: our wall time over MuJoCo's.
- ``campaign.per_run_step.1_worker``: one worker's wall time per run-step
  (pool start-up and each draw's set-up included) over 4 ABA calls, for a
  campaign of 64 draws x every controller x ``--duration`` in tasks of 16
  draws; ``campaign.2_over_1_workers``: throughput of 2 workers over 1;
  ``campaign.dask_over_1_worker``: a 2-worker Dask LocalCluster over 1 worker.
- ``iae_benchmark.simulations.<engine>``: the benchmark's runs of 6 s (one
  per controller) over their bare ABA calls; ``iae_benchmark.command``:
  ``robust-ctrl benchmark`` end to end, timed as a subprocess, over the same
  ABA calls.
- ``closed_loop.<robot>.<law>.vs_cpp_aba`` (``<robot>`` ``scara`` or
  ``ur5``): one native run's time in the compiled loop per RK4 step over
  four C++ ABA calls timed in the extension (the whole run's, set-up in, is
  the figure ``<name>.whole_run``); ``mixed_batch.vs_builtin``: the wall
  time of the built-in laws but PID + 1 Python law over that of every
  built-in law, both batched on the native engine.
- ``per_simulated_second.ur5.vs_drake_discrete`` and ``.auto_vs_fixed``:
  the automatic step's wall time per simulated second over Drake's discrete
  plant's and over our fixed RK4 1e-4 s step's;
  ``batch.ur5.8_runs_vs_8_calls`` (``.busy_core``: section 9's) an 8-run
  batch over eight single calls.
- ``per_period.ur5.auto.<ur5 law>.over_floor`` (``<ur5 law>``
  ``computed_torque`` or ``smc_sgn``): the whole run's wall time per period
  over its floor, less 1; the floor's parts are figures of the same stem
  (``.aba_calls`` and ``.rnea_calls`` per period, ``.cpp_aba_us``,
  ``.cpp_rnea_us``, ``.floor_us``, ``.wall_us``, ``.loop_us``: the compiled
  loop's share, and ``.loop_over_floor``).

The figures also hold ``campaign.draws_per_s.1_worker``,
``campaign.draws_per_s.2_workers``, ``campaign.draws_per_s.dask``,
``campaign.worker_peak_rss_mib`` (peak resident set of the worker of a
one-worker campaign of one task, 16 draws x every controller x 6 s, metrics
only, run from a fresh interpreter, from
``resource.getrusage(RUSAGE_CHILDREN)``), ``campaign.parent_peak_rss_mib``
(that interpreter's own), the milliseconds per simulated second of section
7's rows (``per_simulated_second.ur5.ms.<row>``, and the Kinova's
``per_simulated_second.kinova.ms.<row>``), and the Kinova's automatic step
over the UR5's (``per_simulated_second.kinova_over_ur5.auto``) and over its
fixed step (``per_simulated_second.kinova.auto_vs_fixed``). The checks:
``engines_max_q_gap_rad`` and ``mujoco_max_q_gap_rad``.

Targets: ``closed_loop.<law>.native`` <= 2.0, ``iae_benchmark.simulations.native``
<= 1.5, ``iae_benchmark.command`` <= 1.7, ``campaign.per_run_step.1_worker``
<= 1.0, ``campaign.2_over_1_workers`` >= 1.9, ``campaign.dask_over_1_worker``
>= 1.8, ``campaign.worker_peak_rss_mib`` <= 300,
``mujoco.ours_over_mujoco.native`` <= 1.0,
``closed_loop.<robot>.pd.vs_cpp_aba`` and ``.adaptive_additive.`` <= 1.15,
``.smc_sgn.`` <= 1.25 (SMC also pays a nominal RNEA per period),
``mixed_batch.vs_builtin`` <= 1.5,
``per_simulated_second.ur5.vs_drake_discrete`` <= 0.4, ``.auto_vs_fixed``
<= 0.3, ``batch.ur5.8_runs_vs_8_calls`` <= 0.6 (``.busy_core`` <= 1.0) and
``per_period.ur5.auto.<ur5 law>.over_floor`` <= 0.15. The Python engine's
ratios of the same names (``.python``) are figures, kept in ``figures``
beside ``ratios`` and outside the target list: it is the fallback, not held
to these. A target whose section was skipped (or whose optional dependency
is missing) has ``value`` and ``met`` null.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import subprocess
import sys
import time
import warnings

import numpy as np
import pinocchio as pin
from speed_campaign import DRAWS, campaign_section
from speed_record import (
    LOAD_LIMIT,
    MEDIAN_OF,
    REPEATS,
    Record,
    aba_call_time,
    against_aba,
    best_of,
    disturbed_sections,
    measured,
)
from speed_ur5 import busy_section, drake_section

from robust_ctrl.closed_loop.batch import Batch
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.simulation import simulate_many
from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.controllers.base import Controller, TrackingState
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.mujoco import run_in_mujoco
from robust_ctrl.native import extension as native
from robust_ctrl.outputs import atomic_write, check_output_file
from robust_ctrl.paper.scenario import PaperScenario

LAWS = ("pd", "adaptive_additive", "smc_sgn")
#: Targets of the compiled loop per RK4 step over four C++ ABA calls, per law
#: (issue 31, item 3; SMC also pays a nominal RNEA per period).
VS_CPP_ABA = {"pd": 1.15, "adaptive_additive": 1.15, "smc_sgn": 1.25}
#: Calls of one C++ ABA timing (inside the extension).
CPP_ABA_CALLS = 20_000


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


#: Timings of a Python-engine figure (it has no target): one, the slowest runs.
PYTHON_REPEATS = 1


def run_with(problem, names, engine: str, threads: int | None = None):
    """Wall time of ``problem.run_many(names)`` on an engine (and thread count).

    The best of REPEATS natively, one run on the Python engine (a figure).
    """
    staged = dataclasses.replace(problem, engine=engine, threads=threads)
    repeats = PYTHON_REPEATS if engine == "python" else REPEATS
    return best_of(lambda: staged.run_many(names), repeats)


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


def loop_and_run(problem: TrackingProblem, law: str) -> dict[str, list[float]]:
    """MEDIAN_OF native runs of ``law``, each over four C++ ABA calls per step.

    The run is ``problem.run_many([law])`` on one thread, its batch built here
    so that the time spent in its compiled loop (``SlicedLoop.seconds``:
    without the reference's sampling and the recording around it) can be read.
    Each run's ratio takes the C++ ABA call time measured just before and
    just after it: a shared machine's speed drifts within seconds.

    Returns:
        ``"loop"`` and ``"whole_run"`` ratios, one per run, and ``"aba"``,
        the ABA call times, in s.
    """
    steps = round(problem.duration / problem.physics_step)
    cpp_aba = cpp_aba_timer(problem)
    out: dict[str, list[float]] = {"loop": [], "whole_run": [], "aba": []}
    for _ in range(MEDIAN_OF):
        before = cpp_aba()
        start = time.perf_counter()
        plant, laws = problem.closed_loops([law])
        batch = Batch(
            plant,
            laws,
            problem.reference,
            problem.duration,
            problem.q0,
            problem.dq0,
            problem.options.replace(engine="native", threads=1),
        )
        batch.run()
        wall = time.perf_counter() - start
        aba = 0.5 * (before + cpp_aba())
        out["loop"].append(batch.loop.seconds / steps / (4 * aba))
        out["whole_run"].append(wall / steps / (4 * aba))
        out["aba"].append(aba)
    return out


def cpp_aba_timer(problem: TrackingProblem):
    """A function: seconds per frictionless ABA call of the true arm, timed in C++."""
    body = native.native_body(problem.true.model)
    r = problem.reference.sample(0.1)
    tau = problem.nominal_model().inverse_dynamics(r.q, r.dq, r.ddq)
    return lambda: min(
        body.time_aba(r.q, r.dq, tau, CPP_ABA_CALLS) for _ in range(REPEATS)
    )


def compiled_loop_section(args, record: Record) -> None:
    """Section 6: the compiled loop against C++ ABA, and a mixed batch."""
    print("\n6. The compiled loop per RK4 step against four C++ ABA calls (one run)")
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
        for law, limit in VS_CPP_ABA.items():
            runs = loop_and_run(problem, law)
            aba = statistics.median(runs["aba"])
            key = f"closed_loop.{robot}.{law}.vs_cpp_aba"
            ratio = record.ratio(key, statistics.median(runs["loop"]), aba)
            low = record.figures[f"{key}.min"] = min(runs["loop"])
            whole = record.figures[f"{key}.whole_run"] = statistics.median(
                runs["whole_run"]
            )
            print(
                f"  {robot:<6}{law:<18}{ratio * 4 * aba * 1e6:6.2f} µs/step, C++ ABA "
                f"{aba * 1e6:.3f} µs: {ratio:.2f}x, min {low:.2f}x "
                f"({record.target(key, ratio, limit, '<=')}); the whole run, "
                f"set-up and recording in: {whole:.2f}x"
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
        "--only-drake",
        action="store_true",
        help="run sections 7 and 8 alone (Drake, the UR5's floor, a busy core)",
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
    started = time.perf_counter()
    aba_first = None
    if args.only_drake:
        measured(record, "7. Drake", lambda: drake_section(args, record))
        measured(record, "9. busy core", lambda: busy_section(args, record), busy=True)
    elif args.only_compiled_loop:
        measured(
            record, "6. compiled loop", lambda: compiled_loop_section(args, record)
        )
    elif args.only_friction:
        measured(record, "8. friction", lambda: friction_section(args, record))
    else:
        aba_first = all_sections(args, record, checks, engines)
    wall = time.perf_counter() - started
    loaded = disturbed_sections(record)
    print(
        f"\n{wall / 60:.1f} min; sections run above load {LOAD_LIMIT:g} with "
        f"other work: {', '.join(loaded) or 'none'}"
    )
    if json_path is not None:
        document = {
            "conditions": {
                "duration_s": args.duration,
                "engines": list(engines),
                "campaign_draws": DRAWS,
                "repeats": REPEATS,
                "median_of": MEDIAN_OF,
                "wall_time_s": wall,
                "load_limit": LOAD_LIMIT,
                "sections_above_load_limit": loaded,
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
    """Sections 1 to 8; returns the first bare pin.aba call time, in s."""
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
            ),
            PYTHON_REPEATS,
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
                    f"every_controller.{key}", wall / per / (4 * aba), aba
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
            ("per_period.ur5.auto.computed_torque.over_floor", 0.15),
            ("per_period.ur5.auto.smc_sgn.over_floor", 0.15),
            ("batch.ur5.8_runs_vs_8_calls.busy_core", 1.0),
        ):
            record.target(name, None, limit, "<=")
    else:
        measured(record, "7. Drake", lambda: drake_section(args, record))
    measured(record, "8. friction", lambda: friction_section(args, record))
    if not args.skip_drake:
        measured(record, "9. busy core", lambda: busy_section(args, record), busy=True)
    return aba_first


if __name__ == "__main__":
    main()
