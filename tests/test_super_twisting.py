"""Super-twisting SMC in both readings: the equations, batches, state, design, runs."""

import math
import warnings

import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.closed_loop.inputs import instants_of
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.simulation import simulate_many
from robust_ctrl.controllers.base import BatchState, TrackingState, law_batch
from robust_ctrl.controllers.registry import registration
from robust_ctrl.controllers.super_twisting import (
    CHATTER_SHARE,
    PAPER_DECLARED,
    PDSuperTwisting,
    SuperTwistingSMC,
    rate_bounds,
)
from robust_ctrl.design.basis import BOUND_MARGIN, DesignBasis
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.friction import JointFriction
from robust_ctrl.model.nominal import NominalModel
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import (
    UncertaintyDistribution,
    add_payload,
    scale_links,
)
from robust_ctrl.native.extension import law_rows, native_available
from robust_ctrl.paper import PAPER_DURATION, paper_reference
from robust_ctrl.paper.iae_table import format_report, run_benchmark
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.reference.base import ReferencePoint
from robust_ctrl.reference.poses import default_reference
from robust_ctrl.robots.closed_form import ClosedFormScara

KEYS = ("super_twisting", "pd_super_twisting")
PERIOD = 1e-3


def random_state(rng, nv=4, t=0.0):
    q = rng.uniform(-1, 1, nv)
    dq = rng.uniform(-1, 1, nv)
    ref = ReferencePoint(
        q + rng.uniform(-0.1, 0.1, nv),
        dq + rng.uniform(-0.5, 0.5, nv),
        rng.uniform(-1, 1, nv),
    )
    return TrackingState(t, q, dq, ref, ref.q - q, ref.dq - dq)


def twisting_by_hand(u0, S, v, k1, k2, dt):
    """tau and the next v, joint by joint with scalar math (no numpy ufuncs)."""
    tau, after = [], []
    for j in range(len(S)):
        sgn = math.copysign(1.0, S[j]) if S[j] != 0.0 else 0.0
        tau.append(u0[j] + k1[j] * math.sqrt(abs(S[j])) * sgn + v[j])
        after.append(v[j] + dt * k2[j] * sgn)
    return np.array(tau), np.array(after)


@pytest.fixture(scope="module")
def ur5():
    return RobotModel.from_example_robot_data("ur5").with_armature(0.05)


@pytest.fixture(scope="module")
def paper_basis(scara_model):
    return DesignBasis.build(
        scara_model, paper_reference(), PAPER_DECLARED, 1e-4, 5.0, PAPER_DURATION
    )


@pytest.fixture(scope="module")
def scara_model():
    from robust_ctrl.robots.scara import load_scara

    return load_scara()


@pytest.fixture(scope="module")
def ur5_basis(ur5):
    declared = UncertaintyDistribution(
        mass=0.2, friction=0.2, payload_frame="tool0", payload_mass=1.0
    )
    return DesignBasis.build(ur5, default_reference(ur5.model), declared, PERIOD)


def test_model_based_reading_is_u_eq_of_eq_23_plus_the_twisting_terms(scara_model, rng):
    # u_eq from the closed-form SCARA of eq. (61), not from RNEA
    oracle = ClosedFormScara()
    k1, k2, gamma = np.array([3.0, 2.0, 8.0, 0.5]), np.array([4.0, 1.0, 9.0, 2.0]), 5.0
    law = SuperTwistingSMC(NominalModel(scara_model), gamma=gamma, k1=k1, k2=k2)
    bare = SuperTwistingSMC(
        NominalModel(scara_model), gamma, k1, k2, friction_compensation="none"
    )
    v = np.zeros(4)
    for step in range(3):  # an odd count: v, a sum of 3 terms +-T k2, is not 0
        x = random_state(rng, t=step * PERIOD)
        a = x.reference.ddq + gamma * x.de
        rigid = (
            oracle.mass_matrix(x.q) @ a
            + oracle.coriolis_matrix(x.q, x.dq) @ x.dq
            + oracle.gravity(x.q)
        )
        S = gamma * x.e + x.de
        tau, v_next = twisting_by_hand(
            rigid + oracle.friction(x.dq), S, v, k1, k2, PERIOD
        )
        np.testing.assert_allclose(law.compute(x), tau, rtol=0, atol=1e-10)
        bare_tau, _ = twisting_by_hand(rigid, S, v, k1, k2, PERIOD)
        np.testing.assert_allclose(bare.compute(x), bare_tau, rtol=0, atol=1e-10)
        law.advance(x, PERIOD)
        bare.advance(x, PERIOD)
        np.testing.assert_allclose(law.state, v_next, rtol=1e-15, atol=0)
        v = v_next
    assert np.all(v != 0.0)  # the integral moved


