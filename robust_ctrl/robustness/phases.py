"""The phases of a worst-case search in the unit box, on any objective.

:func:`maximise` spends a budget of evaluations of an :class:`Objective` (a
batch of unit points in, their values out, every evaluation kept in its
``trace``) on finding its largest value:

1. the points given first (a caller's start points, the box's vertices);
2. a Latin hypercube (:data:`SPACE_FILLING_SHARE` of the budget);
3. a global phase, in turns until the budget is spent:

   * a climb (a compass search) from the worst point whenever it is far
     from every climb's path: a poll of the 2 d points at +- h along each
     axis, clipped to the box (so a face is reached exactly), moves to the
     best of them when it is worse than the centre and halves h when none
     is, from :data:`PATTERN_STEP` until h falls below
     :data:`PATTERN_TOLERANCE`; a climb spends at most
     :data:`CLIMB_SHARE` of the phase's budget (at least one poll) before
     the search looks for another basin;
   * a look for another basin: Ursem's hill-valley test of the best points
     no climb ran against the worst (the midpoint of the two run: a
     midpoint :data:`VALLEY_DEPTH` below both parts them, a rugged
     plateau's ripples do not); the first parted starts a climb of its
     own, capped as the first was, so that a cliff between two plateaus
     cannot keep the search on the side the hypercube's best fell on;
   * the climb of highest value resumed, uncapped, to its end;
   * a CMA-ES run (the ``cma`` package, ask/tell, one batch per
     generation) while two generations of its population fit in what is
     left: the first from the worst of the hypercube, each later one
     (IPOP: a restart with the population doubled) from a uniformly drawn
     point; a run ends when CMA-ES stops, when its own best has not grown
     for :data:`STALL_GENERATIONS` generations, or when it has spent its
     share (:data:`CMA_SHARE` of what is left, at least two generations);
   * a rest too small for a CMA-ES run is scattered around the worst
     (Gaussian, :data:`SCATTER_SIGMA` per coordinate);

4. the worst point snapped onto the faces it is near (:data:`SNAP`).

Every point asked for is a deterministic function of the seed and of the
values of the points evaluated before it (CMA-ES's state is the replay of
its generations; the climbs and the looks have no randomness; the scatter
draws from the seeded generator), so a search resumed from its rows asks
for the same points in the same order.

The objective need not be a simulation: :func:`maximise` runs on a plain
function of the unit box (``FunctionObjective``), which is how the tests
check that it finds an interior maximum a vertex search cannot, and the
higher of two plateaus a cliff parts.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from robust_ctrl._validation import FloatArray, as_count

#: The phases' edition, in a search's plan: a table searched by another
#: edition asks for other members, so it is refused on resume up front.
#: 2: climbs of every basin found and a last scatter (1: a climb of the
#: worst, CMA-ES restarts).
PHASES = 2
#: Step size of CMA-ES in unit coordinates (a third of the box's width).
CMA_SIGMA = 0.3
#: Smallest population of a CMA-ES generation: a batch this large keeps the
#: per-period work of the batch thin.
MIN_POPULATION = 16
#: Share of the budget spent on the Latin hypercube before the global phase.
SPACE_FILLING_SHARE = 0.25
#: Largest share of the budget left that one CMA-ES run may spend.
CMA_SHARE = 0.5
#: Generations without growth of a CMA-ES run's own best that end the run.
STALL_GENERATIONS = 3
#: First step of the pattern search, in unit coordinates.
PATTERN_STEP = 0.25
#: The pattern search ends when its step falls below this, in unit coordinates.
PATTERN_TOLERANCE = 0.01
#: Share of the global phase's budget one climb spends before the search
#: looks for another basin (the leading climb is resumed afterwards).
CLIMB_SHARE = 0.3
#: Most hill-valley tests in one look for another basin.
VALLEY_TESTS = 8
#: How far a midpoint must fall below both ends (a share of the worst
#: value's magnitude) to part two basins: deeper than a rugged plateau's
#: ripples, far shallower than a cliff.
VALLEY_DEPTH = 0.02
#: Spread of the last runs around the worst, in unit coordinates (a few of
#: the compass search's last steps).
SCATTER_SIGMA = 0.03
#: Unit coordinates this close to a face are moved onto it when the worst
#: point found is snapped to the box's boundary, the search's last run.
SNAP = 0.2
#: What CMA-ES is told for a diverged point (it cannot take inf).
_DIVERGED = 1e300


class Evaluated(Protocol):
    """One evaluated point: its unit coordinates and its value."""

    @property
    def unit(self) -> FloatArray:
        """Unit coordinates, shape (d,)."""
        ...

    @property
    def value(self) -> float:
        """The objective's value there (inf: nothing is worse)."""
        ...


