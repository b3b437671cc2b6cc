import numpy as np
import pytest

from robust_ctrl.analysis.zoh import largest_stable_period
from robust_ctrl.closed_loop.simulation import simulate, simulate_many
from robust_ctrl.controllers.adaptive_pd_smc import PAPER_RHO0, AdaptivePDSMC
from robust_ctrl.controllers.computed_torque import ComputedTorqueController
from robust_ctrl.controllers.pd import PDController
from robust_ctrl.controllers.pd_smc import PDSlidingModeController
from robust_ctrl.controllers.smc import SlidingModeController
from robust_ctrl.engine.metrics import integral_absolute_error
from robust_ctrl.engine.options import RunOptions
from robust_ctrl.engine.sensor import Sensor
from robust_ctrl.errors import (
    ConfigurationError,
    ControllerFailed,
    ControlPeriodWarning,
    SimulationDiverged,
)
from robust_ctrl.model.friction import JointFriction
from robust_ctrl.model.nominal import NominalModel
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.uncertainty import paper_uncertainty
from robust_ctrl.paper import paper_reference
from robust_ctrl.reference.joint_space import Sinusoid
from robust_ctrl.robots.closed_form import ClosedFormScara
from robust_ctrl.robots.scara import TABLE_2

E0 = np.array([0.05, -0.04, 0.03, 0.02])


@pytest.fixture(scope="module")
def scenario_problem():
    from robust_ctrl.paper.scenario import PaperScenario

    return PaperScenario().problem()


def perturbed_plants(scara):
    true = paper_uncertainty(scara)
    f = (1.15, 1.15, 1.15, 1.0)
    oracle = ClosedFormScara(TABLE_2.scaled(mass=f, viscous=f, coulomb=f))
    return Plant.from_model(true), Plant(oracle, JointFriction.from_model(true))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["pd", "computed_torque", "adaptive_additive"])
def test_pinocchio_and_closed_form_plants_give_same_iae(scara, name):
    pinocchio_plant, oracle_plant = perturbed_plants(scara)
    make = {
        "pd": lambda: PDController(4),
        "computed_torque": lambda: ComputedTorqueController(NominalModel(scara)),
        "adaptive_additive": lambda: AdaptivePDSMC(4, rho0=PAPER_RHO0),
    }[name]
    iae = [
        integral_absolute_error(log.t, log.e)
        for log in (
            simulate(plant, make(), paper_reference(), 2.0)
            for plant in (pinocchio_plant, oracle_plant)
        )
    ]
    np.testing.assert_allclose(iae[0], iae[1], rtol=0, atol=1e-9)


@pytest.mark.slow
def test_switching_laws_agree_across_plants_to_stated_tolerance(scara):
    # sgn amplifies round-off (1e-16) into different switching instants; the
    # IAE still agrees to 1 % on a 1 s run.
    pinocchio_plant, oracle_plant = perturbed_plants(scara)
    for make in (
        lambda: SlidingModeController(NominalModel(scara)),
        lambda: PDSlidingModeController(4),
    ):
        iae = [
            integral_absolute_error(log.t, log.e)
            for log in (
                simulate(plant, make(), paper_reference(), 1.0)
                for plant in (pinocchio_plant, oracle_plant)
            )
        ]
        np.testing.assert_allclose(iae[0], iae[1], rtol=1e-2)


def exact_knowledge(scara):
    return Plant.from_model(scara), NominalModel(scara)


def zoh_errors(plant, make, q0, dq0, expected, periods=(1e-4, 5e-5)):
    """Max |e - expected| per joint at each control period."""
    out = []
    for period in periods:
        log = simulate(
            plant, make(), paper_reference(), 1.0, q0=q0, dq0=dq0, control_period=period
        )
        out.append(np.abs(log.e - expected(log.t)).max(axis=0))
    return out


def test_computed_torque_with_exact_model_follows_analytic_error(scara):
    # e'' + kd e' + kp e = 0 with kp = 25, kd = 10, de(0) = 0:
    # e(t) = e0 (1 + 5 t) exp(-5 t). The only departure is zero-order hold,
    # first order in the control period: halving it halves the error.
    plant, nominal = exact_knowledge(scara)
    start = paper_reference().sample(0.0)
    coarse, fine = zoh_errors(
        plant,
        lambda: ComputedTorqueController(nominal),
        start.q - E0,
        start.dq,
        lambda t: E0[None, :] * ((1 + 5 * t) * np.exp(-5 * t))[:, None],
    )
    assert np.all(coarse < 1e-4)
    np.testing.assert_allclose(coarse / fine, 2.0, rtol=0.02)