def test_pd_reading_is_pd_smc_linear_part_plus_the_twisting_terms(rng):
    kp, kd = np.array([300.0, 200.0, 100.0, 50.0]), np.array([60.0, 40.0, 20.0, 10.0])
    k1, k2 = np.array([3.0, 2.0, 8.0, 0.5]), np.array([4.0, 1.0, 9.0, 2.0])
    law = PDSuperTwisting(4, kp=kp, kd=kd, k1=k1, k2=k2)
    np.testing.assert_array_equal(law.gamma, kp / kd)  # eq. (36)
    v = np.zeros(4)
    for step in range(4):
        x = random_state(rng, t=step * PERIOD)
        S = 5.0 * x.e + x.de
        pd = [kp[j] * x.e[j] + kd[j] * x.de[j] for j in range(4)]
        tau, v_next = twisting_by_hand(pd, S, v, k1, k2, PERIOD)
        np.testing.assert_allclose(law.compute(x), tau, rtol=1e-15, atol=1e-15)
        law.advance(x, PERIOD)
        np.testing.assert_allclose(law.state, v_next, rtol=1e-15, atol=0)
        v = v_next


def test_the_root_term_vanishes_on_the_surface(rng):
    # S = 0 exactly: sgn(0) = 0 in both terms, so tau is the PD part and v stays
    law = PDSuperTwisting(2, kp=10.0, kd=2.0, k1=7.0, k2=3.0)
    e = np.array([0.2, -0.4])
    x = TrackingState(0.0, np.zeros(2), np.zeros(2), None, e, -5.0 * e)
    np.testing.assert_array_equal(law.compute(x), 10.0 * e + 2.0 * (-5.0 * e))
    law.advance(x, 0.1)
    np.testing.assert_array_equal(law.state, np.zeros(2))


@pytest.mark.parametrize("compensation", ["nominal", "none"])
def test_a_batch_is_its_laws_one_by_one_to_the_bit(scara_model, rng, compensation):
    nominal = NominalModel(scara_model)

    def laws(kind):
        gains = np.random.default_rng(7).uniform(0.5, 20.0, (5, 3, 4))
        if kind == "pd":
            return [PDSuperTwisting(4, 300.0, 60.0, g[0], g[1]) for g in gains]
        return [
            SuperTwistingSMC(nominal, g[2], g[0], g[1], compensation) for g in gains
        ]

    for kind in ("pd", "model"):
        batched, alone = laws(kind), laws(kind)
        batch = law_batch(batched)
        for step in range(6):
            singles = [random_state(rng, t=step * PERIOD) for _ in range(5)]
            r = singles[0].reference
            singles = [
                s._replace(reference=r, e=r.q - s.q, de=r.dq - s.dq) for s in singles
            ]
            x = BatchState(
                step * PERIOD,
                *(np.array([getattr(s, f) for s in singles]) for f in ("q", "dq")),
                r,
                *(np.array([getattr(s, f) for s in singles]) for f in ("e", "de")),
            )
            expected = np.array([law.compute(s) for law, s in zip(alone, singles)])
            np.testing.assert_array_equal(batch.compute(x), expected)
            batch.advance(x, PERIOD)
            for law, s in zip(alone, singles):
                law.advance(s, PERIOD)
            np.testing.assert_array_equal(
                batch.state, np.array([law.state for law in alone])
            )


