"""What a new user meets first: a RobotWrapper, the version, the CLI's words.

Issue 27's frictions, each through the real part: example-robot-data's
wrapper, the installed metadata and pyproject.toml, and the console script
as a process (its JSON read back against its printed report, its exit
status, its one-line refusals).
"""

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import example_robot_data
import numpy as np
import pinocchio as pin
import pytest
import tomllib

import robust_ctrl
from robust_ctrl import RobotModel, TrackingProblem, load_scara
from robust_ctrl.errors import (
    ArgumentTypeError,
    ConfigurationError,
    DesignWarning,
    InconsistentModelError,
)

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = [sys.executable, "-m", "robust_ctrl.cli"]


def run(argv, timeout=120, **kwargs):
    return subprocess.run(
        [*SCRIPT, *argv], capture_output=True, text=True, timeout=timeout, **kwargs
    )


def one_error_line(result):
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("robust-ctrl: error: ")
    return lines[0].removeprefix("robust-ctrl: error: ")


# --- RobotModel takes a pinocchio.RobotWrapper ---------------------------------


@pytest.fixture(scope="module")
def ur5_wrapper():
    return example_robot_data.load("ur5")


def dynamics(model, q, v, tau):
    data = model.createData()
    mass = pin.crba(model, data, q).copy()
    mass = np.triu(mass) + np.triu(mass, 1).T
    return (
        mass,
        pin.nonLinearEffects(model, data, q, v).copy(),
        pin.aba(model, data, q, v, tau).copy(),
    )


def test_a_robot_wrapper_gives_the_dynamics_and_geometry_of_its_models(
    ur5_wrapper, rng
):
    wrapper = ur5_wrapper
    robot = RobotModel(wrapper)
    from_models = RobotModel(
        wrapper.model, wrapper.collision_model, wrapper.visual_model
    )
    # a second load path, from the URDF the loader names
    loaded = RobotModel.from_example_robot_data("ur5")
    assert robot.name == "ur5"
    assert robot.model is wrapper.model
    assert robot.collision_model is wrapper.collision_model
    assert robot.visual_model is wrapper.visual_model
    for other in (from_models, loaded):
        assert [g.name for g in robot.visual_model.geometryObjects] == [
            g.name for g in other.visual_model.geometryObjects
        ]
        assert robot.collision_model.ngeoms == other.collision_model.ngeoms
    for _ in range(5):
        q = pin.randomConfiguration(robot.model)
        v = rng.uniform(-2.0, 2.0, robot.nv)
        tau = rng.uniform(-20.0, 20.0, robot.nv)
        mine = dynamics(robot.model, q, v, tau)
        for other in (from_models, loaded):
            for a, b in zip(mine, dynamics(other.model, q, v, tau)):
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_from_pinocchio_locks_the_joints_of_a_wrapper_as_of_its_models(
    ur5_wrapper,
):
    wrapper = ur5_wrapper
    locked = ["wrist_3_joint"]
    robot = RobotModel.from_pinocchio(wrapper, locked_joints=locked)
    by_models = RobotModel.from_pinocchio(
        wrapper.model,
        wrapper.collision_model,
        wrapper.visual_model,
        locked_joints=locked,
    )
    assert robot.nv == by_models.nv == wrapper.model.nv - 1
    assert robot.visual_model.ngeoms == by_models.visual_model.ngeoms
    q = pin.neutral(robot.model) + 0.3
    np.testing.assert_array_equal(
        pin.crba(robot.model, robot.model.createData(), q),
        pin.crba(by_models.model, by_models.model.createData(), q),
    )
    # the wrapper itself is left as it was
    assert wrapper.model.nv == 6


def test_robot_model_refuses_other_types_naming_the_expected_ones(ur5_wrapper):
    with pytest.raises(
        ArgumentTypeError, match=r"pinocchio\.Model or pinocchio\.RobotWrapper, got str"
    ):
        RobotModel("ur5")
    with pytest.raises(TypeError, match="RobotWrapper"):
        RobotModel.from_pinocchio(object())
    with pytest.raises(ConfigurationError, match="visual_model cannot be given"):
        RobotModel(ur5_wrapper, visual_model=ur5_wrapper.visual_model)


