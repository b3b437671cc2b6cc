import numpy as np
import pytest

from robust_ctrl.engine.metrics import (
    TrackingMetrics,
    chattering_fraction,
    control_energy,
    integral_absolute_error,
    integral_squared_error,
    integral_time_absolute_error,
    max_absolute,
    root_mean_square,
    total_variation,
)
from robust_ctrl.errors import ConfigurationError

GAMMA, E0, T = 5.0, np.array([0.1, -0.2]), 6.0


def decaying_error(n=60001):
    t = np.linspace(0.0, T, n)
    return t, E0[None, :] * np.exp(-GAMMA * t)[:, None]


def test_iae_of_exponential_decay_matches_closed_form():
    t, e = decaying_error()
    expected = np.abs(E0) / GAMMA * (1 - np.exp(-GAMMA * T))
    # the trapezoidal rule's relative error on e^{-g t} is (h g)^2 / 12 = 2.1e-8
    np.testing.assert_allclose(integral_absolute_error(t, e), expected, rtol=2.2e-8)
    assert not np.allclose(integral_absolute_error(t, e), expected, rtol=1e-8, atol=0)


def test_ise_itae_rms_of_exponential_decay():
    t, e = decaying_error()
    ise = E0**2 / (2 * GAMMA) * (1 - np.exp(-2 * GAMMA * T))
    # ∫ t e^{-g t} dt = (1 - (1 + g T) e^{-g T}) / g^2
    itae = np.abs(E0) * (1 - (1 + GAMMA * T) * np.exp(-GAMMA * T)) / GAMMA**2
    np.testing.assert_allclose(integral_squared_error(t, e), ise, rtol=1e-7)
    np.testing.assert_allclose(integral_time_absolute_error(t, e), itae, rtol=1e-7)
    np.testing.assert_allclose(root_mean_square(t, e), np.sqrt(ise / T), rtol=1e-7)


def test_iae_of_sign_changing_error_uses_absolute_value():
    t = np.linspace(0.0, 2 * np.pi, 200001)
    e = np.sin(t)[:, None]
    np.testing.assert_allclose(integral_absolute_error(t, e), [4.0], rtol=1e-8)


def test_energy_peak_and_total_variation():
    t = np.linspace(0.0, 1.0, 100001)
    tau = np.column_stack([np.full_like(t, 3.0), np.sin(2 * np.pi * t)])
    np.testing.assert_allclose(control_energy(t, tau), [9.0, 0.5], rtol=1e-8)
    np.testing.assert_allclose(max_absolute(tau), [3.0, 1.0], rtol=1e-8)
    # one period of a sine: up 1, down 2, up 1
    np.testing.assert_allclose(total_variation(tau), [0.0, 4.0], rtol=1e-6)


def test_metrics_bundle_agrees_with_functions():
    t, e = decaying_error(1001)
    m = TrackingMetrics.from_log(t, e, 2 * e)
    np.testing.assert_array_equal(m.iae, integral_absolute_error(t, e))
    np.testing.assert_array_equal(m.tv, total_variation(2 * e))


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="signal must have shape"):
        integral_absolute_error(np.linspace(0, 1, 5), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="t must have shape"):
        integral_absolute_error(np.zeros((5, 1)), np.zeros((5, 2)))
    with pytest.raises(ValueError, match="tau must have shape"):
        total_variation(np.zeros(5))


def test_chattering_fraction_is_the_power_share_of_the_fast_sinusoids():
    # a sinusoid of amplitude a carries power a^2 / 2 whatever its frequency
    # (Parseval): with 20 Hz of amplitude 1 and 200 Hz of amplitude 2 above a
    # 7 N m mean, the share above 50 Hz is 2^2 / (1^2 + 2^2) = 0.8
    t = np.arange(0.0, 2.0, 1e-3)
    slow = np.sin(2 * np.pi * 20 * t)
    fast = np.sin(2 * np.pi * 200 * t)
    tau = np.column_stack([7 + slow + 2 * fast, 3 + slow, fast, np.full_like(t, 4.0)])
    share = chattering_fraction(t, tau, cutoff=50.0, window=1.0)
    np.testing.assert_allclose(share, [0.8, 0.0, 1.0, 0.0], atol=1e-3)
    # no motor lag: nothing lies above an infinite bandwidth
    np.testing.assert_array_equal(chattering_fraction(t, tau, np.inf), 0.0)


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"cutoff": 0.0}, "cutoff must be > 0"),
        ({"window": -1.0}, "window must be a finite time > 0"),
        ({"t": np.r_[np.arange(0.0, 1.0, 1e-3), 1.5]}, "evenly spaced"),
    ],
)
def test_chattering_fraction_refuses_bad_input(change, words):
    t = np.arange(0.0, 1.0, 1e-3)
    arguments = {"t": t, "tau": np.ones((t.shape[0], 2)), "cutoff": 10.0}
    arguments.update(change)
    if "t" in change:
        arguments["tau"] = np.ones((change["t"].shape[0], 2))
    with pytest.raises(ConfigurationError, match=words):
        chattering_fraction(**arguments)