def test_the_batch_advances_its_own_v_and_writes_it_back(rng):
    laws = [PDSuperTwisting(4, k1=2.0, k2=50.0) for _ in range(3)]
    laws[2].restore(np.array([1.0, -2.0, 3.0, -4.0]))
    batch = law_batch(laws)
    x = random_state(rng)
    X = BatchState(
        0.0,
        *(np.tile(a, (3, 1)) for a in (x.q, x.dq)),
        x.reference,
        *(np.tile(a, (3, 1)) for a in (x.e, x.de)),
    )
    for _ in range(3):
        batch.advance(X, PERIOD)
    moved = 3 * PERIOD * 50.0 * np.sign(5.0 * x.e + x.de)
    np.testing.assert_allclose(batch.state[:2], np.tile(moved, (2, 1)), rtol=1e-15)
    np.testing.assert_allclose(
        batch.state[2], np.array([1.0, -2.0, 3.0, -4.0]) + moved, rtol=1e-15
    )
    # the laws keep their own v until the batch gives it back
    np.testing.assert_array_equal(laws[0].state, np.zeros(4))
    batch.write_back()
    for i, law in enumerate(laws):
        np.testing.assert_array_equal(law.state, batch.state[i])
    with pytest.raises(ConfigurationError, match="state must be finite"):
        laws[0].restore(np.array([np.nan, 0.0, 0.0, 0.0]))


@pytest.mark.parametrize(
    "kwargs, name",
    [({"k1": 0.0}, "k1"), ({"k2": -1.0}, "k2"), ({"k1": np.ones(3)}, "k1")],
)
def test_bad_gains_are_refused_by_name(scara_model, kwargs, name):
    with pytest.raises(ConfigurationError, match=name):
        PDSuperTwisting(4, **kwargs)
    with pytest.raises(ConfigurationError, match=name):
        SuperTwistingSMC(NominalModel(scara_model), **kwargs)


def test_an_unknown_friction_compensation_is_refused(scara_model):
    with pytest.raises(ConfigurationError, match="friction_compensation"):
        SuperTwistingSMC(NominalModel(scara_model), friction_compensation="half")


def test_the_rate_bound_covers_members_of_the_set(ur5, ur5_basis):
    # random members of the declared set (links' masses and rotational
    # inertias, the payload, viscous friction), differentiated along the
    # reference at the basis's samples with a fine central difference
    mismatch_rate, rho_rate = rate_bounds(ur5_basis)
    reference = default_reference(ur5.model)
    u = ur5_basis.uncertainty
    rng = np.random.default_rng(2)
    nominal = ur5.model
    data = nominal.createData()
    worst_mismatch = worst_rho = np.zeros(ur5.nv)
    h = 1e-5
    for _ in range(6):
        member = ur5.copy()
        for joint in range(1, member.model.njoints):
            body = member.model.inertias[joint]
            member.model.inertias[joint] = pin.Inertia(
                body.mass * (1 + rng.uniform(-u.mass, u.mass)),
                body.lever,
                body.inertia * (1 + rng.uniform(-u.mass, u.mass)),
            )
        member = add_payload(member, "tool0", rng.uniform(0.0, u.payload_mass))
        viscous = ur5.viscous * (1 + rng.uniform(-u.friction, u.friction, ur5.nv))
        mdata = member.model.createData()

        def torques(t, model, mdata, viscous):
            q, dq, ddq = reference.sample_many(np.array([t]))
            true = pin.rnea(model, mdata, q[0], dq[0], ddq[0]) + viscous * dq[0]
            rigid = pin.rnea(nominal, data, q[0], dq[0], ddq[0]) + ur5.viscous * dq[0]
            return true - rigid, true

        arm = (member.model, mdata, viscous)
        for t in ur5_basis.times[1:-1]:
            (m1, r1), (m0, r0) = torques(t + h, *arm), torques(t - h, *arm)
            worst_mismatch = np.maximum(worst_mismatch, np.abs(m1 - m0) / (2 * h))
            worst_rho = np.maximum(worst_rho, np.abs(r1 - r0) / (2 * h))
    # the design's coarse differences are within 2 % of a fine derivative
    assert np.all(worst_mismatch <= 1.02 * mismatch_rate + 1e-9)
    assert np.all(worst_rho <= 1.02 * rho_rate + 1e-9)
    assert np.all(worst_mismatch >= 0.2 * mismatch_rate)  # not a loose bound


