import example_robot_data
import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.paper import paper_reference
from robust_ctrl.reference.joint_space import Quintic, SampledTrajectory, Sinusoid
from robust_ctrl.reference.poses import default_reference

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


def test_paper_reference_starts_exactly_where_eq_67_to_70_do():
    # eq. (67)-(70) at t = 0, sin 0 = 0 and cos 0 = 1: no rounding residue.
    r = paper_reference().sample(0.0)
    assert np.array_equal(r.dq, [0.1, 0.0, 0.0, 0.0])
    assert np.array_equal(r.ddq, [0.0, -0.1, -0.1, -0.1])
    assert not np.any(np.signbit(r.dq[1:])) and not np.signbit(r.ddq[0])
    np.testing.assert_array_equal(np.sign(r.dq), [1.0, 0.0, 0.0, 0.0])  # sgn(0) = 0
    # q_d(0) = offset + 0.1 cos 0, evaluated in binary: -0.3 + 0.1 is one ulp
    # above -0.2 (the decimal offsets are not binary fractions), the others
    # are the decimal values exactly.
    assert np.array_equal(r.q, [-0.2, 0.3 + 0.1, -0.3 + 0.1, 0.1 + 0.1])
    assert np.array_equal(r.q[[0, 1, 3]], [-0.2, 0.4, 0.2])
    np.testing.assert_array_max_ulp(r.q, [-0.2, 0.4, -0.2, 0.2], maxulp=1)


def test_cosine_waveform_is_a_cosine():
    a, w, phi = np.array([0.2, 0.1, 0.05]), np.array([1.0, 2.0, 3.0]), 0.3
    ref = Sinusoid(np.zeros(3), a, w, phi, waveform=("cos", "sin", "cos"))
    for t in (0.0, 0.4, 2.5):
        r = ref.sample(t)
        angle = w * t + phi
        np.testing.assert_allclose(
            r.q, a * np.array([np.cos(angle[0]), np.sin(angle[1]), np.cos(angle[2])])
        )
        np.testing.assert_allclose(
            r.dq,
            a * w * np.array([-np.sin(angle[0]), np.cos(angle[1]), -np.sin(angle[2])]),
        )
    check_derivatives(ref, np.linspace(0, 3, 7))
    shifted = Sinusoid(np.zeros(3), a, w, [phi + np.pi / 2, phi, phi + np.pi / 2])
    for t in (0.0, 1.1):
        for exact, approximate in zip(ref.sample(t), shifted.sample(t)):
            np.testing.assert_allclose(exact, approximate, atol=1e-15)


def test_default_reference_velocity_is_exactly_zero_on_its_cosine_joints():
    model = example_robot_data.load("panda").model
    dq = default_reference(model).sample(0.0).dq
    assert dq[0] > 0.0
    assert np.array_equal(dq[1:], np.zeros(model.nv - 1))


def _bits(array):
    return np.ascontiguousarray(array, dtype=np.float64).view(np.uint64)


def test_tangent_and_tangent_many_agree_bit_for_bit():
    panda = example_robot_data.load("panda").model
    pendulum = example_robot_data.load("double_pendulum_continuous").model
    references = [
        paper_reference(),
        default_reference(panda),
        default_reference(pendulum),
        Sinusoid(
            [0.1, -0.2, 0.3],
            [0.2, -0.1, 0.05],
            [1.0, 2.5, 3.0],
            [0.0, 0.5, -1.0],
            waveform=["cos", "sin", "cos"],
        ),
        # joints sharing a frequency and phase share their sines and cosines
        # in tangent_many (a -0.0 phase is not 0.0's pair)
        Sinusoid(
            np.zeros(4),
            [0.3, 0.2, -0.1, 0.4],
            [2.0, 0.5, 2.0, 2.0],
            [0.0, 0.0, 0.0, -0.0],
            waveform="cos",
        ),
        Sinusoid(np.zeros(3), [0.3, 0.2, 0.1], -1.5, 0.25),
        Quintic([0.0, 1.0], [1.0, -1.0], duration=2.0),
        SampledTrajectory(
            np.linspace(0.0, 6.0, 41),
            np.column_stack([np.sin(np.linspace(0.0, 6.0, 41)), np.ones(41)]),
        ),
        SampledTrajectory(
            np.linspace(0.5, 3.0, 6),
            [pin.randomConfiguration(pendulum) for _ in range(6)],
            model=pendulum,
        ),
    ]
    rng = np.random.default_rng(12)
    times = np.concatenate([np.arange(2001) * 3e-3, rng.uniform(0.0, 50.0, 200)])
    for ref in references:
        many = ref.tangent_many(times)
        for k, t in enumerate(times):
            one = ref.tangent(float(t))
            for i in range(3):
                assert np.array_equal(_bits(many[i][k]), _bits(one[i])), (ref, t, i)


