import warnings

import numpy as np
import pytest

from robust_ctrl.controllers.adaptive_pd_smc import PAPER_RHO0, AdaptivePDSMC
from robust_ctrl.controllers.base import TrackingState
from robust_ctrl.controllers.computed_torque import ComputedTorqueController
from robust_ctrl.controllers.pd import PDController, PIDController
from robust_ctrl.controllers.pd_smc import PDSlidingModeController
from robust_ctrl.controllers.smc import SlidingModeController
from robust_ctrl.controllers.switching import saturation, switch
from robust_ctrl.errors import GainConditionWarning
from robust_ctrl.model.nominal import NominalModel
from robust_ctrl.reference.base import ReferencePoint
from robust_ctrl.robots.closed_form import ClosedFormScara


def state(rng, t=0.0):
    q = rng.uniform(-1, 1, 4)
    dq = rng.uniform(-1, 1, 4)
    ref = ReferencePoint(
        q + rng.uniform(-0.1, 0.1, 4),
        dq + rng.uniform(-0.5, 0.5, 4),
        rng.uniform(-1, 1, 4),
    )
    return TrackingState(t, q, dq, ref, ref.q - q, ref.dq - dq)


def test_saturation_is_eq_27():
    S = np.array([-1.0, -0.01, 0.0, 0.005, 0.03])
    np.testing.assert_array_equal(
        saturation(S, np.full(5, 0.02)), [-1.0, -0.5, 0.0, 0.25, 1.0]
    )
    np.testing.assert_array_equal(switch("sign", S, np.full(5, 0.02)), np.sign(S))
    np.testing.assert_allclose(switch("tanh", S, np.full(5, 0.02)), np.tanh(S / 0.02))


def test_smc_equivalent_control_is_eq_23_in_closed_form(scara, rng):
    oracle = ClosedFormScara()
    smc = SlidingModeController(
        NominalModel(scara), gamma=5.0, k=10.0, switching="sign"
    )
    x = state(rng)
    u_eq = (
        oracle.mass_matrix(x.q) @ (x.reference.ddq + 5.0 * x.de)
        + oracle.coriolis_matrix(x.q, x.dq) @ x.dq
        + oracle.friction(x.dq)
        + oracle.gravity(x.q)
    )
    S = 5.0 * x.e + x.de
    np.testing.assert_allclose(smc.compute(x), u_eq + 10.0 * np.sign(S), atol=1e-10)


def test_pd_smc_is_eq_26(rng):
    x = state(rng)
    c = PDSlidingModeController(4, kp=300, kd=60, k=7.0, phi=0.02)
    S = 5.0 * x.e + x.de
    np.testing.assert_allclose(
        c.compute(x), 300 * x.e + 60 * x.de + 7.0 * np.clip(S / 0.02, -1, 1), atol=1e-12
    )


def test_computed_torque_is_inverse_dynamics_of_outer_loop(scara, rng):
    oracle = ClosedFormScara()
    x = state(rng)
    c = ComputedTorqueController(NominalModel(scara), kp=25.0, kd=10.0)
    ddq = x.reference.ddq + 10.0 * x.de + 25.0 * x.e
    np.testing.assert_allclose(
        c.compute(x), oracle.inverse_dynamics(x.q, x.dq, ddq, friction=True), atol=1e-10
    )


def test_additive_adaptive_law_is_a_pid(rng):
    # docs/paper.md: with kp = gamma kd,
    # tau = kd de + (kp + L) e + L gamma ∫e + rho_hat(0)
    # (the constant is rho_hat(0) - L e(0) in discrete time). Feed states whose
    # velocity error is the exact difference of the position error.
    dt, L, gamma = 1e-3, 100.0, 5.0
    adaptive = AdaptivePDSMC(4, kp=300, kd=60, adaptation_rate=L, rho0=PAPER_RHO0)
    pid = PIDController(4, kp=300 + L, ki=L * gamma, kd=60)
    t = np.arange(200) * dt
    e = 0.1 * np.sin(np.outer(t, [1.0, 2.0, 3.0, 4.0]) + 0.3)
    de = np.vstack([np.diff(e, axis=0) / dt, np.zeros(4)])
    offset = np.array(PAPER_RHO0) - L * e[0]
    zero = np.zeros(4)
    for k in range(200):
        x = TrackingState(
            t[k], zero, zero, ReferencePoint(zero, zero, zero), e[k], de[k]
        )
        np.testing.assert_allclose(
            adaptive.compute(x), pid.compute(x) + offset, atol=1e-10
        )
        adaptive.advance(x, dt)
        pid.advance(x, dt)


