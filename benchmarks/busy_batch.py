"""Eight runs as one batch against eight single calls, quiet and beside a busy core.

    python benchmarks/busy_batch.py [--duration 2] [--repeats 3]

Eight all-compiled runs of the paper's SCARA (the registered laws in turn,
the native engine, fixed RK4) as one ``simulate_many`` batch on two threads,
against the same eight runs as eight single calls (one thread each), timed
side by side: first on the quiet machine, then while a child process spins
on core 0 (pinned there with ``os.sched_setaffinity``), the way other work
holds a core of a shared machine. A batch's threads must never make it
slower than its runs one after another (issue 31, item 4): targets 0.6x
quiet and 1.0x busy. The 1-minute load is printed before and after each
half; the best of ``--repeats`` timings is kept.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import time
import warnings

from robust_ctrl.closed_loop.simulation import simulate_many
from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.paper.scenario import PaperScenario

RUNS = 8
#: Targets of batch / singles, quiet and with core 0 held.
TARGETS = {"quiet": 0.6, "busy": 1.0}


def spin() -> None:
    """Hold core 0 until terminated."""
    os.sched_setaffinity(0, {0})
    while True:
        pass


def best_of(functions, repeats: int) -> list[float]:
    """Best wall time of each of ``functions`` over ``repeats`` rounds, in s.

    Each round calls every function once, in turn: a change of the machine's
    load during the timing falls on all of them alike.
    """
    times = [[] for _ in functions]
    for _ in range(repeats):
        for function, kept in zip(functions, times, strict=True):
            start = time.perf_counter()
            function()
            kept.append(time.perf_counter() - start)
    return [min(kept) for kept in times]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="s per run")
    parser.add_argument("--repeats", type=int, default=3, help="timings kept best of")
    args = parser.parse_args()
    if args.duration <= 0 or args.repeats < 1:
        parser.error("--duration must be > 0 and --repeats >= 1")
    if len(os.sched_getaffinity(0)) < 2:
        parser.error("needs two usable cores")
    problem = PaperScenario(duration=args.duration).problem()
    names = [CONTROLLER_NAMES[i % len(CONTROLLER_NAMES)] for i in range(RUNS)]
    options = problem.options.replace(engine="native", threads=2)

    def batch() -> None:
        laws = [problem.controller(n) for n in names]
        simulate_many(
            problem.plant(), laws, problem.reference, problem.duration, options=options
        )

    def singles() -> None:
        for n in names:
            simulate_many(
                problem.plant(),
                [problem.controller(n)],
                problem.reference,
                problem.duration,
                options=options,
            )

    ratios = {}
    with warnings.catch_warnings():
        # the paper's gains' period warnings are not what is timed here
        warnings.simplefilter("ignore")
        batch()
        for half in ("quiet", "busy"):
            child = None
            if half == "busy":
                child = multiprocessing.get_context("spawn").Process(
                    target=spin, daemon=True
                )
                child.start()
                time.sleep(0.5)
            before = os.getloadavg()[0]
            try:
                together, alone = best_of([batch, singles], args.repeats)
            finally:
                if child is not None:
                    child.terminate()
                    child.join()
            after = os.getloadavg()[0]
            ratios[half] = together / alone
            verdict = "met" if ratios[half] <= TARGETS[half] else "NOT met"
            print(
                f"{half:<6} batch of {RUNS} {together:6.2f} s, {RUNS} single calls "
                f"{alone:6.2f} s: {ratios[half]:.2f}x (target <= {TARGETS[half]:g}: "
                f"{verdict}; load {before:.2f} -> {after:.2f})"
            )


if __name__ == "__main__":
    main()
