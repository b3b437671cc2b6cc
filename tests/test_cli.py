"""The console script, run as a real process: bad input is one line, exit 2."""

import argparse
import csv
import fcntl
import importlib.metadata
import os
import pty
import signal
import socket
import struct
import subprocess
import sys
import termios
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from robust_ctrl.cli.main import build_parser

SCRIPT = [sys.executable, "-m", "robust_ctrl.cli"]
#: A refused command must answer within this, in s (no simulation runs).
QUICK = 20.0


def run(args, **kwargs):
    return subprocess.run(
        [*SCRIPT, *args],
        capture_output=True,
        text=True,
        timeout=kwargs.pop("timeout", 60),
        **kwargs,
    )


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    (root / "folder").mkdir()
    (root / "existing.csv").write_text("draw,controller\n0,pd\n")
    (root / "old.png").write_bytes(b"an earlier figure")
    # a .png name that is the table itself, through a link
    (root / "table.png").symlink_to(root / "existing.csv")
    (root / "text.parquet").write_text("draw,controller\n0,pd\n")
    (root / "binary.csv").write_bytes(b"\xff\xfe\x00\x01")
    return root


def bad_inputs(root):
    """(case id, argv, the option the message must name)."""
    # a folder that cannot be made: its parent is a file (a missing folder
    # that can be made is made, once the command has run)
    missing = str(root / "existing.csv" / "missing" / "x")
    folder = str(root / "folder")
    existing = str(root / "existing.csv")
    out = ["--out", str(root / "mc.csv")]
    mc = ["montecarlo", "--runs", "2", *out]
    same = str(root / "same.json")
    resume = ["montecarlo", "--runs", "2", "--resume", "--out"]
    replace = ["montecarlo", "--runs", "2", "--overwrite", "--out", existing]
    # 6 s of 1e-4 s periods, the defaults
    whole_run = str(60_000)
    return [
        ("duration-zero", ["benchmark", "--duration", "0"], "--duration"),
        ("duration-nan", ["benchmark", "--duration", "nan"], "--duration"),
        ("duration-negative", ["benchmark", "--duration", "-1"], "--duration"),
        ("duration-text", ["benchmark", "--duration", "six"], "--duration"),
        ("duration-sub-period", ["benchmark", "--duration", "1e-6"], "--duration"),
        ("duration-huge", ["benchmark", "--duration", "1e6"], "--record"),
        ("level-negative", ["benchmark", "--level", "-0.1"], "--level"),
        ("smc-gain-zero", ["benchmark", "--smc-gain", "0"], "--smc-gain"),
        ("physics-step-zero", ["benchmark", "--physics-step", "0"], "--physics-step"),
        (
            "period-not-multiple",
            ["benchmark", "--control-period", "3e-4", "--physics-step", "2e-4"],
            "--control-period",
        ),
        ("sign-two", ["benchmark", "--sign", "2"], "--sign"),
        ("unknown-controller", ["benchmark", "--controllers", "lqr"], "--controllers"),
        (
            "twice-controller",
            ["benchmark", "--controllers", "pd", "pd"],
            "--controllers",
        ),
        ("integrator", ["benchmark", "--integrator", "euler"], "--integrator"),
        ("delay-negative", ["benchmark", "--delay", "-1"], "--delay"),
        ("record-every-zero", ["benchmark", "--record-every", "0"], "--record-every"),
        ("divergence-zero", ["benchmark", "--divergence-speed", "0"], "--divergence"),
        ("json-folder", ["benchmark", "--json", folder], "--json"),
        ("json-unmakeable-folder", ["benchmark", "--json", missing], "--json"),
        ("unknown-flag", ["benchmark", "--frobnicate"], "--frobnicate"),
        (
            "duration-not-multiple",
            ["benchmark", "--duration", "0.01005", "--controllers", "pd"],
            "--duration",
        ),
        (
            "plot-without-logs",
            ["benchmark", "--plot", folder, "--record", "metrics"],
            "--plot",
        ),
        ("runs-zero", ["montecarlo", "--runs", "0", *out], "--runs"),
        ("workers-zero", [*mc, "--workers", "0"], "--workers"),
        ("mass-above-one", [*mc, "--mass", "1.5"], "--mass"),
        ("payload-negative", [*mc, "--payload", "-1"], "--payload"),
        ("noise-negative", [*mc, "--noise", "-1"], "--noise"),
        ("disturbance-nan", [*mc, "--disturbance", "nan"], "--disturbance"),
        ("seed-negative", [*mc, "--seed", "-1"], "--seed"),
        ("out-missing", ["montecarlo", "--runs", "2"], "--out"),
        (
            "out-suffix",
            ["montecarlo", "--runs", "2", "--out", folder + ".txt"],
            "--out",
        ),
        (
            "out-unmakeable-folder",
            ["montecarlo", "--runs", "2", "--out", missing + ".csv"],
            "--out",
        ),
        ("out-exists", ["montecarlo", "--runs", "2", "--out", existing], "--out"),
        (
            "overwrite-and-resume",
            ["montecarlo", "--runs", "2", *out, "--overwrite", "--resume"],
            "--resume",
        ),
        ("scheduler-empty", [*mc, "--scheduler", ""], "--scheduler"),
        ("scheduler-malformed", [*mc, "--scheduler", "tcp://host"], "--scheduler"),
        ("mc-record-full", [*mc, "--record", "full"], "--record"),
        ("mc-record-every", [*mc, "--record-every", "3"], "--record-every"),
        ("scheduler-timeout", [*mc, "--scheduler-timeout", "0"], "--scheduler-timeout"),
        ("mc-plot-unmakeable-folder", [*mc, "--plot", missing + ".png"], "--plot"),
        ("urdf-folder", ["urdf", folder], "PATH"),
        ("urdf-no-path", ["urdf"], "PATH"),
        ("no-command", [], "COMMAND"),
        ("unknown-command", ["simulate"], "simulate"),
        # numbers beyond any sane range (they overflowed in the library)
        ("duration-overflow", ["benchmark", "--duration", "1e308"], "--duration"),
        ("readings-overflow", ["readings", "--duration", "1e308"], "--duration"),
        (
            "readings-not-multiple",
            ["readings", "--duration", "0.01005"],
            "--duration",
        ),
        ("smc-gain-overflow", ["benchmark", "--smc-gain", "1e308"], "--smc-gain"),
        (
            "pd-smc-gain-overflow",
            ["benchmark", "--pd-smc-gain", "1e308"],
            "--pd-smc-gain",
        ),
        ("mc-duration-overflow", [*mc, "--duration", "1e308"], "--duration"),
        (
            "mc-period-beyond-run",
            [*mc, "--control-period", "1e308"],
            "--control-period",
        ),
        ("mc-initial-error", [*mc, "--initial-error", "1e308"], "--initial-error"),
        ("mc-payload-overflow", [*mc, "--payload", "1e308"], "--payload"),
        ("mc-disturbance-overflow", [*mc, "--disturbance", "1e308"], "--disturbance"),
        ("mc-noise-overflow", [*mc, "--noise", "1e308"], "--noise"),
        ("runs-huge", ["montecarlo", "--runs", str(10**12), *out], "--runs"),
        ("workers-huge", [*mc, "--workers", "100000"], "--workers"),
        (
            "scheduler-timeout-huge",
            [*mc, "--scheduler-timeout", "1e308"],
            "--scheduler-timeout",
        ),
        # outputs: never the same file twice, never an empty path
        ("mc-plot-is-out", [*mc, "--plot", str(root / "mc.csv")], "--plot"),
        (
            "mc-plot-links-to-out",
            [*replace, "--plot", str(root / "table.png")],
            "--plot",
        ),
        ("mc-plot-suffix", [*mc, "--plot", str(root / "plot.pdf")], "--plot"),
        ("mc-plot-exists", [*mc, "--plot", str(root / "old.png")], "--plot"),
        ("mc-plot-empty", [*mc, "--plot", ""], "--plot"),
        ("out-empty", ["montecarlo", "--runs", "2", "--out", ""], "--out"),
        ("plot-empty", ["benchmark", "--plot", ""], "--plot"),
        ("json-empty", ["benchmark", "--json", ""], "--json"),
        ("readings-json-empty", ["readings", "--json", ""], "--json"),
        ("urdf-empty", ["urdf", ""], "PATH"),
        ("json-is-plot", ["benchmark", "--json", same, "--plot", same], "--plot"),
        (
            "plot-of-refused-run",
            ["benchmark", "--plot", str(root / "figures"), "--duration", "1e-6"],
            "--duration",
        ),
        # a table --resume cannot read
        (
            "resume-not-parquet",
            [*resume, str(root / "text.parquet")],
            "--out",
        ),
        (
            "resume-not-text",
            [*resume, str(root / "binary.csv")],
            "--out",
        ),
        (
            "resume-other-table",
            [*resume, existing],
            "--overwrite",
        ),
        # a delay as long as the run
        ("delay-whole-run", ["benchmark", "--delay", whole_run], "--delay"),
        (
            "delay-beyond-run",
            ["benchmark", "--delay", str(10**30), "--duration", "0.01"],
            "--delay",
        ),
        ("mc-delay-whole-run", [*mc, "--delay", whole_run], "--delay"),
        # negative numbers in scientific notation reach their validator
        (
            "period-negative-exponent",
            ["benchmark", "--control-period", "-1e-4"],
            "--control-period",
        ),
        (
            "physics-step-negative-exponent",
            ["benchmark", "--physics-step", "-2.5E-5"],
            "--physics-step",
        ),
        ("duration-minus-inf", ["benchmark", "--duration", "-inf"], "--duration"),
        ("payload-negative-exponent", [*mc, "--payload", "-1e-3"], "--payload"),
    ]


