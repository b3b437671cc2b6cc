"""The laws' compiled twins: a registry in C++, a key in Python, proof they ran.

A law's batch names its twin (``LawBatch.TWIN``) and its class declares its
gains once (``Controller.GAINS``); the extension registers the twin under that
key (``REGISTER_LAW`` in the law's ``.hpp``), takes the declared gains by name
and refuses one it does not read. The counter the extension keeps per twin
(run-instants computed, :func:`robust_ctrl.native.law_rows`) tells whether a
run's law ran compiled, with no timing involved; another
(:func:`robust_ctrl.native.nominal_calls`) counts the RNEA calls a twin makes
on its nominal model.
"""

import copy
import pickle
import warnings

import numpy as np
import pytest

from robust_ctrl.closed_loop.inputs import instants_of
from robust_ctrl.closed_loop.simulation import simulate, simulate_many
from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.controllers.base import Gain, law_batch
from robust_ctrl.controllers.pd import PDBatch, PDController
from robust_ctrl.controllers.registry import registration
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.native.extension import (
    compiled_laws,
    compiled_loop,
    law_rows,
    native_available,
    nominal_calls,
)
from robust_ctrl.paper.scenario import PaperScenario

pytestmark = pytest.mark.skipif(
    not native_available(), reason="the compiled engine was not built"
)


@pytest.fixture(scope="module")
def paper():
    return PaperScenario(duration=0.05).problem()


def twin_of(name):
    """The twin key the batch of ``name``'s laws names ("" for none)."""
    scenario = PaperScenario(duration=0.05)
    nominal = scenario.problem().nominal_model()
    law = registration(name).build(nominal, scenario.parameters()[name])
    return type(law_batch([law])).TWIN


COMPILED = [n for n in CONTROLLER_NAMES if twin_of(n)]


def test_every_twin_is_named_by_a_batch_and_every_named_twin_exists():
    declared = {twin_of(n) for n in COMPILED}
    assert declared == set(compiled_laws())
    # the built-in laws all have one
    assert set(COMPILED) == set(CONTROLLER_NAMES)


@pytest.mark.parametrize("name", COMPILED)
def test_the_batch_hands_its_twin_to_the_compiled_loop(paper, name):
    law = law_batch([paper.controller(name), paper.controller(name)])
    native = law.native()
    assert native is not None and native.kind == twin_of(name)


@pytest.mark.parametrize("name", COMPILED)
def test_each_declared_twin_runs_in_the_compiled_loop(paper, name):
    key = twin_of(name)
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


#: The laws whose torque takes one RNEA on the nominal model per instant:
#: computed torque, SMC's equivalent control u_eq (eq. 23), and the
#: super-twisting law's u_0 on the model-based reading (the PD reading is
#: model-free, eq. 26).
MODEL_BASED = {"smc_sgn", "smc_sat", "computed_torque", "super_twisting"}


@pytest.mark.parametrize("name", COMPILED)
def test_a_model_based_twin_makes_one_nominal_rnea_per_instant(paper, name):
    key = twin_of(name)
    runs = 2
    before = nominal_calls()[key]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_many(
            paper.plant(),
            [paper.controller(name) for _ in range(runs)],
            paper.reference,
            paper.duration,
            options=paper.options.replace(engine="native", threads=1),
        )
    n = instants_of(paper.duration, paper.options.control_period)
    expected = runs * (n + 1) if name in MODEL_BASED else 0
    assert nominal_calls()[key] - before == expected


def test_the_python_engine_leaves_the_counters_alone(paper):
    before = law_rows()
    calls = nominal_calls()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_many(
            paper.plant(),
            [paper.controller("smc_sgn")],
            paper.reference,
            paper.duration,
            options=paper.options.replace(engine="python"),
        )
    assert law_rows() == before
    assert nominal_calls() == calls


@pytest.mark.parametrize("name", COMPILED)
def test_the_twin_gets_every_declared_gain_and_nothing_undeclared(paper, name):
    controllers = [paper.controller(name), paper.controller(name)]
    law = type(controllers[0])
    declared = {
        g.name for g in law.GAINS if getattr(controllers[0], g.name) is not None
    }
    batch = law_batch(controllers)
    native = batch.native()
    inputs = batch.twin_inputs()
    assert native is not None and inputs is not None
    assert set(native.gains) == declared | set(inputs.arrays)
    for gain in declared:
        # stacked from the controllers' own (nv,) gains, row by row
        np.testing.assert_array_equal(
            native.gains[gain], [getattr(c, gain) for c in controllers]
        )


class TaggedPD(PDController):
    """A PD whose declaration holds a gain the PD twin does not read."""

    GAINS = (*PDController.GAINS, Gain("tag"))

    def __init__(self, nv: int) -> None:
        super().__init__(nv)
        self.tag = np.ones(nv)

    @classmethod
    def batch(cls, controllers):
        return PDBatch(controllers)


def test_a_gain_the_twin_does_not_read_is_refused_by_name(paper):
    with (
        warnings.catch_warnings(),
        pytest.raises(ConfigurationError, match=r"'pd'.*does not read the gain 'tag'"),
    ):
        warnings.simplefilter("ignore")
        simulate_many(
            paper.plant(),
            [TaggedPD(4), TaggedPD(4)],
            paper.reference,
            paper.duration,
            options=paper.options.replace(engine="native"),
        )


def test_a_flag_the_twin_does_not_read_is_refused_by_name(paper):
    law = law_batch([paper.controller("pd"), paper.controller("pd")])
    native = law.native()
    assert native is not None
    unread = native._replace(flags={"additive": True})
    with pytest.raises(ConfigurationError, match="does not read the flag 'additive'"):
        compiled_loop(None, [(unread, [0, 1], [0, 1], None)], None, 1e3, 1e-4, 10)


@pytest.mark.parametrize("name", sorted(MODEL_BASED))
def test_a_law_that_ran_copies_and_pickles_and_its_copies_run_to_the_bit(paper, name):
    # the nominal model's compiled rebuild does not pickle: a copy shares it,
    # a pickle leaves it for the receiving process to make again
    law = paper.controller(name)
    first = simulate(paper.plant(), law, paper.reference, paper.duration)
    copied = copy.deepcopy(law)
    assert copied.nominal.native_body() is law.nominal.native_body()
    assert copied.nominal.model is not law.nominal.model
    unpickled = pickle.loads(pickle.dumps(law))
    for other in (copied, unpickled):
        again = simulate(paper.plant(), other, paper.reference, paper.duration)
        assert again.compiled
        assert again.q.tobytes() == first.q.tobytes()
        assert again.tau.tobytes() == first.tau.tobytes()
