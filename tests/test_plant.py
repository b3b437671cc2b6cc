import numpy as np
import pytest
from conftest import random_states

from robust_ctrl.model.friction import JointFriction
from robust_ctrl.model.nominal import NominalModel
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.uncertainty import paper_uncertainty
from robust_ctrl.robots.closed_form import ClosedFormScara
from robust_ctrl.robots.scara import TABLE_2


def test_plant_acceleration_matches_closed_form_with_friction(scara, rng):
    plant = Plant.from_model(scara)
    oracle = ClosedFormScara()
    q, dq = random_states(rng, 300)
    dq[::7, 2] = 0.0  # sgn(0) = 0 on some samples
    tau = rng.uniform(-100, 100, size=(300, 4))
    for a, b, c in zip(q, dq, tau):
        expected = np.linalg.solve(
            oracle.mass_matrix(a),
            c
            - oracle.coriolis_matrix(a, b) @ b
            - oracle.gravity(a)
            - oracle.friction(b),
        )
        np.testing.assert_allclose(
            plant.acceleration(0.0, a, b, c), expected, rtol=0, atol=1e-10
        )


def test_perturbed_plant_uses_perturbed_friction(scara, rng):
    plant = Plant.from_model(paper_uncertainty(scara, -1))
    f = (0.85, 0.85, 0.85, 1.0)
    oracle = ClosedFormScara(TABLE_2.scaled(mass=f, viscous=f, coulomb=f))
    q, dq = random_states(rng, 50)
    for a, b in zip(q, dq):
        expected = np.linalg.solve(
            oracle.mass_matrix(a),
            -oracle.inverse_dynamics(a, b, np.zeros(4), friction=True),
        )
        np.testing.assert_allclose(
            plant.acceleration(0.0, a, b, np.zeros(4)), expected, atol=1e-10
        )


def test_plant_runs_on_the_closed_form_oracle(scara, rng):
    friction = JointFriction.from_model(scara)
    pinocchio_plant = Plant.from_model(scara)
    oracle_plant = Plant(ClosedFormScara(), friction)
    q, dq = random_states(rng, 20)
    for a, b in zip(q, dq):
        tau = rng.uniform(-50, 50, 4)
        np.testing.assert_allclose(
            oracle_plant.acceleration(0.0, a, b, tau),
            pinocchio_plant.acceleration(0.0, a, b, tau),
            atol=1e-10,
        )


def test_smooth_coulomb_is_tanh(scara):
    plant = Plant.from_model(scara, coulomb_model="smooth")
    oracle = ClosedFormScara()
    q, dq = np.zeros(4), np.array([0.01, -0.02, 0.2, -1.0])
    eps = plant.friction.smoothing_velocity
    friction = 5.0 * dq + 10.0 * np.tanh(dq / eps)
    expected = np.linalg.solve(
        oracle.mass_matrix(q),
        -oracle.coriolis_matrix(q, dq) @ dq - oracle.gravity(q) - friction,
    )
    np.testing.assert_allclose(
        plant.acceleration(0.0, q, dq, np.zeros(4)), expected, atol=1e-10
    )


def test_held_coulomb_sign_uses_the_given_velocity(scara):
    plant = Plant.from_model(scara)
    q, dq = np.zeros(4), np.array([0.1, 0.1, 0.1, 0.1])
    held = plant.acceleration(0.0, q, dq, np.zeros(4), coulomb_velocity=-dq)
    free = plant.acceleration(0.0, q, dq, np.zeros(4))
    M_inv = plant.inverse_mass_matrix(q)
    np.testing.assert_allclose(held - free, M_inv @ (2 * 10.0 * np.ones(4)), atol=1e-10)


def test_disturbance_enters_like_eq_1(scara):
    def tau_d(t, q, dq):
        return np.array([1.0, -2.0, 3.0, t])

    plant = Plant.from_model(scara, disturbance=tau_d)
    bare = Plant.from_model(scara)
    q, dq, tau = np.full(4, 0.1), np.full(4, 0.2), np.full(4, 5.0)
    np.testing.assert_allclose(
        plant.acceleration(0.5, q, dq, tau),
        bare.acceleration(0.5, q, dq, tau - tau_d(0.5, q, dq)),
        atol=1e-12,
    )


def test_required_torque_inverts_forward_dynamics(scara, rng):
    plant = Plant.from_model(paper_uncertainty(scara))
    q, dq = random_states(rng, 20)
    for a, b in zip(q, dq):
        ddq = rng.uniform(-3, 3, 4)
        np.testing.assert_allclose(
            plant.acceleration(0.0, a, b, plant.required_torque(0.0, a, b, ddq)),
            ddq,
            atol=1e-9,
        )


def test_nominal_inverse_dynamics_is_rnea_plus_nominal_friction(scara, rng):
    nominal = NominalModel(scara)
    oracle = ClosedFormScara()
    q, dq = random_states(rng, 100)
    for a, b in zip(q, dq):
        ddq = rng.uniform(-3, 3, 4)
        np.testing.assert_allclose(
            nominal.inverse_dynamics_with_friction(a, b, ddq),
            oracle.inverse_dynamics(a, b, ddq, friction=True),
            atol=1e-10,
        )


def test_effort_limits_saturate(scara):
    plant = Plant.from_model(scara, effort_limit=scara.effort_limit)
    np.testing.assert_array_equal(
        plant.saturate(np.array([400.0, -400.0, 10.0, -151.0])),
        [300.0, -100.0, 10.0, -150.0],
    )


@pytest.mark.parametrize(
    "argument, q, dq, tau",
    [
        ("q", np.zeros(3), np.zeros(4), np.zeros(4)),
        ("dq", np.zeros(4), np.zeros(5), np.zeros(4)),
        ("tau", np.zeros(4), np.zeros(4), np.zeros((4, 1))),
        ("q", np.array([0.0, np.nan, 0.0, 0.0]), np.zeros(4), np.zeros(4)),
        ("tau", np.zeros(4), np.zeros(4), np.array([0.0, 0.0, np.inf, 0.0])),
    ],
)
def test_bad_state_or_torque_is_refused(scara, argument, q, dq, tau):
    with pytest.raises(ValueError, match=rf"^{argument} must"):
        Plant.from_model(scara).acceleration(0.0, q, dq, tau)


def test_bad_disturbance_output_is_refused(scara):
    plant = Plant.from_model(scara, disturbance=lambda t, q, dq: np.zeros(3))
    with pytest.raises(ValueError, match="disturbance"):
        plant.acceleration(0.0, np.zeros(4), np.zeros(4), np.zeros(4))


def test_bad_effort_limit_is_refused(scara):
    with pytest.raises(ValueError, match="effort_limit"):
        Plant.from_model(scara, effort_limit=np.array([1.0, 0.0, 1.0, 1.0]))