@pytest.fixture(scope="module")
def refusals(workspace):
    """Every bad input run at once (each is a separate process)."""

    def timed(argv):
        start = time.monotonic()
        result = run(argv)
        return result, time.monotonic() - start

    cases = bad_inputs(workspace)
    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(timed, [argv for _, argv, _ in cases]))
    return {case: result for (case, _, _), result in zip(cases, results)}


CASES = [case for case, _, _ in bad_inputs(Path("/x"))]


def test_battery_is_large():
    assert len(CASES) >= 25


@pytest.mark.parametrize("case", CASES)
def test_bad_input_is_one_line_naming_the_option_and_exit_2(case, workspace, refusals):
    option = {c: o for c, _, o in bad_inputs(workspace)}[case]
    result, seconds = refusals[case]
    lines = result.stderr.splitlines()
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("robust-ctrl: error: ")
    assert option in lines[0]
    # the option's own validator answered, not argparse taking -1e-4 for a flag
    assert "expected one argument" not in lines[0]
    # the command line's wording only, not the library's "overwrite=True"
    assert "=True" not in lines[0]
    assert result.stdout == ""
    assert seconds < QUICK


def test_refused_campaign_leaves_an_existing_table_untouched(workspace, refusals):
    assert refusals["out-exists"][0].returncode == 2
    assert (workspace / "existing.csv").read_text() == "draw,controller\n0,pd\n"
    assert not (workspace / "mc.csv").exists()