# --- the version and the types --------------------------------------------------


def pyproject():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_the_version_is_pyprojects_in_the_package_and_the_cli():
    version = pyproject()["project"]["version"]
    assert robust_ctrl.__version__ == version
    result = run(["--version"])
    assert result.returncode == 0
    assert result.stdout.strip() == f"robust-ctrl {version}"


def test_a_source_tree_without_metadata_reads_its_pyproject():
    program = (
        "import importlib.metadata as m\n"
        "def missing(name):\n"
        "    raise m.PackageNotFoundError(name)\n"
        "m.version = missing\n"
        "import robust_ctrl\n"
        "print(robust_ctrl.__version__)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", program], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == pyproject()["project"]["version"]


def test_the_package_declares_its_types_and_ships_the_marker():
    assert (ROOT / "robust_ctrl" / "py.typed").is_file()
    data = pyproject()["tool"]["setuptools"]["package-data"]["robust_ctrl"]
    assert "py.typed" in data


# --- design --json --------------------------------------------------------------


def four(value):
    return f"{value:.4g}"


def test_design_json_holds_the_numbers_the_report_prints(tmp_path):
    result = run(["design", "--controllers", "smc_sat", "pd_smc", "--json", "-"])
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)  # stdout is the JSON alone
    report = result.stderr
    assert data["robot"] == "scara"
    names = data["dof_names"]
    joints = data["joints"]
    for j, name in enumerate(names):
        row = re.search(rf"^{name}\s+(.*)$", report, re.MULTILINE).group(1).split()
        printed = [float(x) for x in row[:7]]
        expected = [
            joints[key][j]
            for key in (
                "inertia_min",
                "inertia_max",
                "inertia_effective",
                "armature",
                "required_torque",
                "effort_limit",
                "mismatch",
            )
        ]
        assert [f"{x:.3g}" for x in expected] == [f"{x:.3g}" for x in printed]
    for name, law in data["laws"].items():
        block = report.split(f"[{name}]: ")[1].split("\n\n")[0]
        zoh = re.match(r"T lambda_max = (\S+) ", block).group(1)
        assert zoh == f"{law['zoh']:.3g}"
        assert law["zoh_stable"] == (law["zoh"] < law["zoh_limit"])
        assert f"on {law['zoh_joint']})" in block.splitlines()[0]
        rows = {
            line.split()[0]: line.split()[1:]
            for line in block.splitlines()[1:]
            if line.startswith("  ") and not line.startswith("  |tau|")
        }
        for key, values in law["parameters"].items():
            if isinstance(values, list) and len(values) == len(names):
                assert rows[key] == [four(v) for v in values], key
        assert rows["bound"] == [four(v) for v in law["bound_values"]]
        envelope = re.search(r"\|tau\| envelope\s+(.*)", block).group(1).split()
        assert envelope[: len(names)] == [four(v) for v in law["envelope"]]
        assert rows["binding"] == law["binding"]
    assert data["refusal"] is None


def test_design_json_to_a_file_makes_its_folder(tmp_path):
    target = tmp_path / "out" / "nested" / "design.json"
    result = run(["design", "--controllers", "pd", "--json", str(target)])
    assert result.returncode == 0, result.stderr
    assert "Design of 'scara'" in result.stdout
    assert json.loads(target.read_text())["laws"]["pd"]["label"]


def test_a_campaign_table_and_a_urdf_make_their_folders(tmp_path):
    table = tmp_path / "out" / "mc" / "campaign.csv"
    argv = ["montecarlo", "--runs", "1", "--controllers", "pd", "--duration", "0.1"]
    result = run([*argv, "--out", str(table), "--no-progress"])
    assert result.returncode == 0, result.stderr
    rows = table.read_text().splitlines()
    assert rows[0].startswith("draw,") and len(rows) == 2
    urdf = tmp_path / "out" / "robots" / "scara.urdf"
    result = run(["urdf", str(urdf)])
    assert result.returncode == 0, result.stderr
    assert RobotModel.from_urdf(urdf).nv == 4


