"""Bad library input: each is refused up front with a message naming it.

The rule: a configuration error is a ConfigurationError (a ValueError)
naming the parameter and what it expects; a wrong type is a TypeError naming
the parameter.
"""

import warnings

import numpy as np
import pytest

from robust_ctrl import (
    AdaptivePDSMC,
    ComputedTorqueController,
    ConfigurationError,
    OnlineController,
    PDController,
    PDSlidingModeController,
    PIDController,
    Plant,
    RobotModel,
    RunOptions,
    SimulationLog,
    SlidingModeController,
    TrackingProblem,
    simulate,
    simulate_many,
)
from robust_ctrl.engine.sensor import Sensor
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.paper import paper_reference
from robust_ctrl.reference.poses import default_reference
from robust_ctrl.reference.task_space import TaskSpaceReference

#: 100 control periods of the default 1e-4 s.
DURATION = 0.01


@pytest.fixture(scope="module")
def plant(scara):
    return Plant.from_model(scara)


@pytest.fixture(scope="module")
def reference():
    return paper_reference()


def run(plant, reference, controller=None, duration=DURATION, **keywords):
    return simulate(
        plant, controller or PDController(4), reference, duration, **keywords
    )


# --- L1: durations and periods whose count of instants overflows ----------


@pytest.mark.parametrize("duration", [1e308, 1e13])
def test_a_duration_of_too_many_instants_names_duration(plant, reference, duration):
    # 1e308 / 1e-4 is inf in float64; 1e13 / 1e-4 = 1e17 is finite but past
    # 2^53, where k T no longer counts instants exactly
    with pytest.raises(ConfigurationError, match=r"duration .* at most \d+ control"):
        run(plant, reference, duration=duration)


@pytest.mark.parametrize(
    ("period", "step"), [(1e308, 1e-10), (1.0, 1e-12), (1e-4, 1e-308)]
)
def test_too_many_physics_steps_per_period_are_refused(period, step):
    with pytest.raises(
        ConfigurationError, match=r"control_period .* physics_step .* at most"
    ):
        RunOptions(control_period=period, physics_step=step)


def test_a_huge_control_period_is_shorter_than_no_duration(plant, reference):
    with pytest.raises(ConfigurationError, match="shorter than one control period"):
        run(plant, reference, control_period=1e308)


# --- L2 and siblings: arguments of the wrong type --------------------------


def test_options_that_are_not_run_options_are_a_type_error(plant, reference):
    with pytest.raises(TypeError, match=r"options must be a robust_ctrl\.RunOptions"):
        run(plant, reference, options={"delay": 1})


def test_simulate_names_a_plant_reference_or_controller_of_the_wrong_type(
    plant, reference
):
    with pytest.raises(TypeError, match=r"plant must be a robust_ctrl\.Plant"):
        simulate("scara", PDController(4), reference, DURATION)
    with pytest.raises(TypeError, match=r"reference must be a .*Reference"):
        simulate(plant, PDController(4), [0.0] * 4, DURATION)
    with pytest.raises(TypeError, match=r"controllers\[1\] must be a .*Controller"):
        simulate_many(plant, [PDController(4), "pd"], reference, DURATION)
    with pytest.raises(TypeError, match="controllers must be a sequence"):
        simulate_many(plant, PDController(4), reference, DURATION)


# --- L3: one instance given twice ------------------------------------------


def test_the_same_controller_twice_is_refused_with_its_index(plant, reference):
    law = AdaptivePDSMC(4)
    with pytest.raises(
        ConfigurationError,
        match=r"controllers\[2\] is the same instance as controllers\[0\]",
    ):
        simulate_many(plant, [law, PDController(4), law], reference, DURATION)


def test_two_fresh_instances_run_as_one_does_alone(plant, reference):
    # what sharing one instance broke: each run must be its own closed loop
    first, second = simulate_many(
        plant, [AdaptivePDSMC(4), AdaptivePDSMC(4)], reference, DURATION
    )
    alone = run(plant, reference, AdaptivePDSMC(4))
    for log in (first, second):
        np.testing.assert_array_equal(log.controller_state, alone.controller_state)
        np.testing.assert_array_equal(log.q, alone.q)


# --- L4: the adaptive law's initial estimate -------------------------------


def test_a_scalar_rho0_stands_for_it_on_every_joint():
    np.testing.assert_array_equal(AdaptivePDSMC(4, rho0=0.5).rho0, np.full(4, 0.5))
    with pytest.raises(ConfigurationError, match=r"rho0 must have shape \(4,\)"):
        AdaptivePDSMC(4, rho0=[0.1, 0.2])
    with pytest.raises(ConfigurationError, match="rho0 must be numbers"):
        AdaptivePDSMC(4, rho0="zero")