class Objective(Protocol):
    """What :func:`maximise` maximises: batches of unit points, each kept.

    :class:`~robust_ctrl.robustness.evaluator.Evaluator` is one (each
    point a simulated member of a box); :class:`FunctionObjective` another.
    """

    @property
    def trace(self) -> Sequence[Evaluated]:
        """Every evaluation so far, in order."""
        ...

    def __call__(self, units: FloatArray) -> FloatArray:
        """Evaluate ``units`` (n, d) in [0, 1]; their values, (n,)."""
        ...


@dataclass(frozen=True)
class Point:
    """A point a :class:`FunctionObjective` evaluated.

    Attributes:
        unit: Its unit coordinates, shape (d,).
        value: The function's value there.
    """

    unit: FloatArray
    value: float


@dataclass
class FunctionObjective:
    """A plain function of the unit box as an :class:`Objective`.

    Attributes:
        function: Maps a point (d,) in [0, 1] to a float.
        trace: Every point evaluated, in order.
    """

    function: Callable[[FloatArray], float]
    trace: list[Point] = field(default_factory=list)

    def __call__(self, units: FloatArray) -> FloatArray:
        """Evaluate ``units`` (n, d); their values, (n,)."""
        values = []
        for unit in np.atleast_2d(np.asarray(units, dtype=float)):
            value = float(self.function(unit.copy()))
            self.trace.append(Point(unit.copy(), value))
            values.append(value)
        return np.array(values)


def maximise(
    objective: Objective,
    dimension: int,
    budget: int,
    seed: int,
    first: Sequence[FloatArray] = (),
) -> None:
    """Spend at most ``budget`` evaluations of ``objective`` on its largest value.

    The phases are the module's; the search ends early once a point scores
    +inf (nothing is worse); -inf is a value like any other.

    Args:
        objective: What to maximise; its ``trace`` holds every evaluation.
        dimension: d, the unit box's dimension; >= 0 (0: one evaluation).
        budget: Most evaluations; >= 1.
        seed: Seed of the hypercube and of CMA-ES; >= 0.
        first: Unit points to evaluate first, each shape (d,) (a caller's
            start points, then the box's vertices); at most ``budget`` of
            them are run.

    Raises:
        ConfigurationError: On a budget < 1 or a negative seed.
    """
    budget = as_count("budget", budget, 1)
    rng = np.random.default_rng(as_count("seed", seed, 0))
    d = dimension
    if d == 0:
        objective(np.zeros((1, 0)))
        return
    chosen = list(first)[:budget]
    # with no point given, at least one of the hypercube's
    hypercube = max(
        0 if chosen else 1,
        min(budget - len(chosen), int(SPACE_FILLING_SHARE * budget)),
    )
    points = np.array(chosen, dtype=float).reshape(-1, d)
    if hypercube:
        points = np.vstack([points, latin_hypercube(hypercube, d, rng)])
    values = objective(points)
    # the last run snaps the worst point onto the faces it is near
    left = budget - len(values) - 1
    if left < 0 or values.max() == math.inf:
        return
    if d == 1:
        # CMA-ES needs two dimensions: a grid over the inside of the one
        # there is (its two ends are vertices, already run)
        objective(np.linspace(0.0, 1.0, left + 3)[1:-1, None])
        return
    spread = (
        np.array([e.unit for e in objective.trace[len(objective.trace) - hypercube :]])
        if hypercube
        else np.zeros((0, d))
    )
    if left > 0 and not _global(
        objective, d, left, int(rng.integers(1, 2**31)), spread
    ):
        return
    _snap(objective)


