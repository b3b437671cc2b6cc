import example_robot_data
import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.paper import paper_reference
from robust_ctrl.reference import (
    Quintic,
    SampledTrajectory,
    Sinusoid,
    default_reference,
)

H = 1e-5


def check_derivatives(reference, times, model=None, tol=1e-6):
    """dq and ddq against central finite differences of q and dq."""
    for t in times:
        now = reference.sample(t)
        before, after = reference.sample(t - H), reference.sample(t + H)
        if model is None:
            dq_fd = (after.q - before.q) / (2 * H)
        else:
            dq_fd = pin.difference(model, before.q, after.q) / (2 * H)
        np.testing.assert_allclose(now.dq, dq_fd, atol=tol)
        np.testing.assert_allclose(now.ddq, (after.dq - before.dq) / (2 * H), atol=tol)


def test_paper_reference_is_eq_67_to_70():
    for t in (0.0, 0.7, 3.0):
        r = paper_reference().sample(t)
        np.testing.assert_allclose(
            r.q,
            [
                -0.2 + 0.1 * np.sin(t),
                0.3 + 0.1 * np.cos(t),
                -0.3 + 0.1 * np.cos(t),
                0.1 + 0.1 * np.cos(t),
            ],
            atol=1e-15,
        )


def test_sinusoid_derivatives_are_consistent():
    ref = Sinusoid([0.1, -0.2, 0.3], [0.2, 0.1, 0.05], [1.0, 2.0, 3.0], [0.0, 0.5, 1.0])
    check_derivatives(ref, np.linspace(0, 3, 7))


def test_quintic_derivatives_and_end_conditions():
    ref = Quintic([0.0, 1.0], [1.0, -1.0], duration=2.0)
    check_derivatives(ref, np.linspace(0.1, 1.9, 7))
    end = ref.sample(2.0)
    np.testing.assert_allclose(end.q, [1.0, -1.0])
    np.testing.assert_allclose(end.dq, 0.0, atol=1e-12)
    np.testing.assert_allclose(ref.sample(1.0).q, [0.5, 0.0])


def test_sampled_spline_interpolates_and_is_consistent():
    times = np.linspace(0, 2, 9)
    positions = np.column_stack([np.sin(times), times**2])
    ref = SampledTrajectory(times, positions)
    for t, p in zip(times, positions):
        np.testing.assert_allclose(ref.sample(t).q, p, atol=1e-12)
    check_derivatives(ref, np.linspace(0.05, 1.95, 11), tol=1e-5)
    np.testing.assert_allclose(ref.sample(1.3).q[0], np.sin(1.3), atol=2e-3)


def test_continuous_joint_reference_uses_the_lie_group():
    model = example_robot_data.load("double_pendulum_continuous").model
    ref = default_reference(model)
    assert (ref.nq, ref.nv) == (4, 2)
    check_derivatives(ref, np.linspace(0, 3, 5), model=model)
    q = ref.sample(1.0).q
    np.testing.assert_allclose(q[0] ** 2 + q[1] ** 2, 1.0)  # (cos, sin) of joint 1
    quintic = Quintic(
        pin.neutral(model), pin.randomConfiguration(model), 1.0, model=model
    )
    check_derivatives(quintic, [0.3, 0.6], model=model)


def test_default_reference_stays_inside_limits():
    model = example_robot_data.load("panda").model
    ref = default_reference(model)
    qs = np.array([ref.sample(t).q for t in np.linspace(0, 7, 50)])
    assert np.all(qs >= model.lowerPositionLimit) and np.all(
        qs <= model.upperPositionLimit
    )


def test_bad_references_are_refused():
    with pytest.raises(ValueError, match="amplitude must be finite"):
        Sinusoid(np.zeros(2), [np.nan, 1.0])
    with pytest.raises(ValueError, match=r"frequency must have shape \(2,\)"):
        Sinusoid(np.zeros(2), [1.0, 1.0], frequency=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="strictly increasing"):
        SampledTrajectory([0.0, 1.0, 1.0], np.zeros((3, 2)))
    with pytest.raises(ValueError, match="duration"):
        Quintic([0.0], [1.0], duration=0.0)
    with pytest.raises(ValueError, match="a model is needed"):
        Sinusoid(np.zeros(4), np.ones(2))