def test_switching_gain_reading_grows_with_abs_s(rng):
    c = AdaptivePDSMC(4, rho0=np.zeros(4), adaptation="switching_gain")
    x = state(rng)
    c.advance(x, 1e-3)
    np.testing.assert_allclose(c.state, 1e-3 * 100.0 * np.abs(5.0 * x.e + x.de))
    S = 5.0 * x.e + x.de
    np.testing.assert_allclose(
        c.compute(x), 300 * x.e + 60 * x.de + c.state * np.clip(S / 0.02, -1, 1)
    )


def test_reset_restores_initial_state(rng):
    c = AdaptivePDSMC(4, rho0=PAPER_RHO0)
    x = state(rng)
    first = c.compute(x)
    c.advance(x, 0.01)
    assert not np.allclose(c.compute(x), first)
    c.reset()
    np.testing.assert_array_equal(c.compute(x), first)


def test_gain_condition_36_is_reported():
    with pytest.warns(GainConditionWarning, match=r"eq. \(36\)"):
        PDSlidingModeController(4, kp=300, kd=60, gamma=4.0)
    with pytest.warns(GainConditionWarning, match="joints"):
        AdaptivePDSMC(4, kp=300, kd=60, gamma=[5.0, 5.0, 5.0, 6.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        AdaptivePDSMC(4, kp=300, kd=60, gamma=5.0)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda n: PDController(4, kp=np.ones(3)), r"kp must have shape \(4,\)"),
        (lambda n: PDController(4, kd=-1.0), "kd must be > 0"),
        (lambda n: PDSlidingModeController(4, phi=0.0), "phi must be > 0"),
        (lambda n: PDSlidingModeController(4, k=[1, 1, np.nan, 1]), "k must be finite"),
        (lambda n: SlidingModeController(n, gamma=0.0), "gamma must be > 0"),
        (
            lambda n: SlidingModeController(n, switching="bang"),
            "switching must be one of",
        ),
        (lambda n: AdaptivePDSMC(4, rho0=np.zeros(5)), r"rho0 must have shape \(4,\)"),
        (lambda n: AdaptivePDSMC(4, adaptation="minus"), "adaptation must be"),
        (lambda n: PIDController(4, ki=-1.0), "ki must be >= 0"),
        (
            lambda n: ComputedTorqueController(n, kp=[1.0, 2.0]),
            r"kp must have shape \(4,\)",
        ),
    ],
)
def test_bad_gains_are_refused(scara, make, message):
    with pytest.raises(ValueError, match=message):
        make(NominalModel(scara))


def test_restore_puts_a_law_where_a_log_row_says():
    law = AdaptivePDSMC(4, adaptation="switching_gain")
    grown = np.array([5.0, 4.0, 60.0, 9.0])
    law.restore(grown)
    np.testing.assert_array_equal(law.state, grown)
    pid = PIDController(4)
    pid.restore(np.full(4, 0.25))
    q = np.zeros(4)
    x = TrackingState(0.0, q, q, ReferencePoint(q, q, q), q, q)
    # kp e + ki ∫e + kd de with e = de = 0: the integral term alone
    np.testing.assert_allclose(pid.compute(x), pid.ki * 0.25)
    with pytest.raises(ValueError, match=r"state must be finite with shape \(4,\)"):
        law.restore(np.zeros(3))
    with pytest.raises(ValueError, match="state must be finite"):
        pid.restore(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r"shape \(0,\)"):
        PDController(4).restore(np.zeros(4))


def test_a_grown_adaptive_estimate_lowers_the_zoh_limit(scara):
    from robust_ctrl.analysis.zoh import zoh_limit
    from robust_ctrl.model.plant import Plant
    from robust_ctrl.paper import paper_reference

    plant, reference = Plant.from_model(scara), paper_reference()
    times = np.linspace(0.0, 6.0, 7)
    grown = np.array([5.0, 4.0, 60.0, 9.0])
    restored = AdaptivePDSMC(4, adaptation="switching_gain")
    restored.restore(grown)
    # an independent construction: a law that starts where the other was put
    started = AdaptivePDSMC(4, adaptation="switching_gain", rho0=grown)
    assert zoh_limit(plant, restored, reference, times) == zoh_limit(
        plant, started, reference, times
    )
    initial = zoh_limit(
        plant, AdaptivePDSMC(4, adaptation="switching_gain"), reference, times
    )
    assert zoh_limit(plant, restored, reference, times)[0] < initial[0]
