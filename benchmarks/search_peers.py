"""The worst-case search against its peers on SCARA boxes whose worst is known.

Three boxes of the paper's SCARA (Section 6's gains, at its fixed step),
1 s runs judged by the design's default spec (settle after 0.5 s), one law
per box, the spec violation as the metric (what ``worst_case`` maximises):

* ``mass``: the four links' masses x (1 +- 15 %), SMC (sat): monotone, its
  worst a vertex;
* ``viscous``: the four joints' viscous coefficients in 2.5-7.5 N m s/rad
  (the model's 5 +- 50 %), super-twisting: its worst inside the box;
* ``friction8``: viscous and Coulomb factors x (1 +- 15 %) on every joint,
  PD-SMC: 8 dimensions.

Every method gets the same budget of runs, seeds 0-4: ``search``
(:func:`~robust_ctrl.robustness.worst_case`), ``monte_carlo`` (the
campaign's uniform draws), ``tpe`` (optuna's TPE) and ``ngopt``
(nevergrad's NGOpt), the peers asked and told in batches of 16, as the
search's generations are. The known worst of each box is in
``benchmarks/data/`` (``--make-reference`` rebuilds them): for a 4-D box,
a grid plus a compass search from its 10 best cells; for the 8-D box, the
best of every method at a multiple of the budget over several seeds (a
lower bound, hours of runs, so built by parts: ``--reference-seeds N``
runs only the method-and-seed pairs the file lacks).

    python benchmarks/robustness.py --peers [--make-reference] [--json out.json]
"""

from __future__ import annotations

import argparse
import datetime
import itertools
import json
import math
import subprocess
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.outputs import (
    atomic_write,
    check_output_file,
    check_output_folder,
    require,
)
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.robustness.box import UncertaintyBox
from robust_ctrl.robustness.evaluator import Evaluator
from robust_ctrl.robustness.search import monte_carlo, worst_case

DURATION = 1.0
BUDGET = 128
#: Seeds 0 to SEEDS - 1 for every method and box (the issue's 0-4).
SEEDS = 5
METHODS = ("search", "monte_carlo", "tpe", "ngopt")
#: Points a peer is asked for at once (the search's generation size).
BATCH = 16
DATA = Path(__file__).parent / "data"
#: Target: every seed at budget 128 on a 4-D box at least this share of the known worst.
SHARE = 0.995
WALL_LIMIT = 1800.0

BOXES: dict[str, tuple[UncertaintyDistribution, str]] = {
    "mass": (UncertaintyDistribution(mass=0.15, friction=0.0), "smc_sat"),
    "viscous": (
        UncertaintyDistribution(
            mass=0.0, friction=0.0, viscous=((2.5,) * 4, (7.5,) * 4)
        ),
        "super_twisting",
    ),
    "friction8": (UncertaintyDistribution(mass=0.0, friction=0.15), "pd_smc"),
}


def problem() -> TrackingProblem:
    return PaperScenario(duration=DURATION).problem()


def setting(name: str) -> tuple[TrackingProblem, TrackingSpec, UncertaintyBox, str]:
    study = problem()
    declared, law = BOXES[name]
    return (
        study,
        study.design.default_spec(),
        UncertaintyBox.of(declared, study.nominal),
        law,
    )


def objective(name: str, workers: int = 1) -> Evaluator:
    """The box's runs as a function of unit points (in this process, or a pool)."""
    study, spec, box, law = setting(name)
    return Evaluator(
        study, law, box, "violation", spec, None, 64 if workers > 1 else None, workers
    )


def best(evaluate: Evaluator) -> tuple[float, list[float]]:
    top = max(evaluate.trace, key=lambda e: e.value)
    return top.value, top.unit.tolist()


def run_method(name: str, method: str, budget: int, seed: int) -> dict:
    """One method's worst on one box: its value, point, runs and seconds."""
    start = time.perf_counter()
    study, spec, box, law = setting(name)
    declared = BOXES[name][0]
    if method == "search":
        found = worst_case(study, law, declared, spec, budget=budget, seed=seed)
        value, point, runs = (
            found.value,
            found.trace[
                [e.value for e in found.trace].index(found.value)
            ].unit.tolist(),
            found.evaluations,
        )
    elif method == "monte_carlo":
        draws = monte_carlo(study, law, declared, spec, runs=budget, seed=seed)
        top = max(draws, key=lambda e: e.value)
        value, runs = top.value, len(draws)
        point = [float(top.row[n]) for n in box.names]  # type: ignore[arg-type]
    else:
        evaluate = objective(name)
        (tpe if method == "tpe" else ngopt)(evaluate, box.dimension, budget, seed)
        value, point = best(evaluate)
        runs = len(evaluate.trace)
    return {
        "box": name,
        "method": method,
        "seed": seed,
        "value": value,
        "point": point,
        "runs": runs,
        "seconds": time.perf_counter() - start,
    }


