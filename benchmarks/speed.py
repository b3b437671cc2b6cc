"""Simulation speed, printed as ratios measured side by side in one run.

    python benchmarks/speed.py [--duration 2] [--skip-mujoco] [--skip-campaign]

1. One closed-loop step against the bare ``pin.aba`` calls it makes.
2. Eight controllers batched through ``pin.abaInParallel`` against eight
   sequential runs.
3. MuJoCo (``pip install 'robust_ctrl[bench]'``) stepping the same URDF with the
   same Python controller and RK4 at the same step, checked to follow the same
   trajectory before it is timed.
4. Campaign throughput on 1 and 2 worker processes, and through Dask.
5. The whole IAE benchmark against the bare ABA calls it needs.

Timings are the best of a few repeats; the machine is shared and noisy, so
only ratios measured in the same run are meaningful.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from robust_ctrl.controllers.base import TrackingState
from robust_ctrl.controllers.factory import CONTROLLER_NAMES
from robust_ctrl.dynamics import RigidBodyDynamics
from robust_ctrl.montecarlo import UncertaintyDistribution, run_campaign
from robust_ctrl.paper import PaperScenario
from robust_ctrl.plant import Plant
from robust_ctrl.reference import ReferencePoint
from robust_ctrl.robots.scara import TABLE_2, scara_urdf_string
from robust_ctrl.simulation import simulate_many

REPEATS = 3
#: Draws of the throughput campaign: enough that pool start-up is amortised.
DRAWS = 24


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


def mujoco_run(problem, controller, duration):
    """The same closed loop stepped by MuJoCo's RK4; returns (q log, wall s)."""
    import mujoco

    f = (1.15, 1.15, 1.15, 1.0)
    urdf = scara_urdf_string(TABLE_2.scaled(mass=f, viscous=f, coulomb=f))
    model = mujoco.MjModel.from_xml_string(urdf)
    model.opt.timestep = problem.physics_step
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    model.opt.disableflags |= (
        mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT
    )
    # MuJoCo's frictionloss is another friction model: Coulomb goes through
    # qfrc_applied instead, its sign held over the step (as per_step here)
    coulomb = np.array(model.dof_frictionloss)
    model.dof_frictionloss[:] = 0.0
    data = mujoco.MjData(model)
    n = round(duration / problem.control_period)
    times = np.arange(n + 1) * problem.control_period
    q_ref, dq_ref, ddq_ref = problem.reference.sample_many(times)
    data.qpos[:], data.qvel[:] = problem.q0, problem.dq0
    log = np.empty((n + 1, 4))
    controller.reset()
    start = time.perf_counter()
    for k in range(n + 1):
        q, dq = data.qpos.copy(), data.qvel.copy()
        log[k] = q
        r = ReferencePoint(q_ref[k], dq_ref[k], ddq_ref[k])
        x = TrackingState(float(times[k]), q, dq, r, r.q - q, r.dq - dq)
        tau = controller.compute(x)
        if k == n:
            break
        controller.advance(x, problem.control_period)
        data.qfrc_applied[:] = tau - coulomb * np.sign(dq)
        mujoco.mj_step(model, data)
    return log, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--skip-mujoco", action="store_true")
    parser.add_argument("--skip-campaign", action="store_true")
    args = parser.parse_args()
    scenario = PaperScenario(duration=args.duration)
    problem = scenario.problem()
    steps = round(args.duration / problem.physics_step)
    aba = aba_call_time(problem.true.model)
    print(f"bare pin.aba call from Python: {aba * 1e6:.2f} µs")

    print("\n1. One closed loop (RK4, 4 ABA calls per step)")
    for name in ("pd", "adaptive_additive", "smc_sgn"):
        wall = best_of(lambda name=name: problem.run(name))
        per_step = wall / steps
        print(
            f"  {name:<20}{per_step * 1e6:8.1f} µs/step   {per_step / (4 * aba):5.1f}x "
            "its ABA calls (target <= 2x)"
        )

    print("\n2. Eight controllers on one plant")

    batched = best_of(lambda: problem.run_many(CONTROLLER_NAMES))
    sequential = best_of(lambda: [problem.run(n) for n in CONTROLLER_NAMES], 1)
    runs = len(CONTROLLER_NAMES)
    print(
        f"  sequential {sequential / (steps * runs) * 1e6:6.1f} µs per run-step, batched "
        f"{batched / (steps * runs) * 1e6:6.1f}: {sequential / batched:.2f}x faster"
    )
    print(
        f"  batched per run-step is {batched / (steps * runs) / (4 * aba):.1f}x the "
        "bare ABA calls of one run-step"
    )
    plant = problem.plant()
    parallel_plant = Plant(
        RigidBodyDynamics(problem.true, parallel_batches=True), plant.friction
    )
    parallel = best_of(
        lambda: simulate_many(
            parallel_plant,
            [problem.controller(n) for n in CONTROLLER_NAMES],
            problem.reference,
            args.duration,
            q0=problem.q0,
            dq0=problem.dq0,
        )
    )
    print(
        f"  batched through pin.abaInParallel: {parallel / (steps * runs) * 1e6:6.1f} µs "
        f"per run-step, {batched / parallel:.2f}x the row-by-row batch (not the "
        "default: its last bits differ from pin.aba)"
    )

    if not args.skip_mujoco:
        print("\n3. MuJoCo RK4 with the same Python controller (adaptive_additive)")
        ours = problem.run("adaptive_additive")
        wall_ours = best_of(lambda: problem.run("adaptive_additive"))
        log, _ = mujoco_run(
            problem, problem.controller("adaptive_additive"), args.duration
        )
        gap = np.abs(log - ours.q).max()
        print(
            f"  trajectory check: max |q_mujoco - q_pinocchio| = {gap:.2e} (tolerance 1e-6)"
        )
        if gap > 1e-6:
            print("  MISMATCH: timing skipped")
        else:
            wall_mj = min(
                mujoco_run(
                    problem, problem.controller("adaptive_additive"), args.duration
                )[1]
                for _ in range(REPEATS)
            )
            print(
                f"  per simulated second: ours {wall_ours / args.duration:.2f} s, MuJoCo "
                f"{wall_mj / args.duration:.2f} s: ours / MuJoCo = "
                f"{wall_ours / wall_mj:.2f} (target <= 1)"
            )

    if not args.skip_campaign:
        # one worker process per pool start: its import of Pinocchio is part of
        # the cost a user pays, amortised over the draws
        print(f"\n4. Campaign throughput ({DRAWS} draws x 2 controllers)")
        base = PaperScenario(duration=args.duration / 2).problem()
        dist = UncertaintyDistribution()
        controllers = ("smc_sgn", "adaptive_additive")
        walls = {}
        for workers in (1, 2):
            walls[workers] = best_of(
                lambda w=workers: run_campaign(
                    base, dist, controllers, DRAWS, seed=0, workers=w
                ),
                1,
            )
            print(f"  {workers} worker(s): {DRAWS / walls[workers]:.2f} draws/s")
        print(f"  2 vs 1 workers: {walls[1] / walls[2]:.2f}x (target >= 1.8x)")
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            print("  Dask: not installed (pip install 'robust_ctrl[dask]')")
        else:
            with (
                LocalCluster(
                    n_workers=2,
                    threads_per_worker=1,
                    host="127.0.0.1",
                    dashboard_address=None,
                ) as cluster,
                Client(cluster) as client,
            ):
                wall = best_of(
                    lambda: run_campaign(
                        base,
                        dist,
                        controllers,
                        DRAWS,
                        seed=0,
                        executor=client.get_executor(),
                    ),
                    1,
                )
            print(
                f"  Dask LocalCluster, 2 workers: {DRAWS / wall:.2f} draws/s "
                f"({walls[1] / wall:.2f}x one worker)"
            )

    print("\n5. The whole IAE benchmark (8 controllers x 6 s, batched)")
    full = PaperScenario().problem()
    wall = best_of(lambda: full.run_many(CONTROLLER_NAMES), 1)
    calls = 4 * round(full.duration / full.physics_step) * len(CONTROLLER_NAMES)
    print(
        f"  {wall:.1f} s for {calls / 1e6:.2f} M ABA calls ({calls * aba:.1f} s of bare "
        f"calls): {wall / (calls * aba):.1f}x (target <= 2x)"
    )


if __name__ == "__main__":
    main()