def latin_hypercube(count: int, d: int, rng: np.random.Generator) -> FloatArray:
    """``count`` points of a Latin hypercube of the unit box, (count, d).

    Every dimension's range is cut into ``count`` strata, each holding one
    point (:meth:`UncertaintyBox.space_filling`'s design).
    """
    strata = np.array([rng.permutation(count) for _ in range(d)]).T
    return (strata + rng.uniform(size=(count, d))) / count


def _worst(objective: Objective) -> Evaluated:
    """The evaluation of largest value so far (the first of equals)."""
    return max(objective.trace, key=lambda e: e.value)


@dataclass
class _Climb:
    """A compass search's state, so that it can be stopped and resumed.

    Attributes:
        x: Where it stands, unit coordinates (d,).
        value: The objective's value there.
        step: Its poll's step, in unit coordinates.
        path: Every point it stood on, its start first.
    """

    x: FloatArray
    value: float
    step: float = PATTERN_STEP
    path: list[FloatArray] = field(default_factory=list)

    @property
    def done(self) -> bool:
        """Whether its step fell below :data:`PATTERN_TOLERANCE`."""
        return self.step < PATTERN_TOLERANCE


def _global(
    objective: Objective, d: int, budget: int, seed: int, spread: FloatArray
) -> bool:
    """Climbs of the basins found, CMA-ES runs, and a scatter, in turn.

    While budget is left:

    1. a climb (a compass search) starts from the worst point whenever it
       is far from every climb's path, and spends at most
       :data:`CLIMB_SHARE` of ``budget`` (at least one poll) before the
       search looks for another basin;
    2. a look for another basin (:func:`_other_basin`), while two CMA-ES
       generations' worth is left: a point the hill-valley test parts from
       the worst starts a climb of its own, capped as in 1;
    3. the climb of highest value is resumed, uncapped, until its step
       falls below :data:`PATTERN_TOLERANCE`; then a new look;
    4. a CMA-ES run while two generations of its population fit in what is
       left (the first from the worst of ``spread``, the hypercube's points
       (n, d); later ones from uniform points, the population doubled);
    5. what is too little for one scatters around the worst
       (:func:`_scatter`).

    So a rugged plateau parted by a cliff is climbed on both sides before
    the budget goes to the higher one, where a single climb stays on the
    side its start fell on.

    Returns:
        False if a point diverged (the search ends), else True.
    """
    rng = np.random.default_rng(seed)
    population = max(MIN_POPULATION, 4 + int(3 * math.log(d)))
    cap = max(2 * d, math.ceil(CLIMB_SHARE * budget))
    left = budget
    climbs: list[_Climb] = []
    # the points the climbs and the looks ran, and those a look found in
    # the worst's basin: none starts a basin
    local: set[bytes] = set()
    look = False
    restart = 0
    while left > 0:
        worst = _worst(objective)
        path = [u for c in climbs for u in c.path]
        start: Evaluated | None = worst if _far(worst.unit, path) else None
        tested = 0
        looked = start is None and look and left >= 2 * population
        if looked:
            # (a basin found with less left could not be climbed)
            look = False
            start, tested, finite = _other_basin(objective, worst, path, local, left)
            left -= tested
            if not finite:
                return False
        if start is not None:
            climbs.append(_Climb(start.unit.copy(), start.value))
            spent, finite = _advance(objective, climbs[-1], min(left, cap), local)
            # a basin a look found is weighed against the leader's next
            look = not looked
        elif tested:
            continue
        elif not (leader := max(climbs, key=lambda c: c.value)).done:
            spent, finite = _advance(objective, leader, left, local)
            look = True
        elif left >= 2 * population:
            if restart == 0 and len(spread):
                values = [_value_at(objective, u) for u in spread]
                x0 = spread[int(np.argmax(values))]
            else:
                x0 = rng.uniform(size=d)
            share = min(left, max(2 * population, math.ceil(CMA_SHARE * left)))
            spent, finite = _cma(
                objective, x0, population, share, int(rng.integers(1, 2**31))
            )
            restart += 1
            look = True
            if left - spent >= 4 * population:
                population *= 2
        else:
            spent, finite = _scatter(objective, left, rng)
        left -= spent
        if not finite:
            return False
    return True