def test_the_readme_outputs_folder_is_ignored_by_git():
    ignored = subprocess.run(
        ["git", "check-ignore", "out/track.json", "out/ur5.csv"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert ignored.stdout.split() == ["out/track.json", "out/ur5.csv"]


def test_an_output_whose_folder_cannot_be_made_is_refused_before_the_work(
    tmp_path,
):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    result = run(["design", "--json", str(blocker / "sub" / "design.json")])
    line = one_error_line(result)
    assert line.startswith("--json: cannot create")
    assert "is a file, not a folder" in line
    assert result.stdout == ""  # refused before the design printed anything


def test_a_folder_that_permissions_allow_but_the_system_refuses_is_found_first(
    tmp_path,
):
    # os.access says yes to root on /proc; only making a folder there says no,
    # and that must happen before the ten laws run, not after
    result = run(["track", "--replay", "/proc/robust-ctrl-probe/y.html"])
    line = one_error_line(result)
    assert line.startswith("--replay: cannot create '/proc/robust-ctrl-probe'")
    assert result.stdout == ""


def test_robustness_json_dash_is_standard_output_and_the_report_stderr(tmp_path):
    argv = ["robustness", "--duration", "0.2", "--budget", "4", "--steps", "1"]
    result = run([*argv, "--controllers", "pd", "--json", "-"], cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    study = json.loads(result.stdout)  # the JSON alone
    assert list(study["laws"]) == ["pd"]
    assert "Robustness of 'scara'" in result.stderr
    assert list(tmp_path.iterdir()) == []  # no file named '-'


# --- track --spec and --fail-on-spec ------------------------------------------

TRACK = ["track", "--controllers", "pd_smc", "pd", "--duration", "1"]


@pytest.fixture(scope="module")
def measured():
    """The settled errors of the two laws, read from a run without a spec."""
    result = run([*TRACK, "--json", "-"])
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert "spec:" not in result.stderr  # no spec, no verdicts
    assert all(run["verdict"] == "" for run in data["runs"].values())
    return {name: np.array(r["settled_max_error"]) for name, r in data["runs"].items()}


def spec_text(thresholds):
    return "max_error=[" + " ".join(f"{t:.6g}" for t in thresholds) + "],limits=false"


def verdict_rows(report):
    rows = {}
    for line in report.split("\nspec: ")[1].splitlines()[2:]:
        found = re.match(r"\s+.*\[(\w+)\]\s+(pass|FAIL)\s", line)
        if found:
            rows[found.group(1)] = found.group(2)
    return rows


def test_a_spec_every_run_meets_passes_with_exit_0(measured):
    # twice the larger of the two laws' settled errors, per joint
    above = 2.0 * np.maximum(*measured.values())
    result = run([*TRACK, "--spec", spec_text(above), "--fail-on-spec", "--json", "-"])
    assert result.returncode == 0, result.stderr
    assert verdict_rows(result.stderr) == {"pd_smc": "pass", "pd": "pass"}
    data = json.loads(result.stdout)
    for name, entry in data["runs"].items():
        assert entry["verdict"] == "pass"
        # the violation is the largest measured / allowed ratio
        assert math.isclose(
            entry["spec_value"], np.max(measured[name] / above), rel_tol=1e-4
        )


def test_a_spec_one_run_fails_exits_4_naming_it(measured):
    first, second = measured["pd_smc"], measured["pd"]
    # the joint where the laws differ most; its threshold between the two
    j = int(np.argmax(np.abs(np.log(first / second))))
    worse = "pd_smc" if first[j] > second[j] else "pd"
    thresholds = 2.0 * np.maximum(first, second)
    thresholds[j] = math.sqrt(first[j] * second[j])
    argv = [*TRACK, "--spec", spec_text(thresholds)]
    judged = run([*argv, "--fail-on-spec", "--json", "-"])
    assert judged.returncode == 4, judged.stderr
    rows = verdict_rows(judged.stderr)
    assert rows[worse] == "FAIL"
    assert [v for k, v in rows.items() if k != worse] == ["pass"]
    assert f"robust-ctrl: 1 of 2 runs fail the spec ({worse}): exit status 4" in (
        judged.stderr
    )
    data = json.loads(judged.stdout)
    assert data["runs"][worse]["verdict"] == "fail"
    assert f"joint{j + 1}: max |e|" in data["runs"][worse]["spec_reason"]
    # without --fail-on-spec the verdict is reported, the exit status 0
    reported = run(argv)
    assert reported.returncode == 0, reported.stderr
    assert verdict_rows(reported.stdout)[worse] == "FAIL"


def test_exit_4_is_documented_in_track_help():
    help_text = " ".join(run(["track", "--help"]).stdout.split())
    assert "--fail-on-spec exit with status 4 when a run fails the spec" in help_text
    assert "exits with status 4" in help_text


def test_a_spec_track_cannot_judge_is_refused_before_the_runs():
    line = one_error_line(run([*TRACK, "--spec", "settle_time=5"]))
    assert line == ("--spec: settle_time (5 s) must be shorter than --duration (1 s)")
    line = one_error_line(run([*TRACK, "--spec", "max_error=[0.1 0.1]"]))
    assert line.startswith("--spec: max_error has 2 values; the arm has 4 joints")


# --- the library's advice in the CLI's options ---------------------------------

MASSLESS = """<robot name="massless">
  <link name="base"><inertial><mass value="1"/>
    <inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="tip"/>
  <joint name="spin" type="revolute"><parent link="base"/><child link="tip"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>
"""

MISSING_MESH = """<robot name="meshy">
  <link name="base"/>
  <link name="arm"><inertial><mass value="1"/>
    <inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://nowhere/arm.stl"/></geometry></visual>
  </link>
  <joint name="spin" type="revolute"><parent link="base"/><child link="arm"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>
"""


def test_a_mimic_joint_is_answered_with_locked_joints_the_option():
    line = one_error_line(run(["design", "--robot", "panda", "--controllers", "pd"]))
    assert "--locked-joints panda_finger_joint1 panda_finger_joint2" in line
    assert "locked_joints" not in line


def test_a_floating_base_is_answered_with_fixed_base_the_option():
    line = one_error_line(run(["design", "--robot", "solo12", "--controllers", "pd"]))
    assert "--fixed-base" in line
    assert "fixed_base" not in line and "RobotModel" not in line


def test_a_joint_that_moves_no_inertia_is_answered_with_armature(tmp_path):
    urdf = tmp_path / "massless.urdf"
    urdf.write_text(MASSLESS)
    # from Python, the library says its own names
    with pytest.raises(InconsistentModelError, match="with_armature or armature="):
        RobotModel.from_urdf(urdf)
    line = one_error_line(run(["design", "--robot", str(urdf)]))
    assert "moves no inertia" in line
    assert "the rotor its armature with --armature, or lock the joint" in line
    assert "with_armature" not in line and "armature=" not in line


@pytest.mark.parametrize("name", ["with_armature.urdf", "duration=5.urdf"])
def test_a_path_the_user_gave_is_never_rewritten_as_advice(name, tmp_path):
    # the path names a method and a keyword the advice rewrites elsewhere
    line = one_error_line(run(["design", "--robot", name], cwd=tmp_path))
    assert f"URDF path {name!r} does not exist" in line


def test_a_missing_package_mesh_is_answered_with_package_dir(tmp_path):
    urdf = tmp_path / "meshy.urdf"
    urdf.write_text(MISSING_MESH)
    line = one_error_line(run(["design", "--robot", str(urdf)]))
    assert "as --package-dir DIR" in line
    assert "package_dirs" not in line


def test_the_design_warning_says_armature_the_option_not_the_method():
    with pytest.warns(DesignWarning, match=r"\(RobotModel\.with_armature\)"):
        TrackingProblem.for_robot(
            load_scara(), controllers=["pd_smc"], control_period=1e-3
        )
    result = run(["design", "--controllers", "pd_smc"])
    assert result.returncode == 0, result.stderr
    warning = [line for line in result.stderr.splitlines() if "DesignWarning" in line]
    assert len(warning) == 1
    assert "declare the actuators' armature (--armature)" in warning[0]
    assert "with_armature" not in warning[0]


# --- a mistyped option, command or choice names the nearest ---------------------


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (
            ["track", "--contoller", "pd"],
            "unrecognized option --contoller; did you mean --controllers?",
        ),
        (
            ["track", "--contoller=pd"],
            "unrecognized option --contoller; did you mean --controllers?",
        ),
        (
            # not "--armatur": argparse takes a prefix for the option
            ["design", "--armture", "0.1"],
            "unrecognized option --armture; did you mean --armature?",
        ),
        (
            ["montecarlo", "--runs", "1", "--out", "x.csv", "--seeed", "1"],
            "unrecognized option --seeed; did you mean --seed?",
        ),
        (["track", "--qqqqqqqq"], "unrecognized option --qqqqqqqq"),
        (
            ["--verson", "track"],
            "unrecognized option --verson; did you mean --version?",
        ),
    ],
)
def test_an_unknown_option_names_the_nearest(argv, expected, tmp_path):
    assert one_error_line(run(argv, cwd=tmp_path)) == expected
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("argv", "guess"),
    [
        (["trak"], "'track'"),
        (["robustnes"], "'robustness'"),
        (["track", "--coulomb-model", "sing"], "'sign'"),
        (["track", "--controllers", "pd", "pd_smcc"], "'pd_smc'"),
        (["track", "--true-arm", "heavey"], "'heavy'"),
    ],
)
def test_an_unknown_command_or_choice_names_the_nearest(argv, guess):
    line = one_error_line(run(argv))
    assert "invalid choice" in line
    assert line.endswith(f"; did you mean {guess}?")