def test_rho0_outside_rho_max_is_refused_not_clipped():
    with pytest.raises(
        ConfigurationError, match=r"rho0 must lie within \+-rho_max.* index 2"
    ):
        AdaptivePDSMC(4, rho0=[0.0, 0.5, -1.5, 0.0], rho_max=1.0)
    inside = AdaptivePDSMC(4, rho0=[0.0, 0.5, -1.0, 0.0], rho_max=1.0)
    np.testing.assert_array_equal(inside.state, [0.0, 0.5, -1.0, 0.0])


def test_a_negative_rho0_is_a_gain_only_in_the_switching_reading():
    with pytest.raises(
        ConfigurationError, match=r"rho0 must be >= 0 .*switching_gain.* index 1"
    ):
        AdaptivePDSMC(4, rho0=[0.1, -0.1, 0.0, 0.0], adaptation="switching_gain")
    # additive: rho_hat estimates a torque, which may be negative
    additive = AdaptivePDSMC(4, rho0=-0.1)
    np.testing.assert_array_equal(additive.state, np.full(4, -0.1))


# --- L5: nv of every controller --------------------------------------------

MODEL_FREE = [PDController, PIDController, PDSlidingModeController, AdaptivePDSMC]


@pytest.mark.parametrize("law", MODEL_FREE)
@pytest.mark.parametrize("nv", [0, -1])
def test_nv_below_one_is_refused(law, nv):
    with pytest.raises(
        ConfigurationError, match=rf"nv must be a whole number >= 1, got {nv}"
    ):
        law(nv)


@pytest.mark.parametrize("law", MODEL_FREE)
@pytest.mark.parametrize("nv", [2.5, 4.0, True, "4"])
def test_nv_that_is_not_a_whole_number_is_a_type_error(law, nv):
    with pytest.raises(TypeError, match=r"nv must be a whole number >= 1, got "):
        law(nv)


@pytest.mark.parametrize("law", MODEL_FREE)
def test_a_numpy_integer_nv_is_a_whole_number(law):
    assert law(np.int64(4)).nv == 4


@pytest.mark.parametrize("law", [ComputedTorqueController, SlidingModeController])
def test_model_based_laws_name_a_nominal_model_of_the_wrong_type(law, scara):
    # the robot itself (the plant's kind of object) is not the nominal model
    with pytest.raises(TypeError, match=r"nominal must be a robust_ctrl\.NominalModel"):
        law(scara)


# --- L6: TrackingProblem.for_robot's argument types ------------------------


@pytest.mark.parametrize(
    ("keywords", "expected"),
    [
        ({"uncertainty": 1.5}, "uncertainty must be a .*UncertaintyDistribution"),
        ({"true": "scara"}, r"true must be a robust_ctrl\.RobotModel"),
        ({"reference": 3}, "reference must be a Reference"),
        ({"options": {"delay": 1}}, r"options must be a robust_ctrl\.RunOptions"),
    ],
)
def test_for_robot_names_an_argument_of_the_wrong_type(scara, keywords, expected):
    with pytest.raises(TypeError, match=expected):
        TrackingProblem.for_robot(scara, control_period=1e-3, **keywords)


def test_for_robot_needs_a_nominal_robot_model():
    with pytest.raises(TypeError, match=r"nominal must be a robust_ctrl\.RobotModel"):
        TrackingProblem.for_robot("scara.urdf", control_period=1e-3)


# --- L7: OnlineController --------------------------------------------------


def test_online_controller_names_its_arguments_of_the_wrong_type(scara, reference):
    with pytest.raises(
        TypeError, match=r"model must be a robust_ctrl\.RobotModel or a pinocchio"
    ):
        OnlineController(PDController(4), reference, "scara.urdf")
    with pytest.raises(TypeError, match=r"law must be a robust_ctrl\.Controller"):
        OnlineController("pd", reference, scara)
    with pytest.raises(TypeError, match=r"reference must be a .*Reference"):
        OnlineController(PDController(4), None, scara)


def test_online_controller_names_a_non_numeric_state(scara, reference):
    online = OnlineController(PDController(4), reference, scara)
    with pytest.raises(ValueError, match="q must be numbers"):
        online(0.0, ["a", "b", "c", "d"], np.zeros(4))
    with pytest.raises(ValueError, match="t must be a finite number"):
        online("now", np.zeros(4), np.zeros(4))