def test_bad_waveforms_are_refused():
    with pytest.raises(ValueError, match="waveform must be 'sin' or 'cos' in every"):
        Sinusoid(np.zeros(2), [1.0, 1.0], waveform="tan")
    with pytest.raises(ValueError, match="got 'cosine' at index 1"):
        Sinusoid(np.zeros(2), [1.0, 1.0], waveform=["sin", "cosine"])
    with pytest.raises(ValueError, match=r"waveform must have 2 entries .* got 3"):
        Sinusoid(np.zeros(2), [1.0, 1.0], waveform=["sin", "cos", "cos"])
    with pytest.raises(ValueError, match="waveform must be 'sin', 'cos' or a sequence"):
        Sinusoid(np.zeros(2), [1.0, 1.0], waveform=3)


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


def natural_piecewise_cubic(knots, start, slope, moments):
    """An independent natural C2 spline: s'' piecewise linear through ``moments``.

    Integrates s'' twice in closed form from s(t_0) = start, s'(t_0) = slope,
    interval after interval (no linear system). Returns a function
    t -> (s, s', s'') for t in [t_0, t_T], each (nv,).
    """
    h = np.diff(knots)
    values, slopes = [np.asarray(start, float)], [np.asarray(slope, float)]
    for i, hi in enumerate(h):
        dm = moments[i + 1] - moments[i]
        values.append(
            values[i] + slopes[i] * hi + moments[i] * hi**2 / 2 + dm * hi**2 / 6
        )
        slopes.append(slopes[i] + moments[i] * hi + dm * hi / 2)

    def evaluate(t):
        i = min(int(np.searchsorted(knots, t, side="right")) - 1, len(h) - 1)
        a, dm = t - knots[i], moments[i + 1] - moments[i]
        return (
            values[i] + slopes[i] * a + moments[i] * a**2 / 2 + dm * a**3 / (6 * h[i]),
            slopes[i] + moments[i] * a + dm * a**2 / (2 * h[i]),
            moments[i] + dm * a / h[i],
        )

    return np.array(values), evaluate


def dense_natural_spline(times, values):
    """The natural spline by a dense solve of its moment equations (a reference).

    Returns a function t -> (s, s', s'') for t in [t_0, t_T).
    """
    n, h = len(times), np.diff(times)
    system, rhs = np.zeros((n, n)), np.zeros_like(values)
    system[0, 0] = system[-1, -1] = 1.0
    for i in range(1, n - 1):
        system[i, i - 1 : i + 2] = (h[i - 1] / 6, (h[i - 1] + h[i]) / 3, h[i] / 6)
        rhs[i] = (values[i + 1] - values[i]) / h[i] - (values[i] - values[i - 1]) / h[
            i - 1
        ]
    m = np.linalg.solve(system, rhs)

    def evaluate(t):
        i = int(np.searchsorted(times, t, side="right")) - 1
        a, b = (times[i + 1] - t) / h[i], (t - times[i]) / h[i]
        y = values
        return (
            a * y[i]
            + b * y[i + 1]
            + ((a**3 - a) * m[i] + (b**3 - b) * m[i + 1]) * h[i] ** 2 / 6,
            (y[i + 1] - y[i]) / h[i]
            + (-(3 * a * a - 1) * m[i] + (3 * b * b - 1) * m[i + 1]) * h[i] / 6,
            a * m[i] + b * m[i + 1],
        )

    return evaluate


def test_sampled_spline_reproduces_a_natural_piecewise_cubic():
    # The natural interpolating spline is unique: through the knots of a C2
    # piecewise cubic with s'' = 0 at both ends, it is that cubic.
    rng = np.random.default_rng(3)
    knots = np.cumsum(np.concatenate([[0.2], rng.uniform(0.05, 0.4, 30)]))
    moments = rng.normal(size=(31, 3))
    moments[0] = moments[-1] = 0.0
    values, exact = natural_piecewise_cubic(
        knots, [0.3, -0.1, 0.0], [1, 0, -2], moments
    )
    ref = SampledTrajectory(knots, values)
    for t in np.concatenate([knots[:-1], rng.uniform(knots[0], knots[-1], 200)]):
        s, ds, dds = exact(t)
        x, dx, ddx = ref.tangent(float(t))
        np.testing.assert_allclose(x + values[0], s, rtol=0, atol=1e-10)
        np.testing.assert_allclose(dx, ds, rtol=0, atol=1e-10)
        np.testing.assert_allclose(ddx, dds, rtol=0, atol=1e-10)


def test_sampled_spline_reproduces_a_line_and_has_natural_ends():
    # A line is the only polynomial the natural end conditions (s'' = 0 at
    # both ends) admit; a cubic's samples give a spline with s'' = 0 there.
    times = np.array([0.0, 0.3, 0.4, 1.1, 1.5, 2.0])
    line = SampledTrajectory(times, np.column_stack([2.0 - 3.0 * times, 0.5 * times]))
    for t in (0.0, 0.17, 0.4, 1.3, 1.99):
        x, dx, ddx = line.tangent(t)
        np.testing.assert_allclose(x, [-3.0 * t, 0.5 * t], rtol=0, atol=1e-13)
        np.testing.assert_allclose(dx, [-3.0, 0.5], rtol=0, atol=1e-13)
        np.testing.assert_allclose(ddx, 0.0, rtol=0, atol=1e-12)
    cubic = SampledTrajectory(times, (times**3 - times)[:, None])
    assert abs(cubic.tangent(0.0)[2][0]) < 1e-12
    assert abs(cubic.tangent(np.nextafter(2.0, 0.0))[2][0]) < 1e-12
    assert abs(cubic.tangent(1.0)[2][0] - 6.0) > 0.1  # not the cubic: s'' != 6 t


