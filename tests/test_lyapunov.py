import numpy as np
import pytest

from robust_ctrl.analysis.bounds import rho_along_reference
from robust_ctrl.analysis.lyapunov import (
    adaptive_lyapunov,
    rho_along_log,
    sliding_lyapunov,
)
from robust_ctrl.closed_loop.simulation import simulate
from robust_ctrl.controllers.adaptive_pd_smc import AdaptivePDSMC
from robust_ctrl.controllers.pd_smc import PDSlidingModeController
from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.friction import JointFriction
from robust_ctrl.model.plant import Plant
from robust_ctrl.paper import paper_reference

PERIOD = 2e-5
OFFSET = np.array([0.1, -0.1, 0.05, 0.1])


def nominal_run(scara, controller, duration=1.0):
    plant = Plant.from_model(scara)
    start = paper_reference().sample(0.0)
    log = simulate(
        plant,
        controller,
        paper_reference(),
        duration,
        q0=start.q - OFFSET,
        dq0=start.dq,
        control_period=PERIOD,
    )
    return plant, log


def test_rho_along_log_on_reference_equals_bound_helper(scara):
    plant = Plant.from_model(scara)
    log = simulate(plant, AdaptivePDSMC(4), paper_reference(), 0.01)
    log_rho = rho_along_log(
        log, RigidBodyDynamics(scara), JointFriction.from_model(scara)
    )
    ref_rho = rho_along_reference(plant, paper_reference(), log.t[:1])
    np.testing.assert_allclose(log_rho[0], ref_rho[0], atol=1e-9)


@pytest.mark.slow
def test_pd_smc_sign_lyapunov_never_increases_beyond_sampling_bound(scara):
    # Theorem 1: with k > |rho|, dV/dt <= -S^T kd S. Sampling holds sgn(S) for
    # one period, during which S moves by at most
    # delta = T |M^-1|_inf (max|rho| + k + kd max|S|); a held wrong sign then
    # costs at most n (k + max|rho|) delta T of V per period.
    plant = Plant.from_model(scara)
    rho = rho_along_reference(plant, paper_reference(), np.linspace(0, 1, 101))
    k = 1.5 * np.abs(rho).max()
    _, log = nominal_run(scara, PDSlidingModeController(4, k=k, switching="sign"))
    dynamics = RigidBodyDynamics(scara)
    V = sliding_lyapunov(log, dynamics)
    rho_log = np.abs(
        rho_along_log(log, dynamics, JointFriction.from_model(scara))
    ).max()
    assert rho_log < k
    M_inv = max(
        np.abs(np.linalg.inv(dynamics.mass_matrix(q))).sum(axis=1).max()
        for q in log.q[::500]
    )
    delta = PERIOD * M_inv * (rho_log + k + 60.0 * np.abs(log.S).max())
    tolerance = 4 * (k + rho_log) * delta * PERIOD
    assert V[0] > 100 * tolerance
    assert np.diff(V).max() <= tolerance
    assert V[-1] < 1e-3 * V[0]


@pytest.mark.slow
def test_pd_smc_sat_lyapunov_decreases_outside_boundary_layer(scara):
    plant = Plant.from_model(scara)
    rho = rho_along_reference(plant, paper_reference(), np.linspace(0, 1, 101))
    k, phi = 1.5 * np.abs(rho).max(), 0.2
    _, log = nominal_run(
        scara, PDSlidingModeController(4, k=k, phi=phi, switching="sat")
    )
    V = sliding_lyapunov(log, RigidBodyDynamics(scara))
    outside = np.abs(log.S[:-1]).max(axis=1) > phi
    assert outside.sum() > 100
    assert np.all(np.diff(V)[outside] < 0.0)


def test_adaptive_lyapunov_is_v_plus_estimate_error(scara):
    plant = Plant.from_model(scara)
    controller = AdaptivePDSMC(4, rho0=np.zeros(4))
    log = simulate(plant, controller, paper_reference(), 0.01)
    dynamics, friction = RigidBodyDynamics(scara), JointFriction.from_model(scara)
    V = adaptive_lyapunov(log, dynamics, friction, 100.0)
    rho = rho_along_log(log, dynamics, friction)
    expected = (
        sliding_lyapunov(log, dynamics)
        + 0.5 * np.sum((rho - log.controller_state) ** 2, axis=1) / 100.0
    )
    np.testing.assert_allclose(V, expected)
    with pytest.raises(ValueError, match="controller_state"):
        adaptive_lyapunov(
            simulate(plant, PDSlidingModeController(4), paper_reference(), 0.01),
            dynamics,
            friction,
            100.0,
        )