def _scatter(
    objective: Objective, budget: int, rng: np.random.Generator
) -> tuple[int, bool]:
    """Batches of Gaussian points around the worst, ``budget`` runs in all.

    A converged compass search polls 2 d points a few hundredths apart; on
    a rugged plateau the worst is as likely anywhere that close, so the
    last runs are drawn around it (:data:`SCATTER_SIGMA` per coordinate,
    reflected at the box's faces, so that a worst on a face or a vertex is
    not drawn again), :data:`MIN_POPULATION` at a time, the spread halved
    after a batch finds nothing worse, down to half the compass search's
    last step.

    Returns:
        (evaluations spent, whether every value was finite).
    """
    spent = 0
    sigma = SCATTER_SIGMA
    while spent < budget:
        worst = _worst(objective)
        count = min(MIN_POPULATION, budget - spent)
        drawn = worst.unit + sigma * rng.standard_normal((count, len(worst.unit)))
        values = objective(np.clip(1.0 - np.abs(1.0 - np.abs(drawn)), 0.0, 1.0))
        spent += count
        if values.max() == math.inf:
            return spent, False
        if values.max() <= worst.value:
            sigma = max(0.5 * sigma, PATTERN_TOLERANCE / 2)
    return spent, True


def _far(unit: FloatArray, centres: list[FloatArray]) -> bool:
    """Whether ``unit`` is farther than half a first pattern step from every centre."""
    return all(np.max(np.abs(unit - c)) > PATTERN_STEP / 2 for c in centres)


def _other_basin(
    objective: Objective,
    worst: Evaluated,
    path: list[FloatArray],
    local: set[bytes],
    budget: int,
) -> tuple[Evaluated | None, int, bool]:
    """The best point no climb ran that a valley parts from ``worst``.

    Ursem's hill-valley test: the midpoint of a candidate and the worst is
    run, and a midpoint more than :data:`VALLEY_DEPTH` x |worst| below both
    parts two basins (a rugged plateau's ripples do not). The candidates are
    the points no climb or test ran, far from every path, each once, best
    first, until :data:`VALLEY_TESTS` (or ``budget``) midpoints have run (a
    midpoint run before is not run again); each candidate found in the
    worst's basin joins ``local``, so it is not tested again.

    Returns:
        (the candidate or None, the runs spent, whether every value was finite).
    """
    seen: dict[bytes, float] = {}
    ranked = []
    for e in objective.trace:
        key = e.unit.tobytes()
        # each point once (a start may repeat a vertex)
        if key not in seen and key not in local and _far(e.unit, path):
            ranked.append(e)
        seen.setdefault(key, e.value)
    ranked.sort(key=lambda e: -e.value)
    tested = 0
    for candidate in ranked:
        if tested >= min(VALLEY_TESTS, budget):
            break
        middle = 0.5 * (candidate.unit + worst.unit)
        key = middle.tobytes()
        if key in seen:
            value = seen[key]
        else:
            value = float(objective(middle[None])[0])
            tested += 1
            key = objective.trace[-1].unit.tobytes()
        local.add(key)
        if value == math.inf:
            return None, tested, False
        if value < min(candidate.value, worst.value) - VALLEY_DEPTH * abs(worst.value):
            return candidate, tested, True
        local.add(candidate.unit.tobytes())
    return None, tested, True


