from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from conftest import random_states

from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.uncertainty import paper_uncertainty
from robust_ctrl.robots.closed_form import ClosedFormScara, inertia_coefficients
from robust_ctrl.robots.scara import (
    TABLE_2,
    ScaraParameters,
    load_scara,
    scara_urdf_string,
)

URDF = Path(__file__).resolve().parents[1] / "urdf" / "scara.urdf"
N_STATES = 1000
PAPER_SCALING = (1.15, 1.15, 1.15, 1.0)


def cases(scara):
    """(label, Pinocchio model, closed form) for the nominal and both perturbed arms."""
    yield "nominal", scara, ClosedFormScara(TABLE_2)
    for sign in (+1, -1):
        f = tuple(1.0 + sign * 0.15 if i < 3 else 1.0 for i in range(4))
        yield (
            f"perturbed {sign:+d}",
            paper_uncertainty(scara, sign),
            ClosedFormScara(TABLE_2.scaled(mass=f, viscous=f, coulomb=f)),
        )


def test_checked_in_urdf_equals_generated():
    assert URDF.read_text(encoding="utf-8") == scara_urdf_string()


def test_loading_checked_in_file_gives_same_model(scara):
    from_file = load_scara(urdf_path=URDF)
    assert from_file.nq == scara.nq == 4
    q = np.array([0.3, -0.4, -0.2, 1.0])
    np.testing.assert_array_equal(
        RigidBodyDynamics(from_file).mass_matrix(q),
        RigidBodyDynamics(scara).mass_matrix(q),
    )


def test_crba_matches_closed_form_at_random_states(scara, rng):
    q, _ = random_states(rng, N_STATES)
    for label, robot, oracle in cases(scara):
        dyn = RigidBodyDynamics(robot)
        err = max(
            np.abs(dyn.mass_matrix(qi) - oracle.mass_matrix(qi)).max() for qi in q
        )
        assert err <= 1e-10, label


def test_nonlinear_effects_and_rnea_match_closed_form(scara, rng):
    q, dq = random_states(rng, N_STATES)
    ddq = rng.uniform(-5, 5, size=(N_STATES, 4))
    for label, robot, oracle in cases(scara):
        dyn = RigidBodyDynamics(robot)
        nle = max(
            np.abs(
                dyn.nonlinear_effects(a, b)
                - (oracle.coriolis_matrix(a, b) @ b + oracle.gravity(a))
            ).max()
            for a, b in zip(q, dq)
        )
        rnea = max(
            np.abs(
                dyn.inverse_dynamics(a, b, c) - oracle.inverse_dynamics(a, b, c)
            ).max()
            for a, b, c in zip(q, dq, ddq)
        )
        assert nle <= 1e-10 and rnea <= 1e-10, label


def test_aba_matches_closed_form_forward_dynamics(scara, rng):
    q, dq = random_states(rng, N_STATES)
    tau = rng.uniform(-100, 100, size=(N_STATES, 4))
    for label, robot, oracle in cases(scara):
        dyn = RigidBodyDynamics(robot)
        err = max(
            np.abs(dyn.acceleration(a, b, c) - oracle.acceleration(a, b, c)).max()
            for a, b, c in zip(q, dq, tau)
        )
        assert err <= 1e-10, label


def test_printed_coriolis_is_not_christoffel_but_gives_same_product(scara, rng):
    # docs/paper.md: dM - 2C is skew only for the Christoffel C; the paper's C only
    # matches it in the product C dq.
    dyn, oracle = RigidBodyDynamics(scara), ClosedFormScara()
    q, dq = random_states(rng, 1)
    C_pin = dyn.coriolis_matrix(q[0], dq[0])
    C_paper = oracle.coriolis_matrix(q[0], dq[0])
    np.testing.assert_allclose(C_pin @ dq[0], C_paper @ dq[0], atol=1e-12)
    assert np.abs(C_pin - C_paper).max() > 1e-3
    h = 1e-7
    M_dot = (dyn.mass_matrix(q[0] + h * dq[0]) - dyn.mass_matrix(q[0] - h * dq[0])) / (
        2 * h
    )
    N = M_dot - 2 * C_pin
    np.testing.assert_allclose(N, -N.T, atol=1e-6)