def tpe(evaluate: Evaluator, d: int, budget: int, seed: int) -> None:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        direction="maximize",
        sampler=optuna.samplers.TPESampler(seed=seed, constant_liar=True),
    )
    left = budget
    while left > 0:
        trials = [study.ask() for _ in range(min(BATCH, left))]
        units = np.array(
            [[t.suggest_float(f"x{i}", 0.0, 1.0) for i in range(d)] for t in trials]
        )
        for trial, value in zip(trials, evaluate(units), strict=True):
            study.tell(trial, float(value))
        left -= len(trials)


def _scalar(value: object) -> float:
    """``float`` of a size-1 array of any shape, as numpy < 2.4 gave it."""
    return (
        float(np.asarray(value).reshape(-1)[0]) if np.size(value) == 1 else float(value)
    )  # type: ignore[arg-type]


def ngopt(evaluate: Evaluator, d: int, budget: int, seed: int) -> None:
    import nevergrad as ng
    from nevergrad.optimization import metamodel

    # nevergrad 1.0.12's meta-model calls float() on a (1,)-array, an error
    # from numpy 2.4 on; its own float of the one value is meant
    metamodel.float = _scalar  # type: ignore[attr-defined]

    parametrization = ng.p.Array(shape=(d,), lower=0.0, upper=1.0)
    parametrization.random_state = np.random.RandomState(seed)
    optimizer = ng.optimizers.NGOpt(
        parametrization=parametrization, budget=budget, num_workers=BATCH
    )
    left = budget
    with warnings.catch_warnings():
        # its meta-model's line search divides by a flat fit's zero
        # curvature and moves on: a warning per generation, not a fault
        warnings.simplefilter("ignore", RuntimeWarning)
        while left > 0:
            asked = [optimizer.ask() for _ in range(min(BATCH, left))]
            values = evaluate(np.array([c.value for c in asked]))
            for candidate, value in zip(asked, values, strict=True):
                optimizer.tell(candidate, -float(value))
            left -= len(asked)


# -- the known worst ------------------------------------------------------------


def compass(
    evaluate: Evaluator, x: np.ndarray, value: float, step: float, tolerance: float
) -> None:
    """A bounded compass search from ``x`` (written here, apart from the search's own)."""
    d = len(x)
    while step >= tolerance:
        poll = np.clip(
            np.vstack([x + step * np.eye(d), x - step * np.eye(d)]), 0.0, 1.0
        )
        values = evaluate(poll)
        if values.max() > value:
            x, value = poll[int(values.argmax())], float(values.max())
        else:
            step /= 2.0


def commit() -> str:
    return subprocess.run(
        ["git", "rev-parse", "HEAD"],
        capture_output=True,
        text=True,
        check=False,
        cwd=Path(__file__).parent,
    ).stdout.strip()


def describe_box(name: str) -> dict:
    _, spec, box, law = setting(name)
    return {
        "name": name,
        "law": law,
        "declared": repr(BOXES[name][0]),
        "parameters": list(box.names),
        "lower": box.lower.tolist(),
        "upper": box.upper.tolist(),
        "scenario": f"PaperScenario(duration={DURATION}) (the paper's SCARA, Section 6's gains, its fixed step)",
        "metric": "violation of the design's default spec: " + spec.describe(),
    }


