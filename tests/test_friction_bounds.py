"""Absolute friction bounds: declared, drawn, tabled, searched and designed for."""

import itertools

import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.analysis.report import DesignReport
from robust_ctrl.campaign.draw import draw_conditions, draw_parameters, problem_for
from robust_ctrl.campaign.table import TABLE_FORMAT, campaign_columns
from robust_ctrl.design.basis import DesignBasis
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.reference.poses import default_reference
from robust_ctrl.robustness.box import UncertaintyBox

# the SCARA's URDF has v = 5 N m s/rad and h = 10 N m on every joint: joint 1's
# bounds lie above it, joint 2's below, joint 3's straddle it, joint 4's hold it
VISCOUS = ([6.0, 1.0, 4.0, 5.0], [9.0, 3.0, 5.5, 5.0])
COULOMB = ([12.0, 4.0, 9.0, 10.0], [15.0, 8.0, 10.0, 10.0])
DECLARED = UncertaintyDistribution(mass=0.0, viscous=VISCOUS, coulomb=COULOMB)


@pytest.fixture(scope="module")
def base():
    return PaperScenario(duration=0.05).problem()


def rho(robot, q, dq, ddq):
    """Inverse dynamics with the model's own friction, from Pinocchio's RNEA."""
    model = robot.model
    torque = pin.rnea(model, model.createData(), q, dq, ddq)
    return torque + model.damping * dq + model.friction * np.sign(dq)


def test_absolute_bounds_enter_the_mismatch_as_a_brute_force_over_the_box(scara):
    reference = default_reference(scara)
    basis = DesignBasis.build(scara, reference, DECLARED, 1e-3, duration=2.0)
    box = UncertaintyBox.of(DECLARED, scara)
    # joint 4's zero-width ranges are not searched
    assert box.names == (
        "viscous_abs_1",
        "viscous_abs_2",
        "viscous_abs_3",
        "coulomb_abs_1",
        "coulomb_abs_2",
        "coulomb_abs_3",
    )
    worst = np.zeros(scara.nv)
    vertices = list(itertools.product([0.0, 1.0], repeat=box.dimension))
    for unit in vertices:
        draw = box.draw(np.array(unit), 0)
        true = scara.copy()
        true.model.damping = draw.viscous_abs
        true.model.friction = draw.coulomb_abs
        for q, dq, ddq in zip(*basis.states, strict=True):
            mismatch = np.abs(rho(true, q, dq, ddq) - rho(scara, q, dq, ddq))
            worst = np.maximum(worst, mismatch)
    assert len(vertices) == 64
    # on every joint the largest deviations of v and h lie on one side of the
    # nominal, so the design's sum of extremes is reached at a vertex
    np.testing.assert_allclose(basis.mismatch, worst, rtol=1e-12, atol=1e-12)
    assert worst[0] > 4.0 * 0.1 and worst[3] == 0.0
    # the relative declaration would bound something else
    relative = DesignBasis.build(
        scara, reference, UncertaintyDistribution(mass=0.0), 1e-3, duration=2.0
    )
    assert not np.allclose(relative.mismatch, basis.mismatch)
    np.testing.assert_allclose(basis.viscous_max, VISCOUS[1])


def test_a_bound_straddling_the_nominal_is_bounded_not_underestimated(scara):
    # worst viscous deviation below the nominal, worst Coulomb one above:
    # no vertex has both, the design's bound still covers every vertex
    declared = UncertaintyDistribution(
        mass=0.0, viscous=(2.0, 6.0), coulomb=(9.0, 14.0)
    )
    basis = DesignBasis.build(scara, default_reference(scara), declared, 1e-3)
    worst = np.zeros(scara.nv)
    for v, h in itertools.product([2.0, 6.0], [9.0, 14.0]):
        true = scara.copy()
        true.model.damping = np.full(4, v)
        true.model.friction = np.full(4, h)
        for q, dq, ddq in zip(*basis.states, strict=True):
            worst = np.maximum(
                worst, np.abs(rho(true, q, dq, ddq) - rho(scara, q, dq, ddq))
            )
    assert np.all(basis.mismatch >= worst - 1e-12)
    speed = np.max(np.abs(basis.states[1]), axis=0)
    np.testing.assert_allclose(basis.mismatch, 3.0 * speed + 4.0, rtol=1e-12)


