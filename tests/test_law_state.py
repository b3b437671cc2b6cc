"""A law's state stays its batch's: reset and restore write in place.

A :class:`LawBatch` holds the runs' states in one (B, k) array and each
controller's state is a row of it; a reset or restore that rebinds the
attribute would leave the batch (and the log it writes) on the old values.
"""

import warnings

import numpy as np
import pytest

from robust_ctrl.controllers.adaptive_pd_smc import AdaptivePDSMC
from robust_ctrl.controllers.base import BatchState, law_batch
from robust_ctrl.controllers.pd import PIDController
from robust_ctrl.errors import ControlPeriodWarning
from robust_ctrl.paper import PaperScenario
from robust_ctrl.plant import Plant
from robust_ctrl.reference import ReferencePoint
from robust_ctrl.simulation import simulate_many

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


@pytest.mark.parametrize(
    ("make", "name", "initial"),
    [
        (adaptive_laws, "rho_hat", lambda i: np.full(NV, 0.1 * (i + 1))),
        (pid_laws, "integral", lambda i: np.zeros(NV)),
    ],
)
def test_reset_and_restore_in_a_batch_reach_the_batch(make, name, initial, rng):
    laws = make()
    batch = law_batch(laws)
    x = batch_state(rng)
    for _ in range(5):
        batch.advance(x, 1e-3)
    grown = batch.state.copy()
    assert not np.array_equal(grown[1], initial(1))

    laws[1].reset()
    np.testing.assert_array_equal(batch.state[1], initial(1))
    # the other runs keep what they had
    np.testing.assert_array_equal(batch.state[[0, 2]], grown[[0, 2]])

    restored = np.array([0.5, -0.25, 1.0, 2.0])
    laws[2].restore(restored)
    np.testing.assert_array_equal(batch.state[2], restored)
    for i, law in enumerate(laws):
        assert np.shares_memory(getattr(law, name), batch.state)
        np.testing.assert_array_equal(law.state, batch.state[i])

    # the batch computes with them: kp e + kd de + rho_hat (eq. 42) or
    # kp e + ki integral + kd de, written out here
    expected_state = np.array([grown[0], initial(1), restored])
    pd = KP * x.e + KD * x.de
    extra = expected_state if name == "rho_hat" else KI * expected_state
    np.testing.assert_allclose(batch.compute(x), pd + extra, rtol=1e-14, atol=1e-12)

    # and advances them from there: one Euler step of e (PID) or L S (eq. 44)
    batch.advance(x, 1e-3)
    rate = x.e if name == "integral" else L * (KP / KD * x.e + x.de)
    np.testing.assert_allclose(
        batch.state, expected_state + 1e-3 * rate, rtol=1e-14, atol=1e-15
    )


def test_the_log_follows_a_reset_and_a_restore_in_the_middle_of_a_run():
    problem = PaperScenario(duration=0.05).problem()
    period = problem.control_period
    laws = [problem.controller("adaptive_additive") for _ in range(2)]
    rho0 = laws[0].state
    restored = np.array([1.0, -2.0, 3.0, -4.0])
    k_reset, k_restore = 100, 300
    done = set()

    def disturbance(t, q, dq):
        # called by the physics inside control period k, after the laws have
        # computed and advanced at instant k: instant k + 1 logs what it set
        if t >= (k_reset + 0.5) * period and "reset" not in done:
            laws[0].reset()
            done.add("reset")
        if t >= (k_restore + 0.5) * period and "restore" not in done:
            laws[0].restore(restored)
            done.add("restore")
        return np.zeros(NV)

    base = problem.plant()
    touched = Plant(base.dynamics, base.friction, disturbance, base.effort_limit)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ControlPeriodWarning)
        outcomes = simulate_many(
            [touched, base],
            laws,
            problem.reference,
            problem.duration,
            options=problem.options,
        )
    assert done == {"reset", "restore"}
    logged = outcomes[0].controller_state
    assert not np.allclose(logged[k_reset], rho0, rtol=0.0, atol=1e-6)
    np.testing.assert_array_equal(logged[k_reset + 1], rho0)
    np.testing.assert_array_equal(logged[k_restore + 1], restored)
    # the untouched run of the same batch never jumps back
    other = outcomes[1].controller_state
    assert not np.allclose(other[k_reset + 1], rho0, rtol=0.0, atol=1e-6)
