"""Section 4 of benchmarks/speed.py: campaign throughput and a worker's memory.

A campaign of DRAWS draws x every registered controller on 1 and 2 worker
processes and through a 2-worker Dask LocalCluster, against the bare ABA
calls it needs, and the peak memory of a worker running one task.
"""

from __future__ import annotations

import subprocess
import sys

import pinocchio as pin
from speed_record import Record, against_aba, best_of

from robust_ctrl.campaign.montecarlo import run_campaign
from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.paper.scenario import PaperScenario

#: Draws of the throughput campaign: two tasks of TASK_DRAWS per worker, so
#: that pool start-up is amortised and two workers share the work evenly.
DRAWS = 64
#: Draws per campaign task (the target is stated for tasks of >= 16).
TASK_DRAWS = 16
#: Duration of the runs whose worker memory is measured, in s (the paper's).
MEMORY_DURATION = 6.0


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
