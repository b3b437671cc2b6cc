"""The console script tells the user's faults from its own bugs.

Only RobustCtrlError (and OS errors on the user's own paths) is one line and
exit 2; anything else shows its traceback and a line saying it is a bug, exit
1. Each case is a real process. The bug cases swap one command of the real
``main`` for a function that fails as a bug would (the toolkit has no known
bug to trigger); ``main``'s handling is what runs.
"""

import subprocess
import sys

SCRIPT = [sys.executable, "-m", "robust_ctrl.cli"]


def run(argv, timeout=60):
    return subprocess.run(
        [*SCRIPT, *argv], capture_output=True, text=True, timeout=timeout
    )


def run_with_command(body, argv):
    """``main(argv)`` with the ``urdf`` command replaced by ``body(args)``."""
    program = (
        "import sys\n"
        "import robust_ctrl.cli as cli\n"
        f"def command(args):\n    {body}\n"
        "cli._COMMANDS['urdf'] = command\n"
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