def reference_grid(name: str, points: int, workers: int) -> dict:
    start = time.perf_counter()
    evaluate = objective(name, workers)
    d = evaluate.dimension
    axis = np.linspace(0.0, 1.0, points)
    grid = np.array(list(itertools.product(axis, repeat=d)))
    for chunk in np.array_split(grid, max(1, len(grid) // 512)):
        evaluate(chunk)
    values = np.array([e.value for e in evaluate.trace])
    assert np.all(np.isfinite(values)), f"{name}: a grid member diverged"
    vertex = np.all((grid == 0.0) | (grid == 1.0), axis=1)
    order = np.argsort(-values, kind="stable")[:10]
    for i in order:
        compass(evaluate, grid[i].copy(), float(values[i]), 0.5 / (points - 1), 1e-3)
    value, point = best(evaluate)
    return {
        **describe_box(name),
        "worst": value,
        "point": point,
        "method": f"a {points}^{d} grid, then a compass search (step {0.5 / (points - 1):g} to 1e-3) from its 10 best cells",
        "full_grid": points >= 11,
        "grid_worst": float(values.max()),
        "best_vertex": float(values[vertex].max()),
        "grid_share_above_best_vertex": float((values > values[vertex].max()).mean()),
        "runs": len(evaluate.trace),
        "seconds": time.perf_counter() - start,
    }


def known_file(name: str) -> Path:
    """Where box ``name``'s known worst is stored."""
    return DATA / f"worst_{name}.json"


def stored_bound(name: str, multiple: int) -> dict:
    """The box's stored bound to add runs to, or a fresh one.

    Raises:
        ValueError: When the stored bound is of another box, law, metric or
            budget, naming what differs (its runs would not bound this one,
            and hours of them are not overwritten).
    """
    path = known_file(name)
    described = {**describe_box(name), "budget": multiple * BUDGET}
    if not path.exists():
        return {**described, "by_run": [], "runs": 0, "seconds": 0.0}
    stored = json.loads(path.read_text())
    # the declared distribution's repr is for the reader: what it means is in
    # the parameters and their bounds
    for key, value in described.items():
        if key != "declared" and stored.get(key) != value:
            raise ValueError(
                f"{path} holds a bound of another {key} ({stored.get(key)!r}, "
                f"this run's is {value!r}): move it away to start afresh"
            )
    return stored


def reference_bound(
    name: str, multiple: int, seeds: int, workers: int, made: dict
) -> dict:
    """The best of every method at ``multiple`` x the budget, seeds 0 to seeds - 1.

    A lower bound that takes hours, so it is built by parts: every
    (method, seed) run is written to the box's file as it ends, and a
    later call runs only the pairs the file lacks (:func:`stored_bound`).
    Each run keeps its commit: a value at a point is a bound whatever the
    search's edition. ``seconds`` adds up the calls' wall times; ``made``
    (the script, commit and date of this call) is written with every run.
    """
    start = time.perf_counter()
    path = known_file(name)
    entry = stored_bound(name, multiple) | made
    before = entry["seconds"]
    done = {(r["method"], r["seed"]) for r in entry["by_run"]}
    jobs = [
        (name, m, multiple * BUDGET, s)
        for s in range(seeds)
        for m in METHODS
        if (m, s) not in done
    ]
    with ProcessPoolExecutor(workers) as pool:
        futures = [pool.submit(run_method, *job) for job in jobs]
        for future in as_completed(futures):
            result = future.result()
            entry["by_run"].append(
                {
                    k: result[k]
                    for k in ("method", "seed", "value", "point", "runs", "seconds")
                }
                | {"commit": made["commit"]}
            )
            entry["runs"] += result["runs"]
            entry["seconds"] = before + time.perf_counter() - start
            _bound(entry, path)
            print(
                f"   {name}: {result['method']} seed {result['seed']} {result['value']:.6g}"
                f" ({result['seconds']:.0f} s)",
                flush=True,
            )
    return _bound(entry, path)


def _bound(entry: dict, path: Path) -> dict:
    """``entry``'s worst and the seeds every method ran, written to ``path``."""
    top = max(entry["by_run"], key=lambda r: r["value"])
    if "point" in top:
        entry["point"] = top["point"]
    entry["worst"] = top["value"]
    entry["lower_bound"] = True
    ran = {(r["method"], r["seed"]) for r in entry["by_run"]}
    complete = 0
    while all((m, complete) in ran for m in METHODS):
        complete += 1
    entry["seeds_complete"] = complete
    entry["method"] = (
        f"the best of {', '.join(METHODS)} at {entry['budget'] // BUDGET} x {BUDGET}"
        + (f" runs over seeds 0-{complete - 1}" if complete else " runs, no seed whole")
        + (
            " and some runs of later seeds"
            if len(ran) > complete * len(METHODS)
            else ""
        )
    )
    with atomic_write(path) as handle:
        json.dump(entry, handle, indent=2)
    return entry


def make_references(args: argparse.Namespace) -> None:
    DATA.mkdir(exist_ok=True)
    for name in args.boxes:
        d = setting(name)[2].dimension
        made = {
            "script": "benchmarks/robustness.py --peers --make-reference "
            f"--grid {args.grid} --reference-multiple {args.reference_multiple} "
            f"--reference-seeds {args.reference_seeds}",
            "commit": commit(),
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(
                timespec="seconds"
            ),
        }
        if d <= 4:
            entry = reference_grid(name, args.grid, args.workers) | made
            with atomic_write(known_file(name)) as handle:
                json.dump(entry, handle, indent=2)
        else:
            entry = reference_bound(
                name, args.reference_multiple, args.reference_seeds, args.workers, made
            )
        print(
            f"   {name}: known worst {entry['worst']:.6g} ({entry['method']}; {entry['runs']} runs, {entry['seconds']:.0f} s)",
            flush=True,
        )


# -- the comparison --------------------------------------------------------------


def compare(args: argparse.Namespace) -> dict:
    jobs = [
        (b, m, args.budget, s)
        for b in args.boxes
        for m in args.methods
        for s in range(args.seeds)
    ]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run_method, *zip(*jobs, strict=True)))
    table: dict = {}
    for r in results:
        table.setdefault(r["box"], {}).setdefault(r["method"], []).append(r)
    return table


