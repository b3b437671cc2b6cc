"""The search's phases past the vertices, on plain functions of the unit box.

The objectives are closed-form functions whose maximum is known; the
phases are the real ones (:func:`robust_ctrl.robustness.phases.maximise`,
which :func:`~robust_ctrl.robustness.search.worst_case` runs on simulated
members). The resume of a real search from its rows is in
``test_search_faults.py``.
"""

import itertools

import numpy as np
import pytest

from robust_ctrl.errors import ConfigurationError
from robust_ctrl.robustness.phases import FunctionObjective, maximise

CENTRE = np.array([0.3, 0.7, 0.55, 0.4])


def _bowl(x):
    """A concave bowl: its maximum 1 at CENTRE, inside the box."""
    return 1.0 - float(np.sum((x - CENTRE) ** 2))


def _bump_on_a_slope(x):
    """A slope rising to 1 at the all-ones vertex, a bump of 1.5 at CENTRE.

    Its maximum is CENTRE's, 0.25 * sum(CENTRE) + 1.5 (the slope's gradient
    is tiny against the bump's curvature there).
    """
    return 0.25 * float(x.sum()) + 1.5 * float(
        np.exp(-np.sum((x - CENTRE) ** 2) / (2 * 0.15**2))
    )


def _vertices(d):
    return [np.array(v, dtype=float) for v in itertools.product((0.0, 1.0), repeat=d)]


def _search(function, budget=128, seed=0):
    objective = FunctionObjective(function)
    maximise(objective, 4, budget, seed, [np.ones(4), np.zeros(4)])
    return objective


def test_the_same_seed_and_values_ask_for_the_same_points_bit_for_bit():
    first, second = _search(_bump_on_a_slope), _search(_bump_on_a_slope)
    assert len(first.trace) == len(second.trace)
    for a, b in zip(first.trace, second.trace, strict=True):
        assert a.unit.tobytes() == b.unit.tobytes()
    other = _search(_bump_on_a_slope, seed=1)
    assert any(
        a.unit.tobytes() != b.unit.tobytes()
        for a, b in zip(first.trace, other.trace, strict=False)
    )


def test_the_points_depend_on_the_values_seen():
    # the same seed on a function that differs inside the box: the first
    # points (the start and the hypercube) agree, the later ones follow the
    # values
    plain, tilted = _search(_bowl), _search(lambda x: _bowl(x) + 0.3 * x[0])
    cut = 2 + 32
    for a, b in zip(plain.trace[:cut], tilted.trace[:cut], strict=True):
        assert a.unit.tobytes() == b.unit.tobytes()
    assert any(
        a.unit.tobytes() != b.unit.tobytes()
        for a, b in zip(plain.trace[cut:], tilted.trace[cut:], strict=False)
    )


@pytest.mark.parametrize("seed", range(5))
def test_an_interior_maximum_no_vertex_reaches_is_found(seed):
    best_vertex = max(_bowl(v) for v in _vertices(4))
    found = max(e.value for e in _search(_bowl, seed=seed).trace)
    # the pattern search's last step is below 0.01 per coordinate: within
    # 4 * 0.01**2 of the maximum 1
    assert found >= 1.0 - 4e-4
    assert found > best_vertex + 0.5


@pytest.mark.parametrize("seed", range(5))
def test_an_interior_bump_beats_the_vertex_the_slope_leads_to(seed):
    best_vertex = max(_bump_on_a_slope(v) for v in _vertices(4))
    peak = 0.25 * CENTRE.sum() + 1.5
    found = max(e.value for e in _search(_bump_on_a_slope, seed=seed).trace)
    assert best_vertex < 1.01
    assert found >= 0.95 * peak


def _plateaus(x, cliff=0.0):
    """Two plateaus parted by a cliff across x[3]: 1 below 0.4, 0.99 above 0.6.

    Each carries the same ridge in x[0] and x[1], highest at 0.5; the
    maximum 1 is on the higher plateau, x[3] <= 0.4; the lower's best is
    0.99 (x[3] >= 0.6); the cliff between them adds ``cliff`` to the ridge.
    """
    ridge = -float((x[0] - 0.5) ** 2 + (x[1] - 0.5) ** 2)
    if x[3] <= 0.4:
        return 1.0 + ridge
    if x[3] >= 0.6:
        return 0.99 + ridge
    return cliff + ridge


@pytest.mark.parametrize("cliff", [0.0, -np.inf])
@pytest.mark.parametrize("seed", range(5))
def test_a_start_on_the_lower_plateau_does_not_keep_the_search_there(seed, cliff):
    # the start is the lower plateau's best point: a compass search from
    # it cannot cross the cliff, so the higher plateau is found only by a
    # look for another basin (a single climb stayed at 0.99 on seed 3); a
    # cliff of -inf is a value, not a divergence: it ends nothing
    objective = FunctionObjective(lambda x: _plateaus(x, cliff))
    maximise(objective, 4, 128, seed, [np.array([0.5, 0.5, 0.5, 0.8])])
    top = max(objective.trace, key=lambda e: e.value)
    # on the higher plateau, within 0.022 of its ridge
    assert top.value >= 0.9995
    assert top.unit[3] <= 0.4
    assert len(objective.trace) >= 127


@pytest.mark.parametrize("budget", [1, 2, 3])
def test_a_budget_too_small_for_a_hypercube_still_runs_a_point(budget):
    objective = FunctionObjective(_bowl)
    maximise(objective, 4, budget, 0)
    assert 1 <= len(objective.trace) <= budget


@pytest.mark.parametrize("budget", [1, 5, 40, 128, 700])
def test_the_search_spends_its_budget_and_no_more(budget):
    trace = _search(_bump_on_a_slope, budget=budget).trace
    # one fewer when the last run, the snap, would repeat a point
    assert budget - 1 <= len(trace) <= budget


def test_a_diverged_point_ends_the_search_after_its_batch():
    # inf (a diverged run) near the bowl's top: the climb reaches it
    def cliff(x):
        return np.inf if np.linalg.norm(x - CENTRE) < 0.1 else _bowl(x)

    objective = FunctionObjective(cliff)
    maximise(objective, 4, 128, 0, [np.zeros(4)])
    values = [e.value for e in objective.trace]
    first = values.index(np.inf)
    # nothing is worse than inf: no batch after the one that found it (a
    # batch is at most a CMA-ES generation of 16)
    assert len(values) - first <= 16
    assert len(values) < 127


def test_bad_budget_and_seed_are_refused_naming_them():
    with pytest.raises(ConfigurationError, match="budget"):
        maximise(FunctionObjective(_bowl), 4, 0, 0)
    with pytest.raises(ConfigurationError, match="seed"):
        maximise(FunctionObjective(_bowl), 4, 8, -1)
