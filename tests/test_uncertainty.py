import numpy as np
import pytest

from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.uncertainty import (
    add_payload,
    paper_uncertainty,
    random_link_scaling,
    scale_links,
)
from robust_ctrl.robots.closed_form import ClosedFormScara
from robust_ctrl.robots.scara import TABLE_2


def test_paper_uncertainty_leaves_nominal_untouched(scara):
    before = RigidBodyDynamics(scara).mass_matrix(np.zeros(4))
    paper_uncertainty(scara, +1)
    np.testing.assert_array_equal(
        RigidBodyDynamics(scara).mass_matrix(np.zeros(4)), before
    )
    np.testing.assert_array_equal(scara.viscous, [5.0] * 4)


def test_inertia_scales_with_mass_when_asked(scara):
    f = (2.0, 1.0, 1.0, 0.5)
    robot = scale_links(scara, mass=f, inertia_scaling="with_mass")
    oracle = ClosedFormScara(TABLE_2.scaled(mass=f, inertia=f))
    q = np.array([0.1, 0.7, -0.2, 0.3])
    np.testing.assert_allclose(
        RigidBodyDynamics(robot).mass_matrix(q), oracle.mass_matrix(q), atol=1e-12
    )


def test_payload_at_tool_is_extra_mass_on_link_4(scara):
    # tool0 lies on joint 4's axis: a point payload there is the same as m4 + mp.
    robot = add_payload(scara, "tool0", 2.0)
    oracle = ClosedFormScara(TABLE_2.scaled(mass=(1.0, 1.0, 1.0, 5.0 / 3.0)))
    q = np.array([0.4, -1.1, -0.1, 2.0])
    np.testing.assert_allclose(
        RigidBodyDynamics(robot).mass_matrix(q), oracle.mass_matrix(q), atol=1e-12
    )


def test_random_scaling_is_reproducible_and_bounded(scara):
    a = random_link_scaling(scara, np.random.default_rng(7))
    b = random_link_scaling(scara, np.random.default_rng(7))
    np.testing.assert_array_equal(a.viscous, b.viscous)
    ratio = a.viscous / scara.viscous
    assert np.all((ratio >= 0.85) & (ratio <= 1.15))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"sign": 0}, "sign"),
        ({"level": 1.5}, "level"),
        ({"links": (7,)}, "links"),
    ],
)
def test_paper_uncertainty_refuses_bad_options(scara, kwargs, message):
    with pytest.raises(ValueError, match=message):
        paper_uncertainty(scara, **kwargs)


def test_scale_links_refuses_bad_factors(scara):
    with pytest.raises(ValueError, match=r"mass must have shape \(4,\)"):
        scale_links(scara, mass=[1.0, 1.0])
    with pytest.raises(ValueError, match="mass must be > 0"):
        scale_links(scara, mass=[1.0, 0.0, 1.0, 1.0])


def test_payload_refuses_unknown_frame(scara):
    with pytest.raises(ValueError, match="frame 'gripper' does not exist"):
        add_payload(scara, "gripper", 1.0)