def test_a_choice_near_none_is_refused_as_argparse_does():
    line = one_error_line(run(["track", "--coulomb-model", "xyz"]))
    assert line == (
        "argument --coulomb-model: invalid choice: 'xyz' (choose from 'sign', 'smooth')"
    )


# --- the browser test's skip says what to install --------------------------------

#: The browser tests, by the browser their names end with.
BROWSER_TESTS = ["tests/test_visualization.py", "-k", "chromium"]


def pytest_session(argv, path):
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    env["PATH"] = path
    return subprocess.run(
        [sys.executable, "-m", "pytest", *argv, "-q", "-p", "no:cacheprovider"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        env=env,
    )


def test_a_session_without_chromium_ends_with_one_line_saying_what_to_install():
    # the interpreter's folder alone: no chromium on PATH
    session = pytest_session(BROWSER_TESTS, str(Path(sys.executable).parent))
    assert session.returncode == 0, session.stdout
    assert re.search(r"\b[1-9]\d* skipped", session.stdout), session.stdout
    hints = [line for line in session.stdout.splitlines() if "apt-get" in line]
    assert hints == [
        "the browser test was skipped: Debian's chromium is not on PATH; install "
        "it with `apt-get install chromium` (as root) and run the tests again"
    ]


def test_a_session_without_a_browser_skip_says_nothing_of_it():
    session = pytest_session(
        [
            "tests/test_frictions.py::test_the_package_declares_its_types_and_ships_the_marker"
        ],
        os.environ.get("PATH", ""),
    )
    assert session.returncode == 0, session.stdout
    assert "apt-get" not in session.stdout