def _value_at(objective: Objective, unit: FloatArray) -> float:
    """The value of the first evaluation at ``unit`` (-inf if none)."""
    key = unit.tobytes()
    return next(
        (e.value for e in objective.trace if e.unit.tobytes() == key), -math.inf
    )


def _cma(
    objective: Objective, x0: FloatArray, population: int, budget: int, seed: int
) -> tuple[int, bool]:
    """One CMA-ES run from ``x0``, one batch per generation, in ``budget`` runs.

    Returns:
        (evaluations spent, whether every value was finite).
    """
    import cma

    spent = 0
    best = -math.inf
    stalled = 0
    state = np.random.get_state()  # noqa: NPY002
    try:
        # cma seeds numpy's global generator: keep the caller's untouched
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            strategy = cma.CMAEvolutionStrategy(
                np.clip(x0, 0.05, 0.95),
                CMA_SIGMA,
                {
                    "bounds": [0.0, 1.0],
                    "popsize": population,
                    "seed": seed,
                    "verbose": -9,
                    "maxfevals": budget,
                },
            )
            while spent < budget:
                units = np.array(strategy.ask())[: budget - spent]
                values = objective(units)
                spent += len(values)
                if values.max() == math.inf:
                    return spent, False
                if len(values) < population:
                    break
                # CMA-ES minimises. It is told the points run (a refused
                # reference's were moved)
                ran = [e.unit for e in objective.trace[-len(values) :]]
                strategy.tell(ran, list(-np.minimum(values, _DIVERGED)))
                stalled = 0 if values.max() > best else stalled + 1
                best = max(best, float(values.max()))
                if strategy.stop() or stalled >= STALL_GENERATIONS:
                    break
    finally:
        np.random.set_state(state)  # noqa: NPY002
    return spent, True


def _advance(
    objective: Objective, climb: _Climb, budget: int, local: set[bytes]
) -> tuple[int, bool]:
    """Go on with ``climb``'s compass search, in at most ``budget`` runs.

    Points already evaluated are not run again (their values are known);
    the points run join ``local``.

    Returns:
        (evaluations spent, whether every value was finite).
    """
    seen = {e.unit.tobytes(): e.value for e in objective.trace}
    d = len(climb.x)
    if not climb.path:
        climb.path.append(climb.x.copy())
    spent = 0
    while not climb.done and spent < budget:
        moves = climb.step * np.eye(d)
        poll = np.clip(np.vstack([climb.x + moves, climb.x - moves]), 0.0, 1.0)
        fresh: list[FloatArray] = []
        for point in poll:
            key = point.tobytes()
            if key not in seen and all(key != p.tobytes() for p in fresh):
                fresh.append(point)
        known = [(seen[p.tobytes()], p) for p in poll if p.tobytes() in seen]
        # the budget may cut the poll short: the rest of it comes on resume
        whole = len(fresh) <= budget - spent
        if fresh:
            values = objective(np.array(fresh[: budget - spent]))
            spent += len(values)
            if values.max() == math.inf:
                return spent, False
            ran = objective.trace[-len(values) :]
            for e in ran:
                seen[e.unit.tobytes()] = e.value
                local.add(e.unit.tobytes())
            known += [(e.value, e.unit) for e in ran]
        top_value, top = max(
            known, key=lambda pair: pair[0], default=(-math.inf, climb.x)
        )
        if top_value > climb.value:
            climb.x, climb.value = np.array(top, dtype=float), top_value
            climb.path.append(climb.x.copy())
        elif whole:
            climb.step *= 0.5
    return spent, True


def _snap(objective: Objective) -> None:
    """Run the worst point moved onto the box's faces it is near.

    Worst cases of robot dynamics often sit on faces and vertices (the
    heaviest arm, the least friction), which CMA-ES nears but does not reach.
    """
    worst = _worst(objective)
    if worst.value == math.inf:
        return
    unit = worst.unit.copy()
    unit[unit < SNAP] = 0.0
    unit[unit > 1.0 - SNAP] = 1.0
    if not any(np.array_equal(unit, e.unit) for e in objective.trace):
        objective(unit[None])