def test_sampled_spline_equals_a_dense_solve_of_the_moment_equations():
    rng = np.random.default_rng(8)
    for n in (2, 3, 4, 60):
        times = np.cumsum(rng.uniform(0.1, 1.0, n))
        positions = rng.normal(size=(n, 3))
        dense = dense_natural_spline(times, positions - positions[0])
        ref = SampledTrajectory(times, positions)
        for t in rng.uniform(times[0], times[-1], 100):
            for got, want in zip(ref.tangent(float(t)), dense(t)):
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_sampled_spline_outside_its_span():
    times = np.array([1.0, 2.0, 4.0])
    positions = np.array([[0.0, 1.0], [1.0, 0.0], [3.0, 2.0]])
    ref = SampledTrajectory(times, positions)
    early, first = ref.sample(0.2), ref.sample(1.0)
    for a, b in zip(early, first):
        np.testing.assert_array_equal(a, b)
    for t in (4.0, 9.0):
        late = ref.sample(t)
        np.testing.assert_array_equal(late.q, positions[-1])
        np.testing.assert_array_equal(late.dq, [0.0, 0.0])
        np.testing.assert_array_equal(late.ddq, [0.0, 0.0])


def test_sampled_spline_of_5000_samples_passes_through_them():
    # the dense n x n solve it replaced took seconds at this size
    rng = np.random.default_rng(5)
    times = np.cumsum(rng.uniform(5e-4, 1.5e-3, 5000))
    positions = rng.normal(size=(5000, 7))
    ref = SampledTrajectory(times, positions)
    np.testing.assert_allclose(ref.sample(times[2500]).q, positions[2500], atol=1e-12)


def test_default_reference_takes_a_robot_model_or_its_pinocchio_model():
    from robust_ctrl.reference.poses import default_reference
    from robust_ctrl.robots.scara import load_scara

    robot = load_scara()
    by_robot, by_model = default_reference(robot), default_reference(robot.model)
    for t in (0.0, 0.7, 2.1):
        np.testing.assert_array_equal(by_robot.sample(t).q, by_model.sample(t).q)
    with pytest.raises(
        TypeError, match=r"model must be a RobotModel or a pinocchio\.Model"
    ):
        default_reference("scara.urdf")


def test_default_reference_centres_on_a_named_pose_of_the_model():
    # z1's SRDF names "arm_up": joint2 = 0.26178, joint3 = -0.26178 rad
    from robust_ctrl.model.robot_model import RobotModel
    from robust_ctrl.reference.poses import named_poses

    arm = RobotModel.from_example_robot_data("z1")
    poses = named_poses(arm)
    assert set(poses) >= {"home", "arm_up"}
    expected = np.zeros(arm.nq)
    expected[1], expected[2] = 0.26178, -0.26178
    np.testing.assert_allclose(poses["arm_up"], expected)
    ref = default_reference(arm, amplitude=0.05, frequency=2.0, center="arm_up")
    np.testing.assert_allclose(ref.origin, expected)
    # joint 1 a sin(w t), the others a cos(w t), around the pose
    t = 0.3
    offset = np.full(arm.nv, 0.05 * np.cos(2.0 * t))
    offset[0] = 0.05 * np.sin(2.0 * t)
    np.testing.assert_allclose(ref.sample(t).q, expected + offset, atol=1e-15)
    check_derivatives(ref, [0.1, 0.7], tol=1e-5)


def test_default_reference_takes_a_centre_and_per_joint_amplitudes():
    model = example_robot_data.load("ur5").model
    center = np.linspace(-0.5, 0.5, model.nq)
    amplitude = np.linspace(0.01, 0.06, model.nv)
    ref = default_reference(model, amplitude, 3.0, center=center)
    np.testing.assert_array_equal(ref.origin, center)
    np.testing.assert_array_equal(ref.amplitude, amplitude)
    np.testing.assert_array_equal(ref.frequency, np.full(model.nv, 3.0))
    # the old call is unchanged: mid-range centre, a scalar amplitude
    old = default_reference(model, 0.1, 1.0)
    middle = 0.5 * (model.lowerPositionLimit + model.upperPositionLimit)
    np.testing.assert_allclose(old.origin, middle)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"center": "nowhere"}, "center: the model has no pose 'nowhere'"),
        ({"center": [0.0, 1.0]}, "center"),
        ({"amplitude": [0.1, 0.1]}, "amplitude"),
        ({"amplitude": [0.1, 0.0, 0.1, 0.1, 0.1, 0.1]}, "amplitude must be > 0"),
    ],
)
def test_default_reference_refuses_a_bad_centre_or_amplitude(kwargs, needle):
    from robust_ctrl.errors import ConfigurationError

    model = example_robot_data.load("ur5").model
    with pytest.raises(ConfigurationError, match=needle.replace("(", r"\(")):
        default_reference(model, **kwargs)
