"""``--path`` and ``--viscous``/``--coulomb``: task-space references and absolute
friction from the command line.

The circle is the issue's (UR5 tool0, 10 cm at pi rad/s, designed SMC (sat),
1 kHz): the command's printed and JSON task-space error must be what the
Python API measures on a problem built here without the command line
(``TaskSpaceReference.circle``, ``TrackingProblem.for_robot``,
``settled_task_error``). The friction bounds must reach a campaign table's
own columns as ``run_campaign`` draws them, and every bad combination is one
line naming the option.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from robust_ctrl.campaign.montecarlo import run_campaign
from robust_ctrl.campaign.table import read_table
from robust_ctrl.cli.main import main
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.track import declared_member, settled_task_error
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.reference.poses import default_reference
from robust_ctrl.reference.task_space import TaskSpaceReference

SCRIPT = [sys.executable, "-m", "robust_ctrl.cli"]
ARMATURE = 0.05
ROBOT = ["--robot", "ur5", "--armature", str(ARMATURE)]
#: A UR5 pose with the elbow bent (its neutral pose is stretched: singular).
UR5_POSE = (0.0, -1.2, 1.5, -1.9, -1.57, 0.0)
POSE = "[" + " ".join(map(str, UR5_POSE)) + "]"


@pytest.fixture(scope="module")
def ur5():
    return RobotModel.from_example_robot_data("ur5").with_armature(ARMATURE)


def test_track_prints_the_circles_task_error_the_python_api_measures(ur5, tmp_path):
    out = tmp_path / "track.json"
    circle = f"circle,frame=tool0,radius=0.1,frequency={math.pi!r},pose={POSE}"
    argv = ["track", *ROBOT, "--path", circle, "--controllers", "smc_sat"]
    result = subprocess.run(
        [*SCRIPT, *argv, "--duration", "2", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    reference = TaskSpaceReference.circle(
        ur5, "tool0", radius=0.1, frequency=math.pi, pose=UR5_POSE
    )
    declared = UncertaintyDistribution(mass=0.15)
    problem = TrackingProblem.for_robot(
        ur5,
        declared_member(ur5, declared, "heavy"),
        reference=reference,
        uncertainty=declared,
        control_period=1e-3,
        duration=2.0,
        controllers=["smc_sat"],
    )
    expected = settled_task_error(reference, problem.run("smc_sat"))
    # the target: within 2 mm after 1 s
    assert 0.0 < expected < 2e-3
    (row,) = [line for line in result.stdout.splitlines() if "settled task |e|" in line]
    assert row.split()[3:5] == [f"{1e3 * expected:.4g}", "mm,"]
    assert "reference: frame 'tool0' on a circle of radius 0.1 m" in result.stdout
    data = json.loads(out.read_text())
    assert data["task_frame"] == "tool0"
    assert data["runs"]["smc_sat"]["settled_task_error"] == pytest.approx(
        expected, rel=1e-9
    )


def test_a_joint_reference_reports_no_task_error(tmp_path):
    out = tmp_path / "track.json"
    argv = ["track", *ROBOT, "--duration", "0.2", "--controllers", "smc_sat"]
    assert main([*argv, "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["task_frame"] is None
    assert data["runs"]["smc_sat"]["settled_task_error"] is None


def test_the_friction_bounds_reach_the_campaign_tables_own_columns(ur5, tmp_path):
    viscous_hi = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    bounds = ["--viscous", f"0,[{' '.join(map(str, viscous_hi))}]"]
    bounds += ["--coulomb", "0.5,1"]
    out = tmp_path / "cli.csv"
    argv = ["montecarlo", *ROBOT, *bounds, "--duration", "0.2", "--runs", "3"]
    argv += ["--controllers", "smc_sat", "--workers", "1", "--out", str(out)]
    assert main(argv) == 0
    _, rows = read_table(out)
    viscous = np.array([[r[f"viscous_abs_{j}"] for j in range(1, 7)] for r in rows])
    coulomb = np.array([[r[f"coulomb_abs_{j}"] for j in range(1, 7)] for r in rows])
    assert np.all((viscous >= 0.0) & (viscous <= viscous_hi))
    assert np.all((coulomb >= 0.5) & (coulomb <= 1.0))
    # drawn, not a bound: three draws of six joints differ
    assert len(np.unique(viscous)) == viscous.size
    # the relative factors stay 1: the bounds replace them, not scale them
    assert all(
        r[f"viscous_{j}"] == r[f"coulomb_{j}"] == 1.0 for r in rows for j in (1, 6)
    )
    distribution = UncertaintyDistribution(
        mass=0.15, viscous=(0.0, tuple(viscous_hi)), coulomb=(0.5, 1.0)
    )
    base = TrackingProblem.for_robot(
        ur5,
        reference=default_reference(ur5),
        uncertainty=distribution,
        control_period=1e-3,
        duration=0.2,
        controllers=["smc_sat"],
    )
    api = run_campaign(
        base, distribution, ["smc_sat"], 3, 0, workers=1, out=tmp_path / "api.csv"
    )
    for found, drawn in zip(rows, api.rows, strict=True):
        for j in range(1, 7):
            assert found[f"viscous_abs_{j}"] == drawn[f"viscous_abs_{j}"]
            assert found[f"coulomb_abs_{j}"] == drawn[f"coulomb_abs_{j}"]


def test_tracks_true_arm_sits_at_the_absolute_bounds(ur5):
    declared = UncertaintyDistribution(
        viscous=(0.2, 0.7), coulomb=(0.0, (1, 2, 3, 4, 5, 6))
    )
    heavy = declared_member(ur5, declared, "heavy")
    light = declared_member(ur5, declared, "light")
    np.testing.assert_array_equal(heavy.viscous, np.full(6, 0.7))
    np.testing.assert_array_equal(heavy.coulomb, [1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(light.viscous, np.full(6, 0.2))
    np.testing.assert_array_equal(light.coulomb, np.zeros(6))
    # the nominal keeps the URDF's (none on the UR5)
    np.testing.assert_array_equal(ur5.viscous, np.zeros(6))


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["design", "--friction", "0.1", "--viscous", "0,1"], "--friction"),
        (["design", "--friction", "0.1", "--coulomb", "0,1"], "--friction"),
        (["design", "--viscous", "1,0"], "--viscous"),
        (["design", "--viscous", "-1,1"], "--viscous"),
        (["design", "--coulomb", "1"], "--coulomb"),
        (["design", "--coulomb", "[0 1],[1 2]"], "--coulomb"),
        (["design", "--path", "square,frame=tool0"], "--path"),
        (["design", "--path", "circle,radius=0.1"], "--path"),
        (["design", "--path", "circle,frame=nowhere"], "--path"),
        (["design", "--path", "circle,frame=tool0,size=1"], "--path"),
        (["design", "--path", "circle,frame=tool0,orientation=maybe"], "--path"),
        (["design", "--path", "circle,frame=tool0,pose=home"], "--path"),
        (["design", "--path", "circle,frame=tool0,radius=-1"], "--path"),
        (["design", "--path", "waypoints,frame=tool0,points=[1 2]"], "--path"),
        (
            ["design", "--path", "circle,frame=tool0", "--reference", "frequency=2"],
            "--path",
        ),
        (
            [
                *("montecarlo", "--runs", "1", "--out", "x.csv"),
                *("--friction", "0.2", "--coulomb", "0,1"),
            ],
            "--friction",
        ),
        (["robustness", "--friction", "0.2", "--viscous", "0,1"], "--friction"),
        (["design", "--stiction", "-1"], "--stiction"),
        (["design", "--coulomb", "1,2", "--stiction", "0.5,3"], "--stiction"),
        (["track", "--stribeck-velocity", "0.1,0.01"], "--stribeck-velocity"),
        (
            [
                *("montecarlo", "--runs", "1", "--out", "x.csv"),
                *("--motor-lag", "[1e-3 2e-3]"),
            ],
            "--motor-lag",
        ),
        (["robustness", "--motor-delay", "inf"], "--motor-delay"),
        (["robustness", "--torque-resolution", "[1 2],[1 2]"], "--torque-resolution"),
    ],
)
def test_bad_path_and_friction_options_are_one_line_naming_the_option(
    argv, option, capsys, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    command, *rest = argv
    assert main([command, *ROBOT, *rest]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    text = lines[0].removeprefix("robust-ctrl: error: ").removeprefix("argument ")
    assert text.startswith(option), lines[0]
    assert captured.out == ""
    assert not (tmp_path / "x.csv").exists()
