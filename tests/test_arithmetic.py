"""The sign and the friction torque, each written once for every Python path.

The expected values are written out here elementwise (a Python loop over
scalars, math.tanh), not with the functions under test.
"""

import math

import numpy as np
import pytest

from robust_ctrl.controllers.base import NominalFriction
from robust_ctrl.model.friction import JointFriction, friction_torque
from robust_ctrl.model.nominal import NominalModel
from robust_ctrl.model.sign import sgn


def test_sgn_is_zero_at_zero_and_keeps_nan():
    x = np.array([-3.5, -1e-300, -0.0, 0.0, 1e-300, 2.0, np.inf, np.nan])
    signs = sgn(x)
    np.testing.assert_array_equal(signs[:7], [-1.0, -1.0, 0.0, 0.0, 1.0, 1.0, 1.0])
    assert math.isnan(signs[7])
    # any shape: a batch's (B, nv)
    assert sgn(x[:6].reshape(2, 3)).shape == (2, 3)


def scalar_friction(v, h, dq, model, eps):
    """v dq + h sgn(dq) or h tanh(dq / eps), one joint, in plain floats."""
    v, h, dq = float(v), float(h), float(dq)
    if model == "sign":
        direction = float(dq > 0) - float(dq < 0)
    else:
        direction = math.tanh(dq / eps)
    return v * dq + h * direction


@pytest.mark.parametrize("model", ["sign", "smooth"])
def test_batch_and_run_friction_are_eq_61(scara, rng, model):
    runs = 3
    viscous = rng.uniform(0.1, 2.0, (runs, 4))
    coulomb = rng.uniform(0.1, 3.0, (runs, 4))
    frictions = [
        JointFriction(viscous[b], coulomb[b], model, 0.05) for b in range(runs)
    ]
    V = rng.normal(0.0, 0.1, (runs, 4))
    V[0, 1] = V[2, 3] = 0.0  # at rest: no Coulomb torque
    expected = np.array(
        [
            [
                scalar_friction(viscous[b, j], coulomb[b, j], V[b, j], model, 0.05)
                for j in range(4)
            ]
            for b in range(runs)
        ]
    )
    batch = NominalFriction([NominalModel(scara, f) for f in frictions]).torque(V)
    np.testing.assert_allclose(batch, expected, rtol=1e-15, atol=1e-15)
    assert batch[0, 1] == 0.0 and batch[2, 3] == 0.0
    for b, friction in enumerate(frictions):
        # one run's and the batch's rows are the same operations: bit for bit
        np.testing.assert_array_equal(friction.torque(V[b]), batch[b])


def test_held_direction_sets_only_the_coulomb_part():
    v, h = np.array([1.0, 2.0]), np.array([3.0, 4.0])
    dq = np.array([0.5, -0.25])
    held = np.array([-1.0, 0.0])
    np.testing.assert_array_equal(
        friction_torque(v, h, dq, held), [0.5 - 3.0, -0.5 + 0.0]
    )
