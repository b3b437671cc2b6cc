"""A batch's data is its own: its laws are read once and given their states back.

A :class:`LawBatch` keeps its model (the declared gains, stacked) apart from
its data (the runs' states in one (B, k) array of its own), as crocoddyl's
Model/Data: building and advancing a batch never touches the controllers'
arrays, and :meth:`LawBatch.write_back` (called by the simulator when a batch
ends, gives up, or drops a run) leaves in each controller what a run alone
would have left there.
"""

import warnings

import numpy as np
import pytest

from robust_ctrl.closed_loop.simulation import simulate, simulate_many
from robust_ctrl.controllers.adaptive_pd_smc import AdaptivePDSMC
from robust_ctrl.controllers.base import BatchState, law_batch
from robust_ctrl.controllers.pd import PDBatch, PDController, PIDBatch, PIDController
from robust_ctrl.errors import ConfigurationError, ControlPeriodWarning
from robust_ctrl.model.plant import Plant
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.reference.base import ReferencePoint

NV = 4
KP, KD, KI, L = 300.0, 60.0, 500.0, 100.0


def adaptive_laws():
    """Three additive adaptive laws, each with its own rho_hat(0)."""
    return [
        AdaptivePDSMC(NV, kp=KP, kd=KD, adaptation_rate=L, rho0=np.full(NV, r))
        for r in (0.1, 0.2, 0.3)
    ]


def pid_laws():
    return [PIDController(NV, kp=KP, ki=KI, kd=KD) for _ in range(3)]


def batch_state(rng):
    zero = np.zeros(NV)
    e, de = rng.normal(0.0, 0.1, (3, NV)), rng.normal(0.0, 0.5, (3, NV))
    q = rng.normal(0.0, 1.0, (3, NV))
    return BatchState(
        0.0, q, np.zeros((3, NV)), ReferencePoint(zero, zero, zero), e, de
    )


CASES = [
    (adaptive_laws, "rho_hat", lambda i: np.full(NV, 0.1 * (i + 1))),
    (pid_laws, "integral", lambda i: np.zeros(NV)),
]


@pytest.mark.parametrize(("make", "name", "initial"), CASES)
def test_a_batch_advances_its_own_state_and_writes_it_back(make, name, initial, rng):
    laws = make()
    arrays = [getattr(law, name) for law in laws]
    before = [law.state for law in laws]
    batch = law_batch(laws)
    x = batch_state(rng)
    for _ in range(5):
        batch.advance(x, 1e-3)
    for i, law in enumerate(laws):
        # the controllers are read, never rebound nor written while it runs
        assert getattr(law, name) is arrays[i]
        assert not np.shares_memory(arrays[i], batch.state)
        np.testing.assert_array_equal(law.state, before[i])
    # five Euler steps of e (PID) or L S (eq. 44), written out
    rate = x.e if name == "integral" else L * (KP / KD * x.e + x.de)
    np.testing.assert_allclose(before, [initial(i) for i in range(3)], rtol=1e-15)
    expected = np.array(before)
    for _ in range(5):
        expected = expected + 1e-3 * rate
    np.testing.assert_allclose(batch.state, expected, rtol=1e-14, atol=1e-15)

    batch.write_back()
    for i, law in enumerate(laws):
        assert getattr(law, name) is arrays[i]
        np.testing.assert_array_equal(law.state, batch.state[i])


@pytest.mark.parametrize(("make", "name", "initial"), CASES)
def test_a_batch_starts_from_its_laws_states(make, name, initial, rng):
    laws = make()
    restored = np.array([0.5, -0.25, 1.0, 2.0])
    laws[2].restore(restored)
    batch = law_batch(laws)
    expected_state = np.array([laws[0].state, laws[1].state, restored])
    np.testing.assert_allclose(expected_state[:2], [initial(0), initial(1)])
    np.testing.assert_array_equal(batch.state, expected_state)
    # and computes with them: kp e + kd de + rho_hat (eq. 42) or
    # kp e + ki integral + kd de, written out here
    x = batch_state(rng)
    pd = KP * x.e + KD * x.de
    extra = expected_state if name == "rho_hat" else KI * expected_state
    np.testing.assert_allclose(batch.compute(x), pd + extra, rtol=1e-14, atol=1e-12)