def test_smc_with_exact_model_slides_at_rate_gamma(scara):
    # Start on the surface S = 0 (de0 = -gamma e0): eq. (23) keeps dS/dt = 0, so
    # e(t) = e0 exp(-gamma t) (eq. 13), up to zero-order hold.
    plant, nominal = exact_knowledge(scara)
    start = paper_reference().sample(0.0)
    coarse, fine = zoh_errors(
        plant,
        lambda: SlidingModeController(nominal, gamma=5.0, k=0.1, switching="sat"),
        start.q - E0,
        start.dq + 5.0 * E0,
        lambda t: E0[None, :] * np.exp(-5.0 * t)[:, None],
    )
    assert np.all(coarse < 1e-5)
    np.testing.assert_allclose(coarse / fine, 2.0, rtol=0.02)


def test_pd_at_1ms_warns_and_diverges_with_time_and_joint(scara):
    plant = Plant.from_model(scara)
    with pytest.warns(ControlPeriodWarning, match="stability limit"):
        with pytest.raises(SimulationDiverged, match="joint4") as caught:
            simulate(
                plant, PDController(4), paper_reference(), 6.0, control_period=1e-3
            )
    assert caught.value.joint == 3
    assert 0.0 < caught.value.time < 6.0
    assert caught.value.log.t.shape[0] == caught.value.log.q.shape[0] >= 1
    assert np.all(np.isfinite(caught.value.log.q))


def test_stability_estimate_matches_joint_4_by_hand(scara):
    # joint 4 dominates: (kd + v) times the largest eigenvalue of M^-1 kd.
    plant = Plant.from_model(scara)
    ref = paper_reference()
    r = ref.sample(0.0)
    limit = largest_stable_period(plant, PDController(4), ref, np.array([0.0]))
    M_inv = np.linalg.inv(ClosedFormScara().mass_matrix(r.q))
    assert limit == pytest.approx(
        2.0 / (65.0 * np.linalg.eigvalsh(M_inv).max()), rel=1e-9
    )
    assert 5e-4 < limit < 1e-3


def test_rerun_after_reset_is_bit_identical(scara):
    plant = Plant.from_model(paper_uncertainty(scara))
    controller = AdaptivePDSMC(4, rho0=PAPER_RHO0)
    first = simulate(plant, controller, paper_reference(), 0.3)
    second = simulate(plant, controller, paper_reference(), 0.3)
    np.testing.assert_array_equal(first.q, second.q)
    np.testing.assert_array_equal(first.controller_state, second.controller_state)


def test_log_shapes_and_contents(scara):
    plant = Plant.from_model(scara)
    log = simulate(plant, AdaptivePDSMC(4, rho0=PAPER_RHO0), paper_reference(), 0.01)
    assert log.t.shape == (101,)
    for name in (
        "q",
        "dq",
        "q_ref",
        "dq_ref",
        "ddq_ref",
        "e",
        "de",
        "tau",
        "S",
        "controller_state",
    ):
        assert getattr(log, name).shape == (101, 4), name
    np.testing.assert_allclose(log.S, 5.0 * log.e + log.de)
    np.testing.assert_array_equal(log.controller_state[0], PAPER_RHO0)


def test_delay_shifts_the_torque_by_whole_periods(scara):
    plant = Plant.from_model(scara)
    ref = paper_reference()
    start = ref.sample(0.0)
    log = simulate(plant, PDController(4), ref, 0.02, q0=start.q - E0, delay=3)
    pd = 300.0 * log.e + 60.0 * log.de
    np.testing.assert_allclose(log.tau[3:], pd[:-3], atol=1e-12)
    np.testing.assert_allclose(log.tau[:3], np.repeat(pd[:1], 3, axis=0), atol=1e-12)