def targets(table: dict, known: dict, seconds: float) -> list[dict]:
    found = []
    for name, methods in table.items():
        worst = known.get(name)
        ours = [r["value"] for r in methods.get("search", [])]
        if worst is not None and setting(name)[2].dimension == 4 and ours:
            share = min(ours) / worst["worst"]
            found.append(
                {
                    "name": f"{name}.every_seed_share_of_known_worst",
                    "value": share,
                    "limit": SHARE,
                    "met": share >= SHARE,
                }
            )
        for method, rows in methods.items():
            if method == "search" or not ours:
                continue
            gap = float(np.mean(ours) - np.mean([r["value"] for r in rows]))
            found.append(
                {
                    "name": f"{name}.mean_search_minus_{method}",
                    "value": gap,
                    "limit": 0.0,
                    "met": gap >= 0.0,
                }
            )
    found.append(
        {
            "name": "wall_time_s",
            "value": seconds,
            "limit": WALL_LIMIT,
            "met": seconds <= WALL_LIMIT,
        }
    )
    return found


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--peers", action="store_true", help="(how benchmarks/robustness.py runs this)"
    )
    parser.add_argument(
        "--make-reference",
        action="store_true",
        help="rebuild benchmarks/data/worst_*.json first",
    )
    parser.add_argument(
        "--grid",
        type=int,
        default=11,
        help="grid points per axis of a 4-D box's reference",
    )
    parser.add_argument(
        "--reference-multiple",
        type=int,
        default=50,
        help="the 8-D box's bound: every method at this multiple of the budget",
    )
    parser.add_argument(
        "--reference-seeds",
        type=int,
        default=10,
        help="the 8-D box's bound over seeds 0 to N-1; runs only the "
        "method-and-seed pairs its file lacks (default: 10)",
    )
    parser.add_argument(
        "--budget", type=int, default=BUDGET, help="runs per search (default: 128)"
    )
    parser.add_argument("--boxes", nargs="+", default=list(BOXES), choices=BOXES)
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument(
        "--seeds",
        type=int,
        default=SEEDS,
        help="seeds 0 to N-1 for every method and box (default: 0-4)",
    )
    parser.add_argument("--workers", type=int, default=2, help="processes (default: 2)")
    parser.add_argument("--json", help="also write the results here")
    args = parser.parse_args(argv)
    for option in (
        "seeds",
        "reference_seeds",
        "reference_multiple",
        "budget",
        "workers",
    ):
        if getattr(args, option) < 1:
            parser.error(f"--{option.replace('_', '-')}: expected a count >= 1")
    if args.grid < 2:
        parser.error("--grid: expected at least 2 points per axis")
    try:
        if args.json:
            check_output_file(args.json, "--json")
        if args.make_reference:
            check_output_folder(DATA, "--make-reference")
        for method, module in (("tpe", "optuna"), ("ngopt", "nevergrad")):
            if method in args.methods or args.make_reference:
                require(module, "bench", f"--methods {method}")
    except ConfigurationError as error:
        parser.error(str(error))
    if args.make_reference:
        for name in args.boxes:
            if setting(name)[2].dimension > 4:
                try:
                    stored_bound(name, args.reference_multiple)
                except ValueError as error:
                    parser.error(f"--make-reference: {error}")
    start = time.perf_counter()
    if args.make_reference:
        print("== known worst cases", flush=True)
        make_references(args)
    known = {
        name: json.loads(known_file(name).read_text())
        for name in args.boxes
        if known_file(name).exists()
    }
    begun = time.perf_counter()
    table = compare(args)
    seconds = time.perf_counter() - begun
    print(
        f"\n== worst spec violation found, budget {args.budget}, seeds 0-{args.seeds - 1} (mean; min-max)"
    )
    header = "".join(f"{m:>28}" for m in args.methods)
    print(f"   {'box':22}{'known worst':>12}{header}")
    for name, methods in table.items():
        worst = known.get(name, {}).get("worst", math.nan)
        cells = "".join(
            f"{np.mean(v):.5g} ({min(v):.4g}-{max(v):.4g})".rjust(28)
            for v in ([r["value"] for r in methods[m]] for m in args.methods)
        )
        print(f"   {name + ' (' + BOXES[name][1] + ')':22}{worst:>12.5g}{cells}")
    found = targets(table, known, seconds)
    print(
        f"\nwall time {seconds:.0f} s for the comparison ({time.perf_counter() - start:.0f} s in all)"
    )
    for target in found:
        print(
            f"  {target['name']}: {target['value']:.4g} (limit {target['limit']:g}) "
            + ("met" if target["met"] else "NOT MET")
        )
    if args.json:
        with atomic_write(args.json) as handle:
            json.dump(
                {"known": known, "runs": table, "seconds": seconds, "targets": found},
                handle,
                indent=2,
            )
