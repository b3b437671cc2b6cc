"""Stiction, Stribeck velocity, motors and armature as data: CLI to design.

Issue 29's model data flows from the command line and the declared
uncertainty to the true arm, the campaign draws and their table, the model
digest, the worst-case search's box and the design's bounds and warnings.
The physics that reads the data on the true arm is the engines' (not here).
"""

import argparse
import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

from robust_ctrl.campaign.draw import draw_conditions, draw_parameters, problem_for
from robust_ctrl.campaign.fingerprint import model_fingerprint
from robust_ctrl.campaign.table import TABLE_FORMAT, campaign_columns
from robust_ctrl.cli.arguments import model_data_argument
from robust_ctrl.cli.main import build_parser, main
from robust_ctrl.cli.robot import (
    load_robot,
    robot_problem,
    uncertainty_from,
    with_declared_data,
)
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.track import declared_member
from robust_ctrl.controllers.base import TrackingState
from robust_ctrl.controllers.registry import registration
from robust_ctrl.design.basis import DesignBasis
from robust_ctrl.errors import ConfigurationError, DesignWarning
from robust_ctrl.model.friction import JointFriction
from robust_ctrl.model.model_data import MODEL_DATA, with_model_data
from robust_ctrl.model.motor import JointMotor
from robust_ctrl.model.nominal import NominalModel
from robust_ctrl.model.uncertainty import (
    UncertaintyDistribution,
    add_payload,
    scale_links,
    with_friction,
)
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.reference.base import ReferencePoint
from robust_ctrl.reference.poses import default_reference
from robust_ctrl.robustness.box import UncertaintyBox

# the SCARA's URDF: v = 5 N m s/rad and h = 10 N m on every joint, no armature
COULOMB = 10.0
SCRIPT = [sys.executable, "-m", "robust_ctrl.cli"]


def arguments(*argv):
    """The namespace ``robust-ctrl track --robot scara ...`` parses to."""
    parser, _ = build_parser()
    return parser.parse_args(["track", "--robot", "scara", *argv])


# the command line ------------------------------------------------------------