def test_refused_commands_leave_no_output_behind(workspace, refusals):
    for case in ("json-is-plot", "plot-of-refused-run", "mc-plot-exists"):
        assert refusals[case][0].returncode == 2
    assert not (workspace / "same.json").exists()
    assert not (workspace / "figures").exists()
    assert (workspace / "old.png").read_bytes() == b"an earlier figure"
    assert (workspace / "text.parquet").read_text() == "draw,controller\n0,pd\n"
    assert (workspace / "binary.csv").read_bytes() == b"\xff\xfe\x00\x01"


def test_refused_scheduler_connection_says_so_at_once(tmp_path):
    # a port just released: nothing listens there, so connecting is refused
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    argv = ["montecarlo", "--runs", "1", "--out", str(tmp_path / "mc.csv")]
    argv += ["--scheduler", f"tcp://127.0.0.1:{port}", "--scheduler-timeout", "60"]
    start = time.monotonic()
    result = run(argv, timeout=120)
    seconds = time.monotonic() - start
    assert result.returncode == 2
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("robust-ctrl: error: --scheduler")
    assert "connection refused" in lines[0]
    # not retried until the timeout (60 s) runs out
    assert seconds < QUICK
    assert not (tmp_path / "mc.csv").exists()


def test_largest_accepted_values_run(tmp_path):
    gains = ["--smc-gain", "1e6", "--pd-smc-gain", "1e6"]
    argv = ["benchmark", *gains, "--controllers", "smc_sgn", "pd_smc"]
    result = run([*argv, "--duration", "0.002", "--no-check-period"])
    assert result.returncode == 0, result.stderr
    out = tmp_path / "mc.csv"
    drawn = ["--payload", "1000", "--disturbance", "1e4"]
    drawn += ["--noise", "3.14159", "--initial-error", "3.14159"]
    argv = ["montecarlo", "--runs", "2", "--workers", "1", "--out", str(out)]
    result = run([*argv, *drawn, "--duration", "0.002", "--controllers", "pd"])
    assert result.returncode == 0, result.stderr
    with out.open(newline="") as handle:
        statuses = [row["status"] for row in csv.DictReader(handle)]
    # every draw was simulated: it finished or diverged, no run raised
    assert len(statuses) == 2 and set(statuses) <= {"ok", "diverged"}


