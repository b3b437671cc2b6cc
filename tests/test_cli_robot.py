"""``--robot``: the four robot commands on an arm from the command line alone.

The arm is example-robot-data's xArm 7 (``xarm7``), which no other test and
not the README names. Each command runs as a real process and must print
what the Python API prints for the same problem, built here independently
of the command line (``RobotModel``, ``TrackingProblem.for_robot``,
``run_campaign``, ``run_study``). Short runs keep the file under a minute.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from robust_ctrl.campaign.montecarlo import run_campaign
from robust_ctrl.cli.main import main
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.track import declared_member, format_track, run_track
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.model.units import dof_units
from robust_ctrl.reference.poses import default_reference
from robust_ctrl.robustness.study import run_study, study_to_json

SCRIPT = [sys.executable, "-m", "robust_ctrl.cli"]
ARM = "xarm7"
ARMATURE = 0.05
ROBOT = ["--robot", ARM, "--armature", str(ARMATURE)]


def run(argv, cwd=None):
    return subprocess.run(
        [*SCRIPT, *argv], capture_output=True, text=True, timeout=120, cwd=cwd
    )


@pytest.fixture(scope="module")
def arm():
    return RobotModel.from_example_robot_data(ARM).with_armature(ARMATURE)


def problem_of(arm, names, duration, true=None, uncertainty=None, **fields):
    return TrackingProblem.for_robot(
        arm,
        true,
        reference=default_reference(arm),
        uncertainty=uncertainty or UncertaintyDistribution(mass=0.15, friction=0.15),
        control_period=1e-3,
        duration=duration,
        controllers=names,
        **fields,
    )


def test_design_prints_the_python_design_report(arm):
    names = ["smc_sat", "pd_smc"]
    result = run(["design", *ROBOT, "--duration", "1", "--controllers", *names])
    assert result.returncode == 0, result.stderr
    expected = str(problem_of(arm, names, 1.0).design)
    assert result.stdout.rstrip("\n") == expected
    # the default control period with --robot is 1 kHz, not the paper's 10 kHz
    assert "control period 0.001 s" in result.stdout


def test_track_prints_the_python_benchmark_and_its_json(arm, tmp_path):
    names = ["smc_sat", "computed_torque"]
    out = tmp_path / "track.json"
    argv = ["track", *ROBOT, "--duration", "0.4", "--controllers", *names]
    plot = tmp_path / "iae.png"
    result = run([*argv, "--json", str(out), "--plot", str(plot)])
    assert result.returncode == 0, result.stderr
    declared = UncertaintyDistribution(mass=0.15, friction=0.15)
    heavy = declared_member(arm, declared, "heavy")
    problem = problem_of(arm, names, 0.4, true=heavy, uncertainty=declared)
    expected = format_track(run_track(problem, names))
    table, timing, wrote = result.stdout.rstrip("\n").rsplit("\n", 2)
    assert table == expected
    assert wrote == f"wrote {plot}"
    assert plot.read_bytes().startswith(b"\x89PNG")
    assert timing.startswith("2 runs of 0.4 s simulated together in ")
    data = json.loads(out.read_text())
    assert data["robot"] == arm.name
    assert list(data["runs"]) == names
    smc = data["runs"]["smc_sat"]
    assert len(smc["settled_max_error"]) == arm.nv
    # the design's prediction is reported for SMC (sat) only
    assert smc["predicted_error"] is not None
    assert data["runs"]["computed_torque"]["predicted_error"] is None


def test_the_heavy_true_arm_is_the_declared_sets_heaviest_member(arm):
    # independently of scale_links: every body's mass at 1.15, the total too
    declared = UncertaintyDistribution(mass=0.15, friction=0.1)
    heavy = declared_member(arm, declared, "heavy")
    light = declared_member(arm, declared, "light")
    for j in range(1, arm.model.njoints):
        mass = arm.model.inertias[j].mass
        assert heavy.model.inertias[j].mass == pytest.approx(1.15 * mass)
        assert light.model.inertias[j].mass == pytest.approx(0.85 * mass)
    np.testing.assert_allclose(heavy.viscous, 1.1 * arm.viscous)
    np.testing.assert_allclose(light.coulomb, 0.9 * arm.coulomb)
    assert declared_member(arm, declared, "nominal") is arm


def test_the_true_arm_takes_the_ends_of_absolute_friction_bounds(arm):
    # absolute bounds replace the model's friction: heavy at hi, light at lo
    viscous = (0.5, tuple(1.0 + 0.1 * j for j in range(arm.nv)))
    declared = UncertaintyDistribution(mass=0.1, viscous=viscous, coulomb=(2.0, 3.0))
    heavy = declared_member(arm, declared, "heavy")
    light = declared_member(arm, declared, "light")
    np.testing.assert_array_equal(heavy.viscous, 1.0 + 0.1 * np.arange(arm.nv))
    np.testing.assert_array_equal(light.viscous, np.full(arm.nv, 0.5))
    np.testing.assert_array_equal(heavy.coulomb, np.full(arm.nv, 3.0))
    np.testing.assert_array_equal(light.coulomb, np.full(arm.nv, 2.0))
    assert heavy.model.inertias[1].mass == pytest.approx(
        1.1 * arm.model.inertias[1].mass
    )


def test_montecarlo_prints_the_python_campaigns_summary(arm, tmp_path):
    names = ["smc_sat", "pd_smc"]
    out = tmp_path / "cli.csv"
    argv = ["montecarlo", *ROBOT, "--duration", "0.3", "--runs", "3"]
    argv += ["--out", str(out), "--controllers", *names, "--workers", "1"]
    result = run(argv)
    assert result.returncode == 0, result.stderr
    distribution = UncertaintyDistribution(mass=0.15, friction=0.15)
    base = problem_of(arm, names, 0.3, uncertainty=distribution)
    campaign = run_campaign(
        base, distribution, names, 3, 0, workers=1, out=tmp_path / "api.csv"
    )
    expected = campaign.format_summary(
        dof_names=arm.dof_names, units=dof_units(arm.model)
    )
    assert result.stdout.startswith(expected + "\n")
    assert f"wrote {out} (6 rows, 0 diverged or failed)" in result.stdout


def test_robustness_writes_the_python_study(arm, tmp_path):
    out = tmp_path / "study.json"
    argv = ["robustness", *ROBOT, "--duration", "0.2", "--budget", "2"]
    argv += ["--steps", "0", "--controllers", "smc_sat", "--json", str(out)]
    result = run(argv)
    assert result.returncode == 0, result.stderr
    declared = UncertaintyDistribution(mass=0.15, friction=0.15, inertia_scaling="none")
    problem = problem_of(arm, ["smc_sat"], 0.2, uncertainty=declared)
    study = run_study(
        problem, ["smc_sat"], problem.design.default_spec(), declared, 2, 0, steps=0
    )
    expected = study_to_json(study)
    found = json.loads(out.read_text())

    def timeless(data):
        for law in data["laws"].values():
            law.pop("seconds")
            for sample in law["monte_carlo"]:
                sample.pop("seconds")
        return data

    assert timeless(found) == json.loads(json.dumps(timeless(expected)))
    assert f"Robustness of {arm.name!r}" in result.stdout


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["design", "--robot", ARM, "--reference", "centre=home"], "--reference"),
        (["design", "--robot", ARM, "--reference", "frequency=0"], "--reference"),
        (["design", "--robot", ARM, "--reference", "center=nowhere"], "--reference"),
        (["design", "--robot", ARM, "--payload", "1"], "--payload-frame"),
        (["design", "--robot", ARM, "--package-dir", "."], "--package-dir"),
        (["design", "--robot", "no_such_arm"], "--robot"),
        (["design", "--robot", ARM, "--locked-joints", "joint99"], "--locked-joints"),
        (["design", "--robot", ARM, "--armature", "-1"], "--armature"),
        (["design", "--robot", ARM, "--armature", "[0.1 0.2]"], "--armature"),
    ],
)
def test_bad_robot_options_are_one_line_naming_the_option(argv, option, capsys):
    # in this process (main as the console script calls it): a process each
    # would cost more than the checks
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    # argparse's own refusals say "argument --option", the toolkit's "--option"
    text = lines[0].removeprefix("robust-ctrl: error: ").removeprefix("argument ")
    assert text.startswith(option), lines[0]
    assert captured.out == ""


def test_a_refused_reference_is_refused_before_any_run_with_a_centre(tmp_path, capsys):
    # Bravo 7's default pose needs more than joint2's 9 N m (see
    # test_feasibility); track refuses it before simulating and proposes a
    # centre, which design --reference center=... then accepts
    argv = ["--robot", "bravo7_no_ee", "--armature", "0.01", "--duration", "1"]
    result = run(["track", *argv, "--json", str(tmp_path / "t.json")])
    assert result.returncode == 2, result.stderr
    (line,) = result.stderr.splitlines()
    assert "joint2 needs" in line and "fits centred at center=[" in line
    assert not (tmp_path / "t.json").exists()
    center = line.split("center=[", 1)[1].split("]", 1)[0]
    # design prints the report, then the same refusal and centre
    assert main(["design", *argv, "--controllers", "smc_sat"]) == 0
    report = capsys.readouterr().out
    assert "INFEASIBLE" in report
    assert (
        f"A run would be refused: {line.split('error: --reference: ', 1)[1]}" in report
    )
    accepted = run(["design", *argv, "--reference", f"center=[{center}]"])
    assert accepted.returncode == 0, accepted.stderr
    assert "A run would be refused" not in accepted.stdout
    assert "INFEASIBLE" not in accepted.stdout