def test_after_a_batched_run_each_law_holds_what_a_run_alone_leaves():
    problem = PaperScenario(duration=0.05).problem()
    batched = [problem.controller("adaptive_additive") for _ in range(2)]
    alone = problem.controller("adaptive_additive")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ControlPeriodWarning)
        logs = simulate_many(
            problem.plant(),
            batched,
            problem.reference,
            problem.duration,
            options=problem.options,
        )
        log = simulate(
            problem.plant(),
            alone,
            problem.reference,
            problem.duration,
            options=problem.options,
        )
    for law, batch_log in zip(batched, logs, strict=True):
        # the last instant computes without advancing: its logged state is final
        np.testing.assert_array_equal(law.state, batch_log.controller_state[-1])
        np.testing.assert_array_equal(law.state, alone.state)
    np.testing.assert_array_equal(alone.state, log.controller_state[-1])
    assert not np.array_equal(alone.state, alone.rho0)


def test_a_stateful_law_that_names_no_state_is_refused_by_its_batch():
    class Counting(PDController):
        def __init__(self, nv: int) -> None:
            super().__init__(nv)
            self.count = np.zeros(nv)

        @property
        def state(self):
            return self.count.copy()

        @classmethod
        def batch(cls, controllers):
            return PDBatch(controllers)

    with pytest.raises(ConfigurationError, match="declares no STATE"):
        law_batch([Counting(NV), Counting(NV)])


def test_a_declared_gain_of_another_shape_is_refused_by_its_batch():
    laws = [PDController(NV), PDController(NV)]
    laws[1].kd = np.ones(NV - 1)
    with pytest.raises(ConfigurationError, match=r"PDController\.kd must have shape"):
        law_batch(laws)


def test_the_batch_state_is_the_array_its_arithmetic_moves():
    batch = law_batch(adaptive_laws())
    assert batch.state is batch.rho_hat
    # a batch that rebinds its state still logs and gives back what it moved
    batch.rho_hat = batch.rho_hat + 1.0
    batch.write_back()
    np.testing.assert_array_equal(batch.controllers[0].state, np.full(NV, 1.1))


def test_an_optional_gain_is_all_or_none_in_a_batch():
    bounded, free = AdaptivePDSMC(NV, rho_max=1.0), AdaptivePDSMC(NV)
    with pytest.raises(ConfigurationError, match="rho_max is None on some"):
        law_batch([bounded, free])
    with pytest.raises(ConfigurationError, match="rho_max is None on some"):
        law_batch([free, bounded])
    assert law_batch([free, AdaptivePDSMC(NV)]).rho_max is None


def test_a_state_attribute_that_is_not_the_state_is_refused():
    class Halved(PIDController):
        STATE = "half"

        def __init__(self, nv: int) -> None:
            super().__init__(nv)
            self.half = np.zeros(nv // 2)

        @classmethod
        def batch(cls, controllers):
            return PIDBatch(controllers)

    with pytest.raises(ConfigurationError, match=r"Halved\.half must be its state"):
        law_batch([Halved(NV), Halved(NV)])


def test_a_batch_subclass_runs_in_python_until_it_names_its_twin():
    class Doubled(PDBatch):
        def compute(self, x):
            return 2.0 * super().compute(x)

    laws = [PDController(NV), PDController(NV)]
    assert PDBatch(laws).native() is not None
    assert Doubled(laws).native() is None
    Doubled.TWIN = "pd"
    assert Doubled(laws).native() is not None


def test_a_run_that_ends_in_an_exception_still_gives_its_laws_their_states():
    problem = PaperScenario(duration=0.05).problem()
    laws = [problem.controller("adaptive_additive") for _ in range(2)]
    start = laws[0].state

    def interrupted(t, q, dq):
        if t > 0.02:
            raise KeyboardInterrupt
        return np.zeros(NV)

    base = problem.plant()
    plant = Plant(base.dynamics, base.friction, interrupted, base.effort_limit)
    with warnings.catch_warnings(), pytest.raises(KeyboardInterrupt):
        warnings.simplefilter("ignore")
        simulate_many(
            plant, laws, problem.reference, problem.duration, options=problem.options
        )
    for law in laws:
        assert not np.array_equal(law.state, start)