def test_plot_folder_is_made_when_the_benchmark_succeeds(tmp_path):
    folder = tmp_path / "new" / "figures"
    argv = ["benchmark", "--duration", "0.002", "--controllers", "pd"]
    result = run([*argv, "--plot", str(folder)])
    assert result.returncode == 0, result.stderr
    assert (folder / "fig7_iae.png").stat().st_size > 1000


def test_montecarlo_help_states_the_limits():
    result = run(["montecarlo", "--help"])
    text = " ".join(result.stdout.split())
    assert f"<= {4 * (os.cpu_count() or 1)}" in text
    assert "unless --overwrite" in text


@pytest.mark.parametrize(
    ("module", "argv", "option", "extra"),
    [
        ("matplotlib", ["benchmark", "--plot", "{root}/figures"], "--plot", "plots"),
        (
            "distributed",
            [
                "montecarlo",
                "--runs",
                "1",
                "--out",
                "{root}/d.csv",
                "--scheduler",
                "tcp://127.0.0.1:8786",
            ],
            "--scheduler",
            "dask",
        ),
    ],
)
def test_missing_extra_is_one_line_naming_its_install(
    module, argv, option, extra, tmp_path
):
    # the process runs without the module: find_spec sees None in sys.modules
    code = (
        f"import sys; sys.modules[{module!r}] = None; "
        "from robust_ctrl.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    args = [a.format(root=tmp_path) for a in argv]
    result = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 2
    assert result.stderr.splitlines() == [
        f"robust-ctrl: error: {option} needs {module}: "
        f"pip install 'robust_ctrl[{extra}]'"
    ]


def test_version_is_the_installed_one():
    result = run(["--version"])
    assert result.returncode == 0
    assert result.stdout.split() == [
        "robust-ctrl",
        importlib.metadata.version("robust_ctrl"),
    ]


def test_every_option_states_its_default_or_is_a_switch():
    _, commands = build_parser()
    for name, parser in commands.items():
        assert parser.description and len(parser.description) > 60, name
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, (name, action.dest)
            switch = action.nargs == 0
            stated = "default" in action.help or "required" in action.help
            assert switch or stated or not action.option_strings, (name, action.dest)


def test_help_of_each_command_exits_0():
    for command in ("benchmark", "montecarlo", "urdf"):
        result = run([command, "--help"])
        assert result.returncode == 0 and "usage: robust-ctrl" in result.stdout


def cpu_seconds(pid):
    """User + system CPU time of a process so far, in s (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def interruptible(command, **options):
    """``subprocess.Popen(command)`` whose SIGINT acts, as a terminal's child's does.

    A suite started in the background (``cmd &`` in a script, as CI may
    start it) ignores SIGINT, and a child inherits an ignored signal: Python
    then installs no KeyboardInterrupt handler and Ctrl-C does nothing.
    """
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen(command, **options)
    finally:
        signal.signal(signal.SIGINT, previous)


def test_ctrl_c_exits_130_with_one_line():
    process = interruptible(
        # a run far longer than the 2.5 s of CPU the signal waits for (its
        # metrics only: a full log of 3000 s is past MAX_LOG_BYTES)
        [
            *SCRIPT,
            "benchmark",
            "--duration",
            "3000",
            "--record",
            "metrics",
            "--controllers",
            "pd",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # imports take about 1 s of CPU; after 2.5 s of it the run is under way,
    # however loaded the machine
    deadline = time.monotonic() + 60.0
    while cpu_seconds(process.pid) < 2.5 and time.monotonic() < deadline:
        time.sleep(0.1)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130
    assert err.splitlines() == ["robust-ctrl: interrupted"]


def test_ctrl_c_acts_within_two_seconds_inside_a_long_compiled_chunk(tmp_path):
    # ten UR5 laws at a 1e-5 s physics step: one chunk of 4096 control
    # instants takes about 10 s here, so a loop that handed back to Python
    # only between chunks would take seconds to see the signal
    process = interruptible(
        [
            *SCRIPT,
            "track",
            "--robot",
            "ur5",
            "--armature",
            "0.05",
            "--duration",
            "60",
            "--physics-step",
            "1e-5",
        ],
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    # the design and set-up take about 1 s of CPU; at 3 s the loop runs
    deadline = time.monotonic() + 120.0
    while cpu_seconds(process.pid) < 3.0 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert process.poll() is None, process.stderr.read()
    sent = time.monotonic()
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    waited = time.monotonic() - sent
    assert process.returncode == 130, err
    assert err.splitlines()[-1] == "robust-ctrl: interrupted"
    # the loop hands back every 0.05 s of wall time; 2 s allows a busy machine
    assert waited < 2.0, waited


def on_a_terminal(argv):
    """Run with stderr on a pseudo-terminal; (exit status, what stderr showed)."""
    main, child = pty.openpty()
    # a fresh pty is 0 columns wide, and tqdm draws nothing in 0 columns
    fcntl.ioctl(child, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    try:
        result = subprocess.run(
            [*SCRIPT, *argv], stdout=subprocess.DEVNULL, stderr=child, timeout=60
        )
        os.close(child)
        child = -1
        shown = b""
        # a pty's reader gets EIO, not EOF, once the writer is gone
        while True:
            try:
                chunk = os.read(main, 4096)
            except OSError:
                break
            if not chunk:
                break
            shown += chunk
    finally:
        os.close(main)
        if child >= 0:
            os.close(child)
    return result.returncode, shown.decode(errors="replace")


def test_progress_bar_only_on_a_terminal():
    argv = ["benchmark", "--duration", "0.01", "--controllers", "pd", "smc_sat"]
    piped = run(argv)
    assert piped.returncode == 0 and piped.stderr == ""
    status, shown = on_a_terminal(argv)
    assert status == 0 and "benchmark" in shown and "2/2" in shown
    status, shown = on_a_terminal([*argv, "--no-progress"])
    assert status == 0 and shown == ""


def test_readings_show_a_progress_bar_on_a_terminal():
    argv = ["readings", "--duration", "0.01", "--readings", "default", "smc_sat"]
    status, shown = on_a_terminal(argv)
    assert status == 0 and "readings" in shown and "2/2" in shown
    status, shown = on_a_terminal([*argv, "--no-progress"])
    assert status == 0 and shown == ""


def test_benchmark_plot_refuses_existing_figures_unless_overwrite(tmp_path):
    folder = tmp_path / "figures"
    folder.mkdir()
    (folder / "fig4_link2.png").write_bytes(b"an earlier figure")
    argv = ["benchmark", "--duration", "0.002", "--controllers", "pd"]
    argv += ["--plot", str(folder)]
    start = time.monotonic()
    refused = run(argv)
    assert refused.returncode == 2 and refused.stdout == ""  # nothing ran
    assert time.monotonic() - start < QUICK
    lines = refused.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("robust-ctrl: error: --plot: ")
    assert "fig4_link2.png" in lines[0] and "--overwrite" in lines[0]
    assert (folder / "fig4_link2.png").read_bytes() == b"an earlier figure"
    assert not (folder / "fig7_iae.png").exists()
    replaced = run([*argv, "--overwrite"])
    assert replaced.returncode == 0, replaced.stderr
    assert (folder / "fig4_link2.png").read_bytes()[:4] == b"\x89PNG"


def test_campaign_resumes_and_overwrites_through_the_script(tmp_path):
    out = tmp_path / "mc.csv"
    argv = ["montecarlo", "--duration", "0.01", "--controllers", "pd"]
    argv += ["--workers", "1", "--out", str(out)]
    assert run([*argv, "--runs", "1"]).returncode == 0
    first = out.read_text().splitlines()
    assert len(first) == 2
    assert run([*argv, "--runs", "2", "--resume"]).returncode == 0
    resumed = out.read_text().splitlines()
    # the stored draw is kept as it was, the missing one is added
    assert resumed[:2] == first and len(resumed) == 3
    assert run([*argv, "--runs", "1", "--overwrite"]).returncode == 0
    assert out.read_text().splitlines() == first