def test_filtered_velocity_tracks_true_velocity(scara):
    from robust_ctrl.model.dynamics import RigidBodyDynamics

    dynamics = RigidBodyDynamics(scara)
    sensor = Sensor(velocity="filtered_difference", cutoff_hz=50.0).start(
        dynamics, 1e-4
    )
    t = np.arange(2000) * 1e-4
    estimates = []
    for ti in t:
        q = np.full(4, np.sin(ti))
        estimates.append(sensor.measure(q, np.full(4, np.cos(ti)))[1])
    # first-order filter lag at 1 rad/s: about 1 / (2 pi 50) s
    np.testing.assert_allclose(
        np.array(estimates)[-1], np.cos(t[-1] - 1 / (2 * np.pi * 50)), atol=1e-3
    )


def test_sensor_noise_is_seeded_and_quantized(scara):
    plant = Plant.from_model(scara)
    sensor = Sensor(
        position_noise=1e-4, velocity_noise=1e-3, encoder_resolution=1e-4, seed=3
    )
    runs = [
        simulate(plant, PDController(4), paper_reference(), 0.05, sensor=sensor)
        for _ in range(2)
    ]
    np.testing.assert_array_equal(runs[0].tau, runs[1].tau)
    noiseless = simulate(plant, PDController(4), paper_reference(), 0.05)
    assert not np.allclose(runs[0].tau, noiseless.tau)


def test_rk4_on_smooth_friction_converges_at_fourth_order(scara):
    # With the Lipschitz (tanh) friction taken at every stage, halving the
    # physics step cuts the difference about 16x (fourth order).
    plant = Plant.from_model(paper_uncertainty(scara), coulomb_model="smooth")
    q = [
        simulate(
            plant,
            PDController(4),
            paper_reference(),
            0.3,
            physics_step=h,
            coulomb_sign="per_stage",
        ).q
        for h in (1e-4, 5e-5, 2.5e-5)
    ]
    coarse, fine = np.abs(q[0] - q[1]).max(), np.abs(q[1] - q[2]).max()
    assert coarse < 1e-8
    assert coarse / fine > 12.0


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"control_period": 1e-4, "physics_step": 3e-5}, "whole multiple"),
        ({"q0": np.zeros(3)}, r"q0 must have shape \(4,\)"),
        ({"dq0": np.array([0, 0, np.nan, 0])}, "dq0 must be finite"),
        ({"delay": -1}, "delay"),
        ({"control_period": 0.0}, "control_period"),
        ({"integrator": "euler"}, "integrator"),
        ({"coulomb_sign": "sometimes"}, "coulomb_sign"),
    ],
)
def test_bad_simulation_arguments_are_refused(scara, kwargs, message):
    with pytest.raises(ValueError, match=message):
        simulate(
            Plant.from_model(scara), PDController(4), paper_reference(), 0.01, **kwargs
        )


def test_reference_of_wrong_size_or_nan_is_refused(scara):
    plant = Plant.from_model(scara)
    with pytest.raises(ValueError, match="reference has"):
        simulate(plant, PDController(4), Sinusoid(np.zeros(3), np.ones(3)), 0.01)
    with pytest.raises(ValueError, match="amplitude must be finite"):
        Sinusoid(np.zeros(4), [0.1, np.nan, 0.1, 0.1])
    with pytest.raises(ValueError, match="controller has nv"):
        simulate(plant, PDController(3), paper_reference(), 0.01)


def test_batched_runs_equal_single_runs_to_the_bit(scenario_problem):

    problem = scenario_problem
    names = ("smc_sgn", "pd_smc", "adaptive_switching", "computed_torque")
    batch = simulate_many(
        problem.plant(), [problem.controller(n) for n in names], problem.reference, 0.1
    )
    for name, log in zip(names, batch):
        alone = simulate(
            problem.plant(), problem.controller(name), problem.reference, 0.1
        )
        np.testing.assert_array_equal(log.q, alone.q)
        np.testing.assert_array_equal(log.tau, alone.tau)
        np.testing.assert_array_equal(log.S, alone.S)


def test_a_diverging_run_does_not_disturb_the_batch(scenario_problem):

    problem = scenario_problem
    plant = problem.plant()
    stable, unstable = PDController(4), PDController(4, kd=[60, 60, 60, 2000])
    with pytest.warns(ControlPeriodWarning):
        outcomes = simulate_many(
            plant, [stable, unstable, PDController(4)], problem.reference, 0.3
        )
    assert isinstance(outcomes[1], SimulationDiverged) and outcomes[1].joint == 3
    alone = simulate(plant, PDController(4), problem.reference, 0.3)
    for log in (outcomes[0], outcomes[2]):
        np.testing.assert_array_equal(log.q, alone.q)