def test_draws_replace_the_urdf_values_in_the_true_plant_only(base):
    draws = draw_conditions(DECLARED, base.nominal, 200, seed=1)
    viscous = np.array([d.viscous_abs for d in draws])
    coulomb = np.array([d.coulomb_abs for d in draws])
    for values, (lo, hi) in ((viscous, VISCOUS), (coulomb, COULOMB)):
        assert np.all(values >= lo) and np.all(values <= hi)
        width = np.array(hi) - np.array(lo)
        # uniform over the range: 200 draws come within 5 % of both ends
        assert np.all(values.min(axis=0) - lo <= 0.05 * width)
        assert np.all(hi - values.max(axis=0) <= 0.05 * width)
    assert all(np.array_equal(d.viscous, np.ones(4)) for d in draws)
    study = problem_for(base, DECLARED, draws[0])
    np.testing.assert_array_equal(study.true.model.damping, draws[0].viscous_abs)
    np.testing.assert_array_equal(study.true.model.friction, draws[0].coulomb_abs)
    np.testing.assert_array_equal(study.nominal.model.damping, np.full(4, 5.0))


def test_campaign_tables_hold_the_drawn_values_beside_the_factors(base):
    assert TABLE_FORMAT == 5
    columns = campaign_columns(4, 4)
    for name in ("viscous_1", "coulomb_4", "viscous_abs_1", "coulomb_abs_4"):
        assert name in columns
    draw = draw_conditions(DECLARED, base.nominal, 1, seed=2)[0]
    row = draw_parameters(draw, DECLARED)
    assert row["viscous_abs_2"] == draw.viscous_abs[1] and row["viscous_2"] == 1.0
    relative = UncertaintyDistribution()
    row = draw_parameters(
        draw_conditions(relative, base.nominal, 1, seed=2)[0], relative
    )
    assert row["viscous_abs_1"] is None and row["coulomb_abs_4"] is None
    assert row["viscous_1"] != 1.0


def test_the_box_scales_absolute_bounds_about_the_nominal(scara):
    box = UncertaintyBox.of(DECLARED, scara, alpha=0.5)
    index = box.names.index("viscous_abs_2")
    # nominal 5, bounds [1, 3]: alpha 0.5 gives [3, 4]
    assert (box.lower[index], box.upper[index]) == (3.0, 4.0)
    scaled = box.distribution()
    np.testing.assert_allclose(scaled.viscous[0], [5.5, 3.0, 4.5, 5.0])
    np.testing.assert_allclose(scaled.coulomb[1], [12.5, 9.0, 10.0, 10.0])
    wide = UncertaintyBox.of(DECLARED, scara, alpha=3.0)
    # floored at zero: 5 + 3 (1 - 5) < 0 and 5 + 3 (3 - 5) < 0; still searched
    # (what is searched follows the declaration, not alpha)
    index = wide.names.index("viscous_abs_2")
    assert (wide.lower[index], wide.upper[index]) == (0.0, 0.0)
    assert wide.names == box.names


def test_the_design_report_prints_the_bounds(scara):
    basis = DesignBasis.build(scara, default_reference(scara), DECLARED, 1e-3)
    text = str(DesignReport.design(basis, ["smc_sat"]))
    assert "viscous in [(6, 1, 4, 5), (9, 3, 5.5, 5)] N m s/rad" in text
    assert "coulomb in [(12, 4, 9, 10), (15, 8, 10, 10)] N m" in text


def test_a_factor_and_bounds_for_one_coefficient_are_refused(scara):
    assert UncertaintyDistribution().friction == 0.15
    assert UncertaintyDistribution(viscous=(0.0, 1.0)).friction == 0.0
    with pytest.raises(ConfigurationError, match=r"friction.*viscous.*both"):
        UncertaintyDistribution(friction=0.1, viscous=(0.0, 1.0))
    with pytest.raises(ConfigurationError, match=r"coulomb needs lo <= hi"):
        UncertaintyDistribution(coulomb=(2.0, 1.0))
    with pytest.raises(ConfigurationError, match=r"viscous lo must be finite and >= 0"):
        UncertaintyDistribution(viscous=(-1.0, 1.0))
    with pytest.raises(ConfigurationError, match=r"a pair \(lo, hi\)"):
        UncertaintyDistribution(viscous=1.0)
    wrong = UncertaintyDistribution(viscous=([0.0, 0.0], [1.0, 1.0]))
    with pytest.raises(ConfigurationError, match=r"viscous lo .* shape \(4,\)"):
        wrong.friction_bounds(scara)
