"""The console script tells the user's faults from its own bugs.

Only RobustCtrlError (and OS errors on the user's own paths) is one line and
exit 2; anything else shows its traceback and a line saying it is a bug, exit
1. Each case is a real process. The bug cases swap one command of the real
``main`` for a function that fails as a bug would (the toolkit has no known
bug to trigger); ``main``'s handling is what runs.
"""

import subprocess
import sys

import pytest

from robust_ctrl.cli.main import main

SCRIPT = [sys.executable, "-m", "robust_ctrl.cli"]


def run(argv, timeout=60):
    return subprocess.run(
        [*SCRIPT, *argv], capture_output=True, text=True, timeout=timeout
    )


def run_with_command(body, argv):
    """``main(argv)`` with the ``urdf`` command replaced by ``body(args)``."""
    program = (
        "import importlib, sys\n"
        # the module: the package's attribute ``main`` is the function
        "cli = importlib.import_module('robust_ctrl.cli.main')\n"
        f"def command(args):\n    {body}\n"
        "cli.COMMANDS['urdf'] = command\n"
        f"sys.exit(cli.main({argv!r}))\n"
    )
    return subprocess.run(
        [sys.executable, "-c", program], capture_output=True, text=True, timeout=60
    )


def test_a_bad_option_the_library_refuses_is_one_line_exit_2(tmp_path):
    # argparse takes 0.01005 s; the library's instants_of refuses it (not a
    # whole number of control periods) with a ConfigurationError
    out = tmp_path / "readings.json"
    result = run(["readings", "--duration", "0.01005", "--json", str(out)])
    assert result.returncode == 2, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("robust-ctrl: error: --duration")
    assert "Traceback" not in result.stderr
    assert not out.exists()


def test_a_value_error_that_is_no_users_fault_shows_as_a_bug(tmp_path):
    # before: any ValueError became one line and exit 2, hiding the bug
    result = run_with_command(
        "raise ValueError('operands could not be broadcast')",
        ["urdf", str(tmp_path / "arm.urdf")],
    )
    assert result.returncode == 1
    assert "Traceback (most recent call last)" in result.stderr
    assert "ValueError: operands could not be broadcast" in result.stderr
    last = result.stderr.splitlines()[-1]
    assert last.startswith("robust-ctrl: internal error: ValueError is a bug")
    assert "report it" in last


def test_an_os_error_on_a_path_the_toolkit_chose_is_a_bug(tmp_path):
    result = run_with_command(
        "open('/nonexistent-robust-ctrl-data/mesh.stl')",
        ["urdf", str(tmp_path / "arm.urdf")],
    )
    assert result.returncode == 1
    assert "Traceback" in result.stderr
    assert "is a bug" in result.stderr.splitlines()[-1]


def test_an_os_error_on_the_users_own_path_is_one_line(tmp_path):
    given = tmp_path / "arm.urdf"
    result = run_with_command("open(args.path)", ["urdf", str(given)])
    assert result.returncode == 2
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("robust-ctrl: error: ") and str(given) in lines[0]