# --- L8: SimulationLog.load of what is not a log ---------------------------


def test_loading_an_npy_array_or_text_says_it_is_not_a_log(tmp_path):
    array = tmp_path / "x.npy"
    np.save(array, np.zeros(3))
    text = tmp_path / "notes.npz"
    text.write_text("not an archive")
    for path in (array, text):
        with pytest.raises(ConfigurationError) as caught:
            SimulationLog.load(path)
        message = str(caught.value)
        assert f"{str(path)!r} is not a log saved by SimulationLog.save" in message
        assert "pickle" not in message


def test_loading_an_archive_of_python_objects_says_it_is_not_a_log(tmp_path):
    path = tmp_path / "objects.npz"
    np.savez(path, t=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ConfigurationError, match=r"not a log saved.*Python objects"):
        SimulationLog.load(path)


def test_loading_a_missing_file_or_a_folder_names_the_path(tmp_path):
    missing = tmp_path / "missing.npz"
    with pytest.raises(ConfigurationError, match=r"no file .*missing\.npz"):
        SimulationLog.load(missing)
    with pytest.raises(ConfigurationError, match=r"is a folder, not a log"):
        SimulationLog.load(tmp_path)


# --- L9: the sensor's seed -------------------------------------------------


def test_a_negative_seed_is_refused():
    with pytest.raises(ConfigurationError, match="seed must be a whole number >= 0"):
        Sensor(seed=-1)


@pytest.mark.parametrize("seed", [1.5, True, "7"])
def test_a_seed_that_is_not_a_whole_number_is_a_type_error(seed):
    with pytest.raises(TypeError, match="seed must be a whole number >= 0 or None"):
        Sensor(seed=seed)


def test_seed_none_and_numpy_integers_are_seeds():
    assert Sensor(seed=None).seed is None
    assert Sensor(seed=np.uint32(7)).seed == 7


def test_non_numeric_sensor_noise_is_refused_by_name():
    with pytest.raises(ConfigurationError, match="position_noise must be a finite"):
        Sensor(position_noise="loud")


# --- L11: record_every with record="metrics" -------------------------------


def test_record_every_is_refused_where_nothing_is_recorded(plant, reference):
    with pytest.raises(ConfigurationError, match=r"record_every .* record='full'"):
        RunOptions(record="metrics", record_every=5)
    with pytest.raises(ConfigurationError, match=r"record_every .* record='full'"):
        run(plant, reference, record="metrics", record_every=5)
    assert RunOptions(record="full", record_every=5).record_every == 5


# --- L12: a URDF path that is a folder -------------------------------------


def test_a_urdf_path_that_is_a_folder_says_so(tmp_path):
    with pytest.raises(IsADirectoryError, match=r"is a folder; pass the \.urdf"):
        RobotModel.from_urdf(tmp_path)


def test_a_binary_urdf_is_not_a_valid_urdf(tmp_path):
    binary = tmp_path / "robot.urdf"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(ValueError, match="not a valid URDF"):
        RobotModel.from_urdf(binary)


# --- L13: non-numeric vectors and gains ------------------------------------


def test_non_numeric_initial_state_names_the_parameter(plant, reference):
    with pytest.raises(ConfigurationError, match=r"q0 must be numbers, shape \(4,\)"):
        run(plant, reference, q0=["a", "b", "c", "d"])
    with pytest.raises(ConfigurationError, match=r"dq0 must be numbers, shape \(4,\)"):
        run(plant, reference, dq0=[object()] * 4)


def test_non_numeric_gains_name_the_parameter():
    with pytest.raises(ConfigurationError, match=r"kp must be numbers, a scalar or"):
        PDController(4, kp="stiff")
    with pytest.raises(ConfigurationError, match="k must be numbers"):
        PDSlidingModeController(4, k=[1, 2, "x", 4])


# --- delay as long as the run ----------------------------------------------


def test_a_delay_as_long_as_the_run_is_refused(plant, reference):
    # 100 periods: with delay 100 the law would only ever see t = 0
    with pytest.raises(ConfigurationError, match=r"delay \(100 control periods"):
        run(plant, reference, delay=100)
    with pytest.raises(ConfigurationError, match=r"delay \(250 control periods"):
        run(plant, reference, delay=250)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = run(plant, reference, delay=99)
    # with delay d the first torque acts on the state at t = 0 for d + 1
    # instants: the PD torque stays that of instant 0 until instant d
    np.testing.assert_array_equal(log.tau[99], log.tau[0])


