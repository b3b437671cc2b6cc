"""How high any search can expect to get on the viscous box's upper plateau.

The viscous box of ``search_peers.py`` (super-twisting, four viscous
coefficients in 2.5-7.5 N m s/rad) has its worst on a plateau whose top
carries ripples of about 1e-4 from one 0.02 step to the next, the law's
discrete chatter. There, the best of a search is close to the best of so
many draws on the plateau. This script draws ``--draws`` uniform points in
the plateau's top region (unit coordinates: the first two in 0.42-0.58,
the third, which changes nothing, in 0-1, the fourth in 0.15-0.30) and
prints, for k draws, the expected best (resampled without replacement) and
the 5-95 % range of a mean of five such bests: what a five-seed comparison
of two methods that each put k of their runs there can show.

    python benchmarks/plateau_ceiling.py [--draws 320] [--seed 7]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import search_peers

from robust_ctrl.cli.arguments import count

LOW = np.array([0.42, 0.42, 0.0, 0.15])
HIGH = np.array([0.58, 0.58, 1.0, 0.30])
COUNTS = (16, 32, 48, 64, 80)
#: Seeds in a comparison (the issue's 0-4).
SEEDS = 5
RESAMPLES = 4000


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--draws",
        type=count(2 * max(COUNTS)),
        default=320,
        help="uniform draws (default: 320)",
    )
    parser.add_argument(
        "--seed", type=count(0), default=7, help="seed of the draws (default: 7)"
    )
    args = parser.parse_args(argv)
    start = time.perf_counter()
    rng = np.random.default_rng(args.seed)
    units = LOW + (HIGH - LOW) * rng.uniform(size=(args.draws, len(LOW)))
    values = search_peers.objective("viscous")(units)
    quantiles = np.quantile(values, [0.5, 0.9, 0.99, 1.0])
    print(
        f"{args.draws} draws in {time.perf_counter() - start:.0f} s: median "
        f"{quantiles[0]:.6f}, 90 % {quantiles[1]:.6f}, 99 % {quantiles[2]:.6f}, "
        f"best {quantiles[3]:.6f}"
    )
    print(f"{'k':>4}  {'expected best':>13}  mean of {SEEDS} bests (5-95 %)")
    for k in COUNTS:
        bests = np.array(
            [
                rng.choice(values, k, replace=False).max()
                for _ in range(SEEDS * RESAMPLES)
            ]
        ).reshape(RESAMPLES, SEEDS)
        low, high = np.quantile(bests.mean(axis=1), [0.05, 0.95])
        print(f"{k:>4}  {bests.mean():13.6f}  {low:.6f}-{high:.6f}")


if __name__ == "__main__":
    main()