def test_a_reader_that_leaves_early_is_not_a_bug():
    # stdout's read end is closed before the command prints (as `| head`
    # does once it has its lines): the write fails with EPIPE
    process = subprocess.Popen(
        [*SCRIPT, "design", "--robot", "scara", "--duration", "0.5"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    process.stdout.close()
    stderr = process.stderr.read()
    assert process.wait(timeout=60) == 141, stderr
    assert stderr == ""


# --- hostile inputs to the robot commands: one line, exit 2, nothing written --

NOT_XML = "not xml at all <<<"
NOT_A_ROBOT = '<?xml version="1.0"?><notrobot/>'


@pytest.mark.parametrize(
    ("text", "reason"),
    [(NOT_XML, "not XML"), (NOT_A_ROBOT, "root element is <notrobot>")],
)
def test_a_urdf_that_is_no_robot_is_one_line_and_urdfdom_says_nothing(
    tmp_path, capfd, text, reason
):
    # before: urdfdom's parser printed two lines of its own (Error=XML_ERROR_
    # PARSING ... model.cpp) on the process's stderr above the toolkit's line;
    # capfd sees what C++ writes to file descriptor 2
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(text)
    assert main(["design", "--robot", str(urdf)]) == 2
    captured = capfd.readouterr()
    (line,) = captured.err.splitlines()
    assert line.startswith("robust-ctrl: error: --robot: ")
    assert reason in line and str(urdf) in line
    assert captured.out == ""


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        # a frame alone declared nothing (payload 0 kg), even a missing frame
        (["design", "--robot", "scara", "--payload-frame", "tool0"], "--payload-frame"),
        (
            ["track", "--robot", "scara", "--payload", "0", "--payload-frame", "tool0"],
            "--payload-frame",
        ),
        (
            ["robustness", "--robot", "scara", "--payload-frame", "nosuch"],
            "--payload-frame",
        ),
        (["montecarlo", "--payload-frame", "tool0"], "--payload-frame"),
        # an empty key=value option is a slip, not "the defaults"
        (["design", "--robot", "scara", "--reference", ""], "--reference"),
        (["design", "--robot", "scara", "--reference", " , "], "--reference"),
        (["montecarlo", "--robot", "scara", "--spec", ""], "--spec"),
        # a centre past joint3's travel: the refusal names the option to change
        (
            ["track", "--robot", "scara", "--reference", "center=[0 0 100 0]"],
            "--reference",
        ),
        (
            ["montecarlo", "--robot", "scara", "--reference", "center=[0 0 100 0]"],
            "--reference",
        ),
        (["track", "--robot", "scara", "--duration", "0.0005"], "--duration"),
        (["montecarlo", "--robot", "scara", "--duration", "0.0005"], "--duration"),
        (["robustness", "--robot", "scara", "--duration", "0.0005"], "--duration"),
        # before: without --robot the paper's scenario ran, these ignored
        (["montecarlo", "--reference", "amplitude=0.2"], "--reference"),
        (["montecarlo", "--armature", "0"], "--armature"),
        (["montecarlo", "--locked-joints", "joint4"], "--locked-joints"),
        (["montecarlo", "--fixed-base"], "--fixed-base"),
        (["robustness", "--package-dir", "."], "--package-dir"),
        (["robustness", "--reference", "frequency=2"], "--reference"),
    ],
)
def test_hostile_robot_options_are_one_line_naming_the_option(
    tmp_path, capfd, argv, option
):
    outputs = {
        "track": [
            "--json",
            str(tmp_path / "t.json"),
            "--plot",
            str(tmp_path / "t.png"),
        ],
        "montecarlo": ["--runs", "1", "--out", str(tmp_path / "c.csv")],
        "robustness": ["--json", str(tmp_path / "r.json")],
        "design": [],
    }[argv[0]]
    short = [] if "--duration" in argv else ["--duration", "0.01"]
    assert main([*argv, *outputs, *short]) == 2
    captured = capfd.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    text = lines[0].removeprefix("robust-ctrl: error: ").removeprefix("argument ")
    assert text.startswith(f"{option}: "), lines[0]
    assert "Traceback" not in captured.err
    # checked before any work: no output was started
    assert list(tmp_path.iterdir()) == []


def test_the_refused_centre_is_proposed_quoted_for_the_shell(capfd):
    # the proposal is pasted back as one argument: unquoted, the shell splits
    # center=[a b c d] at its spaces
    argv = ["track", "--robot", "scara", "--reference", "center=[0 0 100 0]"]
    assert main([*argv, "--duration", "0.01"]) == 2
    (line,) = capfd.readouterr().err.splitlines()
    assert "--reference 'center=[...]'" in line
    center = line.split("fits centred at center=[", 1)[1].split("]", 1)[0]
    assert len(center.split()) == 4


RIGID = (
    "<robot name='rigid'><link name='base'/><link name='tool'><inertial>"
    "<mass value='1'/><inertia ixx='1' iyy='1' izz='1' ixy='0' ixz='0' iyz='0'/>"
    "</inertial></link><joint name='f' type='fixed'><parent link='base'/>"
    "<child link='tool'/></joint></robot>"
)
FLOATING = (
    "<robot name='flo'><link name='world'/><link name='base'><inertial>"
    "<mass value='1'/><inertia ixx='1' iyy='1' izz='1' ixy='0' ixz='0' iyz='0'/>"
    "</inertial></link><joint name='root' type='floating'><parent link='world'/>"
    "<child link='base'/></joint></robot>"
)


@pytest.mark.parametrize(
    ("argv", "option", "says"),
    [
        # before: '' fell back to the default arm, the SCARA
        (["--robot", ""], "--robot", "empty"),
        # before: an IndexError traceback inside default_reference
        (["--robot", "{rigid}"], "--robot", "no moving joint"),
        (
            [
                "--robot",
                "scara",
                "--locked-joints",
                "joint1",
                "joint2",
                "joint3",
                "joint4",
            ],
            "--locked-joints",
            "no moving joint",
        ),
        # before: the remedy named fixed_base=True and RobotModel.from_urdf
        (["--robot", "{floating}"], "--robot", "pass --fixed-base"),
    ],
)
def test_an_arm_with_nothing_to_control_is_one_line(
    tmp_path, capfd, argv, option, says
):
    (tmp_path / "rigid.urdf").write_text(RIGID)
    (tmp_path / "floating.urdf").write_text(FLOATING)
    paths = {"rigid": tmp_path / "rigid.urdf", "floating": tmp_path / "floating.urdf"}
    assert main(["design", *(a.format(**paths) for a in argv)]) == 2
    captured = capfd.readouterr()
    (line,) = captured.err.splitlines()
    assert line.startswith(f"robust-ctrl: error: {option}: "), line
    assert says in line and "fixed_base=True" not in line