def test_a_value_or_a_range_per_joint_is_read_as_bounds():
    assert model_data_argument("2") == (2.0, 2.0)
    assert model_data_argument("1e-3,2e-3") == (1e-3, 2e-3)
    assert model_data_argument("[1 2 3 4]") == ((1, 2, 3, 4), (1, 2, 3, 4))
    assert model_data_argument("[1 2],[3 4]") == ((1.0, 2.0), (3.0, 4.0))
    for bad in ("-1", "2,1", "x", "1,2,3", "nan", "[1 -2]"):
        with pytest.raises(argparse.ArgumentTypeError):
            model_data_argument(bad)


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["--stiction", "9"], "--stiction"),  # below the Coulomb level's 11.5
        (["--stiction", "[12 12 12]"], "--stiction"),  # 3 values for 4 joints
        (["--motor-lag", "-0.002"], "--motor-lag"),
        (["--motor-delay", "1,0"], "--motor-delay"),
        (["--torque-resolution", "x"], "--torque-resolution"),
        (["--stribeck-velocity", "-inf"], "--stribeck-velocity"),
    ],
)
def test_a_bad_value_is_one_line_naming_the_option_exit_2(capsys, argv, option):
    code = main(["track", "--robot", "scara", "--duration", "0.05", *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    (line,) = err
    assert option in line


def test_a_real_process_refuses_stiction_below_coulomb_in_one_line():
    result = subprocess.run(
        [*SCRIPT, "design", "--robot", "scara", "--stiction", "11"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    (line,) = result.stderr.strip().splitlines()
    # the heavy end of +-15 % Coulomb friction on h = 10 N m is 11.5 N m
    assert line.startswith("robust-ctrl: error: --stiction:")
    assert "11 < 11.5" in line and "joint1" in line


def test_the_options_set_the_true_arm_and_leave_the_nominal_the_models():
    args = arguments(
        "--stiction",
        "12,[13 14 15 16]",
        "--stribeck-velocity",
        "0.05",
        "--motor-lag",
        "0.001,0.002",
        "--motor-delay",
        "2e-4",
        "--torque-resolution",
        "0.01,0.02",
    )
    robot = load_robot(args)
    declared = uncertainty_from(args, robot)
    for which, end in (("heavy", 1), ("light", 0)):
        true = with_declared_data(
            declared_member(robot, declared, which), robot, declared, which
        )
        problem = robot_problem(args, robot, declared, ["pd"], true)
        arm = problem.true
        static = [13.0, 14.0, 15.0, 16.0] if end else [12.0] * 4
        np.testing.assert_array_equal(arm.static_friction, static)
        np.testing.assert_array_equal(arm.stribeck_velocity, np.full(4, 0.05))
        np.testing.assert_array_equal(
            arm.motor.time_constant, np.full(4, [0.001, 0.002][end])
        )
        np.testing.assert_array_equal(arm.motor.delay, np.full(4, 2e-4))
        np.testing.assert_array_equal(
            arm.motor.resolution, np.full(4, [0.01, 0.02][end])
        )
        # the friction's end goes with it: Fs stays above h
        assert np.all(arm.static_friction >= arm.coulomb)
        nominal = problem.nominal
        assert nominal.static_friction is None and nominal.motor is None
    nominal_arm = with_declared_data(robot, robot, declared, "nominal")
    assert nominal_arm is robot


# the model and its copies ----------------------------------------------------


def test_copies_keep_stiction_and_motor_and_fs_follows_the_coulomb_level(scara):
    motor = JointMotor(4, 0.002, 1e-4, 0.01)
    robot = scara.with_stiction(12.0, 0.1).with_motor(motor)
    for copy in (
        scale_links(robot, mass=[1.2, 1.1, 1.0, 0.9]),
        with_friction(robot, viscous=np.full(4, 2.0)),
        add_payload(robot, "tool0", 1.0),
    ):
        np.testing.assert_array_equal(copy.static_friction, np.full(4, 12.0))
        np.testing.assert_array_equal(copy.stribeck_velocity, np.full(4, 0.1))
        np.testing.assert_array_equal(copy.motor.time_constant, np.full(4, 0.002))
        np.testing.assert_array_equal(copy.motor.resolution, np.full(4, 0.01))
    # a factor on h scales Fs alike: 1.1 x 12 N m
    scaled = scale_links(robot, coulomb=[1.1, 1.0, 1.0, 0.5])
    np.testing.assert_allclose(
        scaled.static_friction, [13.2, 12.0, 12.0, 6.0], rtol=1e-15
    )
    # an absolute h keeps the band above it: 11 + (12 - 10) N m
    moved = with_friction(robot, coulomb=np.array([11.0, 10.0, 0.0, 20.0]))
    np.testing.assert_allclose(
        moved.static_friction, [13.2, 12.0, 0.0, 24.0], rtol=1e-15
    )
    # where the model has no Coulomb friction the band is kept in N m
    bare = with_friction(scara, coulomb=np.zeros(4)).with_stiction(1.5)
    np.testing.assert_array_equal(
        with_friction(bare, coulomb=np.full(4, 2.0)).static_friction, np.full(4, 3.5)
    )
    # no stiction declared: none appears
    assert scale_links(scara, coulomb=[1.1] * 4).static_friction is None


def test_with_model_data_writes_each_quantity_and_keeps_the_rest(scara):
    robot = scara.with_motor(JointMotor(4, 0.003))
    changed = with_model_data(
        robot, {"motor_delay": np.full(4, 1e-4), "armature": np.full(4, 0.02)}
    )
    np.testing.assert_array_equal(changed.motor.time_constant, np.full(4, 0.003))
    np.testing.assert_array_equal(changed.motor.delay, np.full(4, 1e-4))
    np.testing.assert_array_equal(changed.armature, np.full(4, 0.02))
    assert robot.armature.max() == 0.0 and robot.motor.delay.max() == 0.0
    with pytest.raises(ConfigurationError, match="static"):
        with_model_data(scara, {"stiction": np.full(4, 9.0)})
    with pytest.raises(ConfigurationError, match="motor_torque"):
        with_model_data(scara, {"motor_torque": np.ones(4)})


def test_models_that_differ_in_stiction_or_motor_never_share_a_digest(scara):
    variants = [
        scara,
        scara.with_stiction(12.0),
        scara.with_stiction(12.0, 0.1),
        scara.with_motor(JointMotor(4, time_constant=0.002)),
        scara.with_motor(JointMotor(4, delay=0.002)),
        scara.with_motor(JointMotor(4, resolution=0.002)),
        scara.with_armature(0.002),
    ]
    digests = [model_fingerprint(robot) for robot in variants]
    assert len(set(digests)) == len(variants)
    # what simulates alike digests alike: Fs = h and the ideal motor are none
    assert model_fingerprint(scara.with_stiction(COULOMB)) == digests[0]
    assert model_fingerprint(scara.with_motor(JointMotor.ideal(4))) == digests[0]


# the declared uncertainty and its draws --------------------------------------


def test_nothing_declared_draws_the_old_stream_to_the_bit(scara):
    # the draw order before the model data existed: mass (links), viscous,
    # Coulomb (nv each), payload, initial error (nv), the sensor seed
    draws = draw_conditions(UncertaintyDistribution(), scara, 3, seed=7)
    rng = np.random.default_rng(7)
    for draw in draws:
        np.testing.assert_array_equal(draw.mass, 1.0 + rng.uniform(-0.15, 0.15, 4))
        np.testing.assert_array_equal(draw.viscous, 1.0 + rng.uniform(-0.15, 0.15, 4))
        np.testing.assert_array_equal(draw.coulomb, 1.0 + rng.uniform(-0.15, 0.15, 4))
        assert draw.payload == float(rng.uniform(0.0, 0.0))
        np.testing.assert_array_equal(draw.initial_error, rng.uniform(-0.0, 0.0, 4))
        assert draw.sensor_seed == int(rng.integers(2**31))
        assert draw.model_data() == {}


def test_declared_data_are_drawn_within_bounds_reproducibly(scara):
    robot = scara.with_motor(JointMotor(4, 0.002)).with_armature(0.01)
    declared = UncertaintyDistribution(
        stiction=(9.0, 13.0),
        stribeck_velocity=(0.01, 0.1),
        motor_lag=0.2,
        motor_delay=(0.0, 5e-4),
        torque_resolution=(0.0, 0.05),
        armature=0.5,
    )
    draws = draw_conditions(declared, robot, 300, seed=3)
    again = draw_conditions(declared, robot, 300, seed=3)
    for a, b in zip(draws, again, strict=True):
        for name in MODEL_DATA:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    expected = {
        "stribeck_velocity": (0.01, 0.1),
        "motor_lag": (0.0016, 0.0024),  # 0.002 (1 +- 0.2)
        "motor_delay": (0.0, 5e-4),
        "torque_resolution": (0.0, 0.05),
        "armature": (0.005, 0.015),  # 0.01 (1 +- 0.5)
    }
    for name, (lo, hi) in expected.items():
        values = np.array([getattr(d, name) for d in draws])
        assert values.shape == (300, 4)
        assert np.all(values >= lo * (1 - 1e-15)) and np.all(values <= hi * (1 + 1e-15))
        # uniform: 300 draws come within 5 % of both ends
        assert np.all(values.min(axis=0) - lo <= 0.05 * (hi - lo))
        assert np.all(hi - values.max(axis=0) <= 0.05 * (hi - lo))
    static = np.array([d.stiction for d in draws])
    levels = COULOMB * np.array([d.coulomb for d in draws])
    assert np.all(static >= levels) and np.all(static <= 13.0)
    # U(9, 13) falls below h in [8.5, 11.5] in some draws: raised to it
    raised = static == levels
    assert 0 < raised.sum() < raised.size
    # the other quantities of a draw are what they were
    plain = draw_conditions(UncertaintyDistribution(), robot, 1, seed=3)[0]
    np.testing.assert_array_equal(draws[0].mass, plain.mass)
    np.testing.assert_array_equal(draws[0].coulomb, plain.coulomb)
    assert draws[0].sensor_seed == plain.sensor_seed


def test_a_draw_reaches_the_true_plant_and_not_the_nominal():
    base = PaperScenario(duration=0.05).problem()
    declared = UncertaintyDistribution(
        stiction=(11.5, 13.0), motor_lag=(1e-3, 2e-3), armature=(0.0, 0.02)
    )
    draw = draw_conditions(declared, base.nominal, 1, seed=5)[0]
    study = problem_for(base, declared, draw)
    np.testing.assert_array_equal(study.true.static_friction, draw.stiction)
    np.testing.assert_array_equal(study.true.motor.time_constant, draw.motor_lag)
    np.testing.assert_array_equal(study.true.motor.delay, np.zeros(4))
    np.testing.assert_array_equal(study.true.armature, draw.armature)
    np.testing.assert_allclose(study.true.coulomb, COULOMB * draw.coulomb)
    assert study.nominal.static_friction is None and study.nominal.motor is None
    # undeclared stiction of the nominal follows the drawn Coulomb factor
    nominal = base.nominal.with_stiction(12.0)
    plain = UncertaintyDistribution()
    draw = draw_conditions(plain, nominal, 1, seed=5)[0]
    study = problem_for(
        TrackingProblem.for_robot(
            nominal, duration=0.05, control_period=1e-3, controllers=["pd"]
        ),
        plain,
        draw,
    )
    np.testing.assert_allclose(study.true.static_friction, 12.0 * draw.coulomb)


def test_bad_declarations_name_the_field():
    with pytest.raises(ConfigurationError, match="motor_lag"):
        UncertaintyDistribution(motor_lag=1.5)
    with pytest.raises(ConfigurationError, match="armature lo"):
        UncertaintyDistribution(armature=(-1.0, 2.0))
    with pytest.raises(ConfigurationError, match="stiction lo must be at least"):
        UncertaintyDistribution(stiction=(5.0, 20.0)).data_bounds(
            PaperScenario().problem().nominal
        )


def test_tables_hold_a_column_per_joint_of_each_datum_in_format_5():
    assert TABLE_FORMAT == 5
    columns = campaign_columns(4, 4)
    start = columns.index("payload_frame") + 1
    expected = [f"{name}_{j}" for name in MODEL_DATA for j in range(1, 5)]
    assert columns[start : start + 24] == expected
    assert columns[start + 24] == "iae_1"
    robot = PaperScenario().problem().nominal
    declared = UncertaintyDistribution(motor_delay=(1e-4, 2e-4))
    draw = draw_conditions(declared, robot, 1, seed=0)[0]
    row = draw_parameters(draw, declared)
    assert [row[f"motor_delay_{j + 1}"] for j in range(4)] == list(draw.motor_delay)
    assert all(row[f"stiction_{j}"] is None for j in range(1, 5))
    assert set(expected) <= set(row)


# the worst-case search's box -------------------------------------------------


def test_the_box_searches_the_declared_data_scaled_about_the_model(scara):
    robot = scara.with_motor(JointMotor(4, 0.002))
    declared = UncertaintyDistribution(
        mass=0.0,
        friction=0.0,
        stiction=([10.0, 11.0, 12.0, 12.0], [10.0, 13.0, 14.0, 12.0]),
        motor_lag=0.25,
    )
    box = UncertaintyBox.of(declared, robot)
    # zero-width ranges (joints 1 and 4 of the stiction) are not searched
    assert box.names == (
        "stiction_2",
        "stiction_3",
        "motor_lag_1",
        "motor_lag_2",
        "motor_lag_3",
        "motor_lag_4",
    )
    np.testing.assert_allclose(box.lower, [11, 12, 0.0015, 0.0015, 0.0015, 0.0015])
    np.testing.assert_allclose(box.upper, [13, 14, 0.0025, 0.0025, 0.0025, 0.0025])
    top = box.draw(np.ones(box.dimension), 0)
    np.testing.assert_array_equal(top.stiction, [10.0, 13.0, 14.0, 12.0])
    np.testing.assert_allclose(top.motor_lag, np.full(4, 0.0025))
    # alpha scales each bound about the model's value: Fs_o = h = 10 N m
    half = UncertaintyBox.of(declared, robot, alpha=0.5)
    np.testing.assert_allclose(
        half.lower, [10.5, 11.0, 0.00175, 0.00175, 0.00175, 0.00175]
    )
    np.testing.assert_allclose(
        half.upper, [11.5, 12.0, 0.00225, 0.00225, 0.00225, 0.00225]
    )
    assert box.largest_alpha == pytest.approx(0.999 / 0.25)
    # its member reaches the true plant
    base = TrackingProblem.for_robot(
        robot, duration=0.05, control_period=1e-3, controllers=["pd"]
    )
    study = problem_for(base, box.distribution(), top)
    np.testing.assert_array_equal(study.true.static_friction, top.stiction)
    assert "stiction" in box.describe() and "motor_lag" in box.describe()


def test_a_box_member_keeps_stiction_above_its_coulomb_level(scara):
    declared = UncertaintyDistribution(mass=0.0, stiction=(9.0, 12.0))
    box = UncertaintyBox.of(declared, scara)
    for unit in (np.zeros(box.dimension), np.ones(box.dimension)):
        draw = box.draw(unit, 0)
        assert np.all(draw.stiction >= COULOMB * draw.coulomb)


# the design --------------------------------------------------------------------


def test_stiction_resolution_and_armature_enter_the_design_bounds(scara):
    reference = default_reference(scara)

    def basis(**data):
        declared = UncertaintyDistribution(mass=0.0, friction=0.0, **data)
        return DesignBasis.build(scara, reference, declared, 1e-3, duration=2.0)

    plain = basis()
    assert np.all(plain.mismatch == 0.0)
    # a law compensates h_o = 10: stiction up to 12 N m is 2 N m it misses,
    # a resolution of 0.1 N m rounds off up to 0.05 N m
    stiction = basis(stiction=(12.0, 12.0), torque_resolution=(0.1, 0.1))
    np.testing.assert_allclose(stiction.mismatch, np.full(4, 2.05), rtol=1e-12)
    np.testing.assert_allclose(
        stiction.required_torque - plain.required_torque, np.full(4, 2.0), rtol=1e-12
    )
    # armature a in [0, 0.2] misses (a - 0) ddq_d, and M_ii grows by a
    armature = basis(armature=(0.0, 0.2))
    ddq = basis().states[2]
    np.testing.assert_allclose(
        armature.mismatch, 0.2 * np.abs(ddq).max(axis=0), rtol=1e-12
    )
    np.testing.assert_allclose(armature.inertia - plain.inertia, 0.2, rtol=1e-12)
    np.testing.assert_array_equal(armature.inertia_low, plain.inertia_low)
    np.testing.assert_array_equal(plain.motor_lag, np.zeros(4))
    lagged = basis(motor_lag=(1e-3, 4e-3), motor_delay=(0.0, 2e-4))
    np.testing.assert_array_equal(lagged.motor_lag, np.full(4, 4e-3))
    np.testing.assert_array_equal(lagged.motor_delay, np.full(4, 2e-4))


def design_warnings(robot, declared, controllers):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        TrackingProblem.for_robot(
            robot,
            duration=0.2,
            control_period=1e-3,
            uncertainty=declared,
            controllers=controllers,
        )
    return [str(w.message) for w in caught if issubclass(w.category, DesignWarning)]


def test_the_design_warns_when_the_motor_cannot_follow_the_relay(scara):
    lag = 0.01
    found = design_warnings(
        scara, UncertaintyDistribution(motor_lag=(lag, lag)), ["smc_sgn"]
    )
    relay = [m for m in found if "relay" in m]
    assert len(relay) == 1
    # the relay switches at most every period, 1 / (2 T) Hz; the motor
    # follows 1 / (2 pi tau_m) Hz
    assert f"{1 / (2 * 1e-3):.4g} Hz" in relay[0]
    assert f"{1 / (2 * math.pi * lag):.4g} Hz" in relay[0]
    assert not design_warnings(scara, UncertaintyDistribution(), ["smc_sgn"])


def test_the_design_warns_when_the_delay_eats_the_phase_margin(scara):
    delay = 0.008
    found = design_warnings(
        scara, UncertaintyDistribution(motor_delay=(0.0, delay)), ["computed_torque"]
    )
    (message,) = [m for m in found if "phase margin" in m]
    # the PD double pole at w = 50 rad/s: L(s) = (2 w s + w^2) / s^2 crosses
    # |L| = 1 where w_c^4 - 4 w^2 w_c^2 - w^4 = 0
    w = 50.0
    roots = np.roots([1.0, 0.0, -4.0 * w**2, 0.0, -(w**4)])
    crossover = max(r.real for r in roots if abs(r.imag) < 1e-9 and r.real > 0)
    loop = (2 * w * 1j * crossover + w**2) / (1j * crossover) ** 2
    margin = 180.0 + math.degrees(np.angle(loop))
    lost = math.degrees(crossover * delay)
    assert lost > margin / 2
    assert f"{margin:.3g} deg phase margin" in message
    assert f"{lost:.3g} deg (delay {lost:.3g}, lag 0)" in message
    assert f"{crossover:.4g} rad/s" in message
    # half that delay stays within half the margin: no warning
    quiet = design_warnings(
        scara,
        UncertaintyDistribution(motor_delay=(0.0, delay / 2)),
        ["computed_torque"],
    )
    assert not [m for m in quiet if "phase margin" in m]


def test_the_design_warns_when_the_bandwidth_is_beyond_the_motor(scara):
    lag = 0.025
    found = design_warnings(
        scara, UncertaintyDistribution(motor_lag=(lag, lag)), ["computed_torque"]
    )
    (message,) = [m for m in found if "closed-loop bandwidth" in m]
    # computed torque's double pole at 50 rad/s, 50 / (2 pi) Hz, on each joint
    assert f"{50 / (2 * math.pi):.4g} Hz > {1 / (2 * math.pi * lag):.4g} Hz" in message
    assert all(name in message for name in scara.dof_names)


def test_a_held_mode_past_the_motor_is_warned_of_and_one_at_it_is_not(scara):
    # the design holds every law's fastest held mode at T lambda <= 1, so a
    # lag tau_m = T (bandwidth 1 / (2 pi T)) follows it and 2 T does not
    period = 1e-3
    for lag, warned in ((period, False), (2 * period, True)):
        found = design_warnings(
            scara, UncertaintyDistribution(motor_lag=(lag, lag)), ["smc_sat"]
        )
        held = [m for m in found if "fastest held mode" in m]
        assert bool(held) is warned
        if warned:
            (message,) = held
            assert f"= {1 / (2 * math.pi * lag):.4g} Hz" in message
            assert "(layer term)" in message and "widen the boundary layer" in message


def test_the_design_report_states_the_declared_data(scara):
    declared = UncertaintyDistribution(stiction=(12.0, 13.0), motor_lag=0.0)
    problem = TrackingProblem.for_robot(
        scara,
        duration=0.2,
        control_period=1e-3,
        uncertainty=declared,
        controllers=["pd"],
    )
    assert "stiction in [12, 13] N m" in str(problem.design)
    assert "motor_lag in [0, 0] s" in str(problem.design)
    data = problem.design.to_json()["uncertainty"]
    assert data["stiction"] == [[12.0] * 4, [13.0] * 4]
    assert "armature" not in data


# the nominal model the laws know -------------------------------------------


def test_a_nominal_declaring_stiction_commands_the_sliding_compensation(scara):
    sticky = scara.with_stiction(14.0, 0.05)
    nominal = NominalModel(sticky, JointFriction.from_model(sticky, "smooth"))
    # the laws add v dq + h sgn(dq) (or tanh): Fs = h, no Stribeck curve
    np.testing.assert_array_equal(nominal.friction.static, nominal.friction.coulomb)
    np.testing.assert_array_equal(nominal.friction.stribeck_velocity, np.zeros(4))
    assert nominal.friction.coulomb_model == "smooth"
    assert nominal.robot.static_friction is not None
    plain = NominalModel(scara, JointFriction.from_model(scara, "smooth"))
    rng = np.random.default_rng(0)
    q, dq, e, de = (rng.uniform(-1, 1, 4) for _ in range(4))
    x = TrackingState(0.0, q, dq, ReferencePoint(q, dq, rng.uniform(-1, 1, 4)), e, de)
    for name, gains in (
        ("computed_torque", {"kp": 100.0, "kd": 20.0}),
        ("smc_sat", {"gamma": 10.0, "k": 5.0, "phi": 0.1}),
    ):
        entry = registration(name)
        torque = entry.build(nominal, gains).compute(x)
        np.testing.assert_array_equal(torque, entry.build(plain, gains).compute(x))