def test_perturbed_coefficients_match_scaled_table_2(scara):
    for sign in (+1, -1):
        robot = paper_uncertainty(scara, sign)
        f = tuple(1.0 + sign * 0.15 if i < 3 else 1.0 for i in range(4))
        expected = inertia_coefficients(TABLE_2.scaled(mass=f))
        dyn = RigidBodyDynamics(robot)
        M_straight = dyn.mass_matrix(np.zeros(4))
        M_bent = dyn.mass_matrix(np.array([0.0, np.pi / 2, 0.0, 0.0]))
        measured = {
            "P1": M_bent[0, 0],  # c2 = 0
            "P2": M_straight[0, 0] - M_bent[0, 0],
            "P3": M_bent[1, 1],
            "P4": M_bent[2, 2],
            "P5": M_bent[3, 3],
        }
        for name, value in measured.items():
            assert value == pytest.approx(getattr(expected, name), abs=1e-12), name
        np.testing.assert_allclose(robot.viscous, 5.0 * np.array(f))
        np.testing.assert_allclose(robot.coulomb, 10.0 * np.array(f))


def test_table_2_coefficients_by_hand():
    # Independent arithmetic on Table 2 (docs/paper.md, eq. 62-66).
    P = inertia_coefficients(TABLE_2)
    assert P.P1 == pytest.approx(0.17787 + 15 * 0.0625 + 12 * 0.29 + 6 * 0.41)
    assert P.P2 == pytest.approx(4.8)
    assert P.P3 == pytest.approx(0.157 + 12 * 0.04 + 0.16 * 6)
    assert P.P4 == pytest.approx(6.0)
    assert P.P5 == pytest.approx(0.02)


def test_joint_4_turns_against_joints_1_and_2(scara):
    M = RigidBodyDynamics(scara).mass_matrix(np.zeros(4))
    assert M[0, 3] == pytest.approx(-0.02) and M[1, 3] == pytest.approx(-0.02)


def test_gravity_acts_on_the_quill_only(scara):
    G = RigidBodyDynamics(scara).gravity(np.array([0.4, -1.0, -0.3, 2.0]))
    np.testing.assert_allclose(G, [0.0, 0.0, 6.0 * 9.81, 0.0], atol=1e-12)


def test_forward_kinematics_matches_yourdfpy(scara, rng):
    urdf = yourdfpy.URDF.load(str(URDF), build_scene_graph=True, load_meshes=False)
    model, data = scara.model, scara.model.createData()
    q, _ = random_states(rng, 50)
    for qi in q:
        pin.framesForwardKinematics(model, data, qi)
        urdf.update_cfg(dict(zip(urdf.actuated_joint_names, qi)))
        for frame in ("link1", "link2", "link3", "link4", "tool0"):
            expected = urdf.get_transform(frame, "base_link")
            actual = data.oMf[model.getFrameId(frame)].homogeneous
            np.testing.assert_allclose(actual, expected, atol=1e-12, err_msg=frame)


def test_urdf_carries_limits_and_table_2_friction(scara):
    np.testing.assert_array_equal(scara.viscous, TABLE_2.viscous)
    np.testing.assert_array_equal(scara.coulomb, TABLE_2.coulomb)
    np.testing.assert_array_equal(scara.effort_limit, TABLE_2.effort_limits)
    np.testing.assert_array_equal(scara.model.lowerPositionLimit, TABLE_2.lower_limits)
    np.testing.assert_array_equal(scara.model.upperPositionLimit, TABLE_2.upper_limits)
    np.testing.assert_array_equal(scara.model.velocityLimit, TABLE_2.velocity_limits)


def test_reference_stays_inside_joint_limits():
    from robust_ctrl.paper import paper_reference

    ref = paper_reference()
    q = np.array([ref.sample(t).q for t in np.linspace(0, 2 * np.pi, 200)])
    assert np.all(q > TABLE_2.lower_limits) and np.all(q < TABLE_2.upper_limits)


def test_geometry_is_primitive_shapes(scara):
    assert scara.visual_model.ngeoms == scara.collision_model.ngeoms == 5
    kinds = {type(g.geometry).__name__ for g in scara.visual_model.geometryObjects}
    assert kinds == {"Box", "Cylinder"}


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("masses", (15.0, 0.0, 3.0, 3.0), "masses"),
        ("masses", (15.0, 12.0, -3.0, 3.0), "masses"),
        ("inertias", (0.02087, -0.087, 0.05, 0.02), "inertias"),
        ("link_lengths", (0.5, 0.0), "link_lengths"),
        ("viscous", (5.0, 5.0, -1.0, 5.0), "viscous"),
        ("masses", (15.0, 12.0, 3.0), "masses"),
        ("coulomb", (10.0, np.nan, 10.0, 10.0), "coulomb"),
    ],
)
def test_bad_parameters_are_refused(field, value, message):
    with pytest.raises(ValueError, match=message):
        ScaraParameters(**{field: value})


def test_closed_form_rejects_wrong_sizes():
    with pytest.raises(ValueError, match=r"q must have shape \(4,\)"):
        ClosedFormScara().mass_matrix(np.zeros(3))