def test_absolute_viscous_bounds_enter_the_rate_bound(ur5):
    # only viscous friction uncertain, in absolute bounds (0.5, 3) N m s/rad
    # about the model's: the mismatch's rate is (farthest end - v) |ddq_d|,
    # and |ddq_d| of a sinusoid peaks at a w^2
    declared = UncertaintyDistribution(mass=0.0, viscous=(0.5, 3.0))
    reference = default_reference(ur5.model)
    basis = DesignBasis.build(ur5, reference, declared, PERIOD)
    spread = np.maximum(np.abs(0.5 - ur5.viscous), np.abs(3.0 - ur5.viscous))
    peak = spread * reference.amplitude * reference.frequency**2
    mismatch_rate, _ = rate_bounds(basis)
    assert np.all(mismatch_rate <= peak * (1 + 1e-12))
    assert np.all(mismatch_rate >= 0.99 * peak)


@pytest.mark.parametrize("key", KEYS)
@pytest.mark.parametrize("which", ["paper", "ur5"])
def test_the_design_meets_levant_and_the_chatter_budget(
    request, paper_basis, ur5_basis, key, which
):
    basis = paper_basis if which == "paper" else ur5_basis
    designed = registration(key).design(basis)
    p = designed.parameters
    k1, k2 = p["k1"], p["k2"]
    mismatch_rate, rho_rate = rate_bounds(basis)
    L = mismatch_rate if key == "super_twisting" else rho_rate
    bound = basis.mismatch if key == "super_twisting" else basis.required_torque
    M = basis.inertia
    # Levant (1998): k2 > L and k1^2 >= 4 M L (k2 + L) / (k2 - L)
    assert np.all(k2 > L)
    assert np.all(k1**2 >= 4 * M * L * (k2 + L) / (k2 - L) * (1 - 1e-12))
    # v takes up the robust gain within 1 / w: (k2 - L) / (margin bound) >= w
    assert np.all((k2 - L) >= basis.bandwidth * BOUND_MARGIN * bound * (1 - 1e-12))
    # the sampled swing T k1^2 / M_eff fills the chatter budget where it binds
    swing = basis.control_period * k1**2 / basis.inertia_effective
    budget = CHATTER_SHARE * BOUND_MARGIN * np.maximum(bound, 1e-3 / BOUND_MARGIN)
    chatter = np.array([b == "chatter" for b in designed.binding])
    assert chatter.any()
    np.testing.assert_allclose(swing[chatter], budget[chatter], rtol=1e-12)
    assert np.all(swing[~chatter] >= budget[~chatter] * (1 - 1e-12))
    coulomb_noted = any("Coulomb" in note for note in designed.notes)
    assert coulomb_noted == bool(np.any(basis.nominal.coulomb > 0))


def test_paper_gains_are_designed_for_the_scara_and_nowhere_else(paper_basis):
    st = registration("super_twisting").paper(4)
    np.testing.assert_array_equal(st["gamma"], np.full(4, 5.0))
    np.testing.assert_array_equal(
        st["k1"], registration("super_twisting").design(paper_basis).parameters["k1"]
    )
    pd = registration("pd_super_twisting").paper(4)
    np.testing.assert_array_equal(pd["kp"], np.full(4, 300.0))
    np.testing.assert_array_equal(pd["kd"], np.full(4, 60.0))
    assert np.all(pd["k2"] > rate_bounds(paper_basis)[1])
    for key in KEYS:
        with pytest.raises(ConfigurationError, match="nv must be 4"):
            registration(key).paper(6)


def test_the_benchmark_prints_its_rows_and_says_the_gains_are_designed():
    result = run_benchmark(PaperScenario(duration=0.02), ("smc_sat", "pd_smc", *KEYS))
    report = format_report(result)
    assert "note (ST-SMC, PD-ST-SMC): the paper gives no gains" in report
    tv = report[report.index("Chattering") :]
    for label in ("SMC (sat)", "PD-SMC", "ST-SMC", "PD-ST-SMC"):
        assert any(line.startswith(label + " ") for line in tv.splitlines())


