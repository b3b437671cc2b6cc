"""The laws' compiled twins: one registry in C++, one flag in Python, proof they ran.

A law declares its twin in its registration (``compiled=<key>``); the
extension registers the twin under that key (``REGISTER_LAW`` in the law's
``.hpp``). The counter the extension keeps per twin (run-instants computed,
:func:`robust_ctrl.native.law_rows`) tells whether a run's law ran compiled,
with no timing involved.
"""

import warnings

import numpy as np
import pytest

from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.controllers.base import law_batch
from robust_ctrl.controllers.registry import registration
from robust_ctrl.native import compiled_laws, law_rows, native_available
from robust_ctrl.paper import PaperScenario
from robust_ctrl.simulation import instants_of, simulate_many

pytestmark = pytest.mark.skipif(
    not native_available(), reason="the compiled engine was not built"
)

COMPILED = [n for n in CONTROLLER_NAMES if registration(n).compiled is not None]


@pytest.fixture(scope="module")
def paper():
    return PaperScenario(duration=0.05).problem()


def test_every_twin_has_a_registration_and_every_declared_twin_exists():
    declared = {registration(n).compiled for n in COMPILED}
    assert declared == set(compiled_laws())
    # the built-in laws all have one
    assert set(COMPILED) == set(CONTROLLER_NAMES)


@pytest.mark.parametrize("name", COMPILED)
def test_the_batch_names_its_registered_twin(paper, name):
    law = law_batch([paper.controller(name), paper.controller(name)])
    native = law.native()
    assert native is not None and native.kind == registration(name).compiled


@pytest.mark.parametrize("name", COMPILED)
def test_each_declared_twin_runs_in_the_compiled_loop(paper, name):
    key = registration(name).compiled
    runs = 3
    before = law_rows()[key]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        outcomes = simulate_many(
            paper.plant(),
            [paper.controller(name) for _ in range(runs)],
            paper.reference,
            paper.duration,
            options=paper.options.replace(engine="native"),
        )
    assert all(np.all(np.isfinite(o.q)) for o in outcomes)
    # torques at every instant 0 .. n of every run, all computed by the twin
    n = instants_of(paper.duration, paper.options.control_period)
    assert law_rows()[key] - before == runs * (n + 1)


def test_the_python_engine_leaves_the_counters_alone(paper):
    before = law_rows()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_many(
            paper.plant(),
            [paper.controller("pd_smc")],
            paper.reference,
            paper.duration,
            options=paper.options.replace(engine="python"),
        )
    assert law_rows() == before
