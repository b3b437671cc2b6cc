"""RunOptions: one validated declaration of how a run is simulated."""

import argparse
import math

import numpy as np
import pytest

from robust_ctrl.cli.run_options import add_run_options, run_options_from
from robust_ctrl.engine.options import RunOptions, field_names
from robust_ctrl.engine.sensor import Sensor
from robust_ctrl.errors import ConfigurationError


def test_defaults_resolve_the_physics_step_to_the_control_period():
    options = RunOptions(control_period=2e-4)
    assert options.physics_step is None
    assert options.step == 2e-4
    assert options.substeps == 1
    assert RunOptions(control_period=1e-3, physics_step=1e-4).substeps == 10


@pytest.mark.parametrize(
    ("changes", "named"),
    [
        ({"control_period": 0.0}, "control_period"),
        ({"control_period": -1e-4}, "control_period"),
        ({"control_period": math.nan}, "control_period"),
        ({"control_period": math.inf}, "control_period"),
        ({"control_period": "1e-4"}, "control_period"),
        ({"physics_step": 0.0}, "physics_step"),
        ({"physics_step": math.nan}, "physics_step"),
        ({"control_period": 1e-3, "physics_step": 3e-4}, "whole multiple"),
        ({"control_period": 1e-4, "physics_step": 2e-4}, "whole multiple"),
        ({"integrator": "euler"}, "integrator"),
        ({"coulomb_sign": "sign"}, "coulomb_sign"),
        ({"engine": "gpu"}, "engine"),
        ({"threads": 0}, "threads"),
        ({"threads": 2.0}, "threads"),
        ({"threads": True}, "threads"),
        ({"threads": 10**6}, r"threads must be a whole number in \[1, 1024\]"),
        ({"sensor": "noisy"}, "sensor"),
        ({"delay": -1}, "delay"),
        ({"delay": 1.0}, "delay"),
        ({"delay": True}, "delay"),
        ({"check_period": 1}, "check_period"),
        ({"divergence_speed": 0.0}, "divergence_speed"),
        ({"divergence_speed": -5.0}, "divergence_speed"),
        ({"record": "none"}, "record"),
        ({"record_every": 0}, "record_every"),
        ({"record_every": 2.0}, "record_every"),
    ],
)
def test_each_bad_option_is_refused_by_name(changes, named):
    # a value of the wrong type (delay=1.0, True) is a TypeError, out of range
    # a ConfigurationError; both name the option
    with pytest.raises((ConfigurationError, TypeError), match=named):
        RunOptions(**changes)


def test_names_refused_are_listed_with_the_allowed_ones():
    with pytest.raises(ConfigurationError) as raised:
        RunOptions(integrator="euler")
    assert "'rk4'" in str(raised.value)
    assert "'semi_implicit_euler'" in str(raised.value)


def test_numbers_are_normalized_to_python_types():
    options = RunOptions(control_period=np.float64(1e-3), delay=np.int64(2))
    assert type(options.control_period) is float
    assert type(options.delay) is int
    assert options == RunOptions(control_period=1e-3, delay=2)


def test_replace_validates_and_refuses_unknown_names():
    options = RunOptions()
    assert options.replace(delay=3).delay == 3
    assert options.delay == 0
    with pytest.raises(ConfigurationError, match="delay"):
        options.replace(delay=-2)
    with pytest.raises(ConfigurationError) as raised:
        options.replace(control_perod=1e-3)
    message = str(raised.value)
    assert "'control_perod'" in message
    for name in field_names():
        assert name in message


def test_sensor_is_an_option():
    sensor = Sensor(position_noise=1e-4)
    assert RunOptions(sensor=sensor).sensor is sensor


def parser_with(defaults: RunOptions) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="robust-ctrl")
    add_run_options(parser, defaults)
    return parser


def test_command_line_round_trip():
    defaults = RunOptions(control_period=2e-4, record="metrics")
    parser = parser_with(defaults)
    assert run_options_from(parser.parse_args([]), defaults) == defaults
    namespace = parser.parse_args(
        [
            "--control-period",
            "1e-3",
            "--physics-step",
            "2.5e-4",
            "--integrator",
            "semi_implicit_euler",
            "--coulomb-sign",
            "per_stage",
            "--engine",
            "python",
            "--delay",
            "2",
            "--no-check-period",
            "--divergence-speed",
            "50",
            "--record",
            "full",
            "--record-every",
            "7",
        ]
    )
    assert run_options_from(namespace, defaults) == RunOptions(
        control_period=1e-3,
        physics_step=2.5e-4,
        integrator="semi_implicit_euler",
        coulomb_sign="per_stage",
        engine="python",
        delay=2,
        check_period=False,
        divergence_speed=50.0,
        record="full",
        record_every=7,
    )


def test_run_options_from_keeps_defaults_for_options_the_line_lacks():
    sensor = Sensor(velocity_noise=0.1)
    defaults = RunOptions(sensor=sensor, delay=1)
    options = run_options_from(argparse.Namespace(engine="python"), defaults)
    assert options == defaults.replace(engine="python")


def test_run_options_from_checks_the_combination():
    parser = parser_with(RunOptions())
    namespace = parser.parse_args(
        ["--control-period", "1e-3", "--physics-step", "3e-4"]
    )
    with pytest.raises(ConfigurationError, match="whole multiple"):
        run_options_from(namespace, RunOptions())


@pytest.mark.parametrize(
    "argv",
    [
        ["--physics-step", "0"],
        ["--physics-step", "nan"],
        ["--physics-step", "-1e-4"],
        ["--control-period", "inf"],
        ["--control-period", "fast"],
        ["--divergence-speed", "0"],
        ["--delay", "-1"],
        ["--delay", "1.5"],
        ["--record-every", "0"],
        ["--integrator", "euler"],
        ["--record", "all"],
    ],
)
def test_bad_flags_exit_2_with_one_line(argv, capsys):
    with pytest.raises(SystemExit) as raised:
        parser_with(RunOptions()).parse_args(argv)
    assert raised.value.code == 2
    errors = [
        line
        for line in capsys.readouterr().err.splitlines()
        if line.startswith("robust-ctrl: error:")
    ]
    assert len(errors) == 1
    assert argv[0] in errors[0]


def test_help_states_units_and_defaults(capsys):
    defaults = RunOptions(control_period=5e-4, physics_step=1e-4)
    with pytest.raises(SystemExit):
        parser_with(defaults).parse_args(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "in s (default 0.0005)" in text
    assert "(default: 0.0001)" in text
    assert "rad/s" in text
    assert "{rk4,semi_implicit_euler}" in text