def test_simulator_step_is_rk4_on_plant_acceleration(scara):
    # The loop's batched physics is an unchecked twin of Plant.acceleration:
    # one control period must equal classic RK4 on it, Coulomb sign held.
    plant = Plant.from_model(paper_uncertainty(scara))
    ref = paper_reference()
    start = ref.sample(0.0)
    q0, dq0 = start.q - E0, start.dq + 0.3
    log = simulate(plant, PDController(4), ref, 1e-4, q0=q0, dq0=dq0)
    tau, h = log.tau[0], 1e-4

    def f(t, q, dq):
        return plant.acceleration(t, q, dq, tau, coulomb_velocity=dq0)

    k1 = f(0, q0, dq0)
    k2 = f(h / 2, q0 + h / 2 * dq0, dq0 + h / 2 * k1)
    v2 = dq0 + h / 2 * k1
    k3 = f(h / 2, q0 + h / 2 * v2, dq0 + h / 2 * k2)
    v3 = dq0 + h / 2 * k2
    k4 = f(h, q0 + h * v3, dq0 + h * k3)
    v4 = dq0 + h * k3
    q1 = q0 + h / 6 * (dq0 + 2 * v2 + 2 * v3 + v4)
    dq1 = dq0 + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(log.q[1], q1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(log.dq[1], dq1, rtol=0, atol=1e-13)


class RaisesAt(PDController):
    """A PD law whose ``compute`` (or ``advance``) raises from ``t_raise`` on."""

    def __init__(self, t_raise, stage="compute"):
        super().__init__(4)
        self.t_raise, self.stage = t_raise, stage

    def compute(self, x):
        if self.stage == "compute" and x.t >= self.t_raise:
            raise ZeroDivisionError("gain schedule hit zero")
        return super().compute(x)

    def advance(self, x, dt):
        if self.stage == "advance" and x.t >= self.t_raise:
            raise KeyError("missing table entry")
        super().advance(x, dt)


@pytest.mark.parametrize("stage", ["compute", "advance"])
def test_a_raising_controller_ends_only_its_run(scara, stage):
    plant = Plant.from_model(scara)
    reference = paper_reference()
    laws = [PDController(4), AdaptivePDSMC(4, rho0=PAPER_RHO0)]
    healthy = simulate_many(plant, laws, reference, 0.05, check_period=False)
    mixed = simulate_many(
        plant,
        [laws[0], RaisesAt(0.02, stage), laws[1]],
        reference,
        0.05,
        check_period=False,
    )
    for alone, beside in zip(healthy, (mixed[0], mixed[2]), strict=True):
        for name in ("q", "dq", "tau", "e", "S", "controller_state"):
            assert np.array_equal(getattr(alone, name), getattr(beside, name)), name
    failed = mixed[1]
    assert isinstance(failed, ControllerFailed)
    cause = ZeroDivisionError if stage == "compute" else KeyError
    assert isinstance(failed.__cause__, cause)
    message = str(failed)
    assert f"RaisesAt.{stage} raised {cause.__name__}" in message
    assert "t = 0.02 s" in message
    assert failed.time == pytest.approx(0.02)
    # the partial log stops before the failing instant, and until then the
    # law was a plain PD: its rows are the healthy PD run's
    rows = failed.log.t.shape[0]
    assert rows == 200 and failed.log.t[-1] < 0.02
    assert np.array_equal(failed.log.q, healthy[0].q[:rows])
    assert np.array_equal(failed.log.tau, healthy[0].tau[:rows])


def test_simulate_raises_the_controller_failure_with_its_cause(scara):
    with pytest.raises(ControllerFailed) as raised:
        simulate(Plant.from_model(scara), RaisesAt(0.0), paper_reference(), 0.01)
    assert isinstance(raised.value.__cause__, ZeroDivisionError)
    assert raised.value.log.t.shape == (0,)


@pytest.mark.parametrize(
    ("duration", "nearest"),
    [(0.01005, "0.01 s or 0.0101 s"), (0.123456, "0.1234 s or 0.1235 s")],
)
def test_a_duration_between_periods_is_refused_with_the_nearest(
    scara, duration, nearest
):
    with pytest.raises(ConfigurationError) as raised:
        simulate(Plant.from_model(scara), PDController(4), paper_reference(), duration)
    assert nearest in str(raised.value)
    assert "not shortened" in str(raised.value)


def test_durations_shorter_than_a_period_or_not_positive_are_refused(scara):
    plant = Plant.from_model(scara)
    with pytest.raises(ConfigurationError, match="shorter than one control period"):
        simulate(plant, PDController(4), paper_reference(), 4e-5)
    for bad in (0.0, -1.0, np.nan):
        with pytest.raises(ConfigurationError, match="duration"):
            simulate(plant, PDController(4), paper_reference(), bad)
    # within the 1e-9 tolerance a duration is taken as the whole count
    log = simulate(plant, PDController(4), paper_reference(), 0.01 * (1 + 1e-12))
    assert log.t.shape == (101,)


def test_options_object_and_keywords_are_the_same_run(scara):
    plant = Plant.from_model(scara)
    options = RunOptions(control_period=2e-4, physics_step=1e-4, delay=2)
    by_object = simulate(
        plant, PDController(4), paper_reference(), 0.02, options=options
    )
    by_keywords = simulate(
        plant,
        PDController(4),
        paper_reference(),
        0.02,
        control_period=2e-4,
        physics_step=1e-4,
        delay=2,
    )
    assert np.array_equal(by_object.q, by_keywords.q)
    overridden = simulate(
        plant, PDController(4), paper_reference(), 0.02, options=options, delay=0
    )
    assert not np.array_equal(overridden.tau, by_object.tau)
    with pytest.raises(ConfigurationError, match="'control_perod'"):
        simulate(plant, PDController(4), paper_reference(), 0.02, control_perod=1)


def test_sensor_options_that_cannot_apply_are_refused(scara):
    with pytest.raises(ConfigurationError, match="velocity_noise"):
        Sensor(velocity="filtered_difference", velocity_noise=1e-3)
    with pytest.raises(ConfigurationError, match="cutoff_hz"):
        Sensor(cutoff_hz=50.0)
    with pytest.raises(ConfigurationError, match="position_noise"):
        Sensor(position_noise=-1e-3)
    # joint 2 of the paper's reference moves 0.1 (1 - cos 0.05) = 1.2e-4 rad
    # in 0.05 s: a 1e-3 rad encoder would read one count all along
    plant = Plant.from_model(scara)
    coarse = Sensor(encoder_resolution=[1e-5, 1e-3, 1e-5, 1e-5])
    with pytest.raises(ConfigurationError, match=r"encoder_resolution.*'joint2'"):
        simulate(plant, PDController(4), paper_reference(), 0.05, sensor=coarse)


def test_an_unbounded_adaptive_layer_is_flagged_before_the_run(scara):
    import warnings

    plant, reference = Plant.from_model(scara), paper_reference()
    unbounded = AdaptivePDSMC(4, adaptation="switching_gain")
    with pytest.warns(ControlPeriodWarning, match="nothing bounds"):
        simulate(plant, unbounded, reference, 0.01)
    # a bound, or the additive reading (no switching term), leaves nothing to flag
    for law in (
        AdaptivePDSMC(4, adaptation="switching_gain", rho_max=1.0),
        AdaptivePDSMC(4),
    ):
        with warnings.catch_warnings():
            warnings.simplefilter("error", ControlPeriodWarning)
            simulate(plant, law, reference, 0.01)


def test_a_torque_of_the_wrong_shape_is_the_controller_failing(scara):
    class Short(PDController):
        def compute(self, x):
            return super().compute(x)[:3]

    plant, reference = Plant.from_model(scara), paper_reference()
    ok, bad = simulate_many(plant, [PDController(4), Short(4)], reference, 0.01)
    assert isinstance(bad, ControllerFailed) and bad.joint == -1
    assert "Short.compute returned a torque of shape (3,)" in str(bad)
    alone = simulate(plant, PDController(4), reference, 0.01)
    np.testing.assert_array_equal(ok.tau, alone.tau)