# --- hostile inputs to the robot API: a ConfigurationError naming the parameter


NAN = float("nan")


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda arm: default_reference(arm, center=[0.0, 0.0]), r"center .*\(4,\)"),
        (lambda arm: default_reference(arm, center=[0, 0, 0, NAN]), "center .*finite"),
        (lambda arm: default_reference(arm, center="nosuch"), "center: .* 'nosuch'"),
        (lambda arm: default_reference(arm, amplitude=0.0), "amplitude .* > 0"),
        (lambda arm: default_reference(arm, amplitude=-0.1), "amplitude .* > 0"),
        (lambda arm: default_reference(arm, frequency=NAN), "frequency .* > 0"),
        (lambda arm: TaskSpaceReference.circle(arm, "tool0", radius=0), "radius"),
        (lambda arm: TaskSpaceReference.circle(arm, "tool0", radius=NAN), "radius"),
        (lambda arm: TaskSpaceReference.circle(arm, "nosuch"), "frame 'nosuch'"),
        (
            lambda arm: TaskSpaceReference.circle(arm, "tool0", normal=(0, 0, 0)),
            "normal must be a non-zero",
        ),
        (
            lambda arm: TaskSpaceReference.circle(arm, "tool0", normal=(0, 0, NAN)),
            "normal must be finite",
        ),
        (
            lambda arm: TaskSpaceReference.circle(arm, "tool0", frequency=NAN),
            "frequency",
        ),
        (lambda arm: UncertaintyDistribution(viscous=(2, 1)), "viscous needs lo <= hi"),
        (lambda arm: UncertaintyDistribution(coulomb=(-1, 1)), "coulomb lo .* >= 0"),
        (lambda arm: UncertaintyDistribution(viscous=(0, NAN)), "viscous hi .* finite"),
        (
            lambda arm: TrackingProblem.for_robot(arm, control_period=0.0),
            "control_period .* > 0",
        ),
        # before: accepted, a problem with no law to run
        (
            lambda arm: TrackingProblem.for_robot(
                arm, controllers=[], control_period=1e-3
            ),
            "controllers must hold at least one",
        ),
        # before: designed (a second or more), then every run refused it
        (
            lambda arm: TrackingProblem.for_robot(
                arm, duration=5e-4, control_period=1e-3
            ),
            r"duration \(0.0005 s\) is shorter than one control period",
        ),
        # before: Pinocchio's parser refused these after urdfdom printed its
        # own lines to stderr
        (lambda arm: RobotModel.from_urdf_string("<<<"), "xml .* not XML"),
        (
            lambda arm: RobotModel.from_urdf_string("<notrobot/>"),
            "root element is <notrobot>, not <robot>",
        ),
    ],
)
def test_hostile_robot_api_input_names_the_parameter(scara, build, match):
    # on the SCARA as a robot: joint3 prismatic, a frame tool0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the design's notices are not refusals
        with pytest.raises(ConfigurationError, match=match):
            build(scara)


def test_a_urdf_file_that_is_no_xml_is_refused_before_urdfdom_prints(tmp_path, capfd):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text("<robot name='x'><link name='a'></robot>")  # unclosed <link>
    with pytest.raises(ConfigurationError, match=r"URDF path .*arm\.urdf.* not XML"):
        RobotModel.from_urdf(urdf)
    assert capfd.readouterr().err == ""


def test_a_model_without_a_moving_joint_has_no_reference_and_no_problem():
    # before: default_reference raised an IndexError on nv = 0
    rigid = RobotModel.from_urdf_string(
        "<robot name='rigid'><link name='base'/><link name='tool'><inertial>"
        "<mass value='1'/><inertia ixx='1' iyy='1' izz='1' ixy='0' ixz='0' "
        "iyz='0'/></inertial></link><joint name='f' type='fixed'>"
        "<parent link='base'/><child link='tool'/></joint></robot>"
    )
    assert rigid.nv == 0
    with pytest.raises(ConfigurationError, match=r"'rigid' has no moving joint"):
        default_reference(rigid)
    with pytest.raises(ConfigurationError, match=r"nominal 'rigid' has no moving"):
        TrackingProblem.for_robot(rigid, control_period=1e-3)


def test_a_frame_that_is_no_name_is_a_type_error(scara):
    # before: "frame 3 does not exist", as if 3 were a name
    with pytest.raises(TypeError, match=r"frame must be a frame name \(str\)"):
        TaskSpaceReference.circle(scara, 3)