def true_mismatch(problem, key, t):
    """The perturbation v must take up at the reference's point at t, N m."""
    r = problem.reference.sample(t)

    def torque(robot):
        friction = JointFriction.from_model(robot, problem.coulomb_model)
        rnea = pin.rnea(robot.model, robot.model.createData(), r.q, r.dq, r.ddq)
        return rnea + friction.torque(r.dq)

    model = torque(problem.nominal) if key == "super_twisting" else 0.0
    return torque(problem.true) - model


@pytest.mark.parametrize("robot", ["scara", "ur5"])
def test_closed_loops_stay_bounded_track_and_estimate_the_mismatch(request, robot):
    if robot == "scara":
        problem = PaperScenario(duration=2.0).problem()
    else:
        nominal = request.getfixturevalue("ur5")
        true = scale_links(nominal, mass=np.full(6, 1.1), viscous=np.full(6, 1.1))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            problem = TrackingProblem.for_robot(
                nominal, true, duration=1.0, control_period=PERIOD, controllers=KEYS
            )
    basis = problem.design.basis
    for key, log in zip(KEYS, problem.run_many(list(KEYS)), strict=True):
        p = problem.design.parameters(key)
        assert np.all(np.isfinite(log.tau))
        # outside |S| = ((|delta| + |v|) / k1)^2 the root term alone beats
        # the whole perturbation (|delta| <= the design's bound: the true arm
        # is in the declared set), so |S| settles inside it and the surface
        # e' = -gamma e + S keeps |e| <= that band / gamma
        bound = basis.mismatch if key == "super_twisting" else basis.required_torque
        band = ((bound + np.abs(log.controller_state).max(axis=0)) / p["k1"]) ** 2
        late = log.t >= 0.5 * log.t[-1]
        assert np.all(np.abs(log.e[late]).max(axis=0) <= band / p["gamma"])
        if key == "super_twisting":
            # v is the estimate of the mismatch: within twice the root term's
            # sampled swing (the rest of tau - u_eq - v: the root term itself
            # and the inertial M dS/dt of its chattering)
            swing = basis.control_period * p["k1"] ** 2 / basis.inertia_effective
            delta = true_mismatch(problem, key, float(log.t[-1]))
            assert np.all(np.abs(log.controller_state[-1] - delta) <= 2 * swing)


@pytest.mark.skipif(not native_available(), reason="the compiled engine was not built")
@pytest.mark.parametrize("compensation", ["nominal", "none"])
def test_the_twin_runs_compiled_and_is_the_numpy_batch_to_the_bit(compensation):
    # sgn switching and sqrt, both correctly rounded in C++ and numpy: bit
    # equality, not a tolerance; the twin's counter proves the compiled
    # loop computed every run-instant
    problem = PaperScenario(duration=0.05).problem()
    nominal = problem.nominal_model()

    def laws():
        st = registration("super_twisting").paper(4)
        pd = registration("pd_super_twisting").paper(4)
        return [
            SuperTwistingSMC(nominal, **st, friction_compensation=compensation),
            SuperTwistingSMC(nominal, **{**st, "k1": 2.0 * st["k1"]}),
            PDSuperTwisting(4, **pd),
            PDSuperTwisting(4, **{**pd, "k2": 0.5 * pd["k2"]}),
        ]

    outcomes = {}
    for engine in ("python", "native"):
        before = law_rows().get("super_twisting", 0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            outcomes[engine] = simulate_many(
                problem.plant(),
                laws(),
                problem.reference,
                problem.duration,
                options=problem.options.replace(engine=engine),
            )
        ran = law_rows().get("super_twisting", 0) - before
        instants = instants_of(problem.duration, problem.control_period) + 1
        assert ran == (4 * instants if engine == "native" else 0)
    for python, native in zip(outcomes["python"], outcomes["native"], strict=True):
        for field in ("q", "dq", "tau", "controller_state"):
            np.testing.assert_array_equal(
                getattr(python, field), getattr(native, field)
            )
    assert np.any(outcomes["native"][0].controller_state[-1] != 0.0)
