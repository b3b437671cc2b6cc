"""Outputs are checked untouched, written whole or not at all, never clobbering.

Every file the toolkit writes is tried on real paths: symbolic links, FIFOs
(read by a real thread, or by no one), device nodes, read-only and full file
systems (real tmpfs mounts when this process may mount, as root in a
container) and a real RLIMIT_FSIZE in a subprocess.
What each writer wrote is read back through an independent path (the link's
target, the FIFO's reader, json / csv / numpy readers).
"""

import csv
import io
import json
import os
import select
import stat
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

from robust_ctrl.campaign.montecarlo import run_campaign
from robust_ctrl.cli.main import main
from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.errors import ConfigurationError, OutputFull
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.outputs import (
    atomic_write,
    check_output_file,
    check_output_folder,
    require,
)
from robust_ctrl.paper.scenario import PaperScenario


def test_checking_a_file_leaves_an_existing_one_untouched(tmp_path):
    table = tmp_path / "campaign.csv"
    table.write_text("draw,iae\n0,1.5\n")
    before = table.stat()
    assert check_output_file(table, "--out") == table
    after = table.stat()
    assert table.read_text() == "draw,iae\n0,1.5\n"
    assert (after.st_size, after.st_mtime_ns) == (before.st_size, before.st_mtime_ns)
    # and the probe it wrote in the folder is gone
    assert sorted(p.name for p in tmp_path.iterdir()) == ["campaign.csv"]


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: d, "is a folder, not a file"),
        (lambda d: d / "missing" / "out.json", "does not exist"),
        (lambda d: d / "file.txt" / "out.json", "does not exist"),
    ],
)
def test_a_file_that_cannot_be_written_is_named_with_its_option(
    tmp_path, make, message
):
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(ConfigurationError, match=f"--json: .*{message}"):
        check_output_file(make(tmp_path), "--json")


def test_a_folder_is_created_and_a_file_in_its_place_refused(tmp_path):
    created = check_output_folder(tmp_path / "a" / "b", "--plot")
    assert created.is_dir()
    (tmp_path / "taken").write_text("x")
    with pytest.raises(ConfigurationError, match="--plot: cannot write in"):
        check_output_folder(tmp_path / "taken", "--plot")


def test_a_missing_extra_names_what_to_install():
    require("json", "plots", "--plot")
    with pytest.raises(
        ConfigurationError,
        match=r"--plot needs no_such_module_x: pip install 'robust_ctrl\[plots\]'",
    ):
        require("no_such_module_x", "plots", "--plot")


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "result.json"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_write(target) as handle:
        handle.write("half of the new")
        raise RuntimeError("the work failed mid-write")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]


def test_a_written_file_keeps_the_mode_of_the_one_it_replaces(tmp_path):
    target = tmp_path / "result.json"
    with atomic_write(target) as handle:
        handle.write("first")
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask
    target.chmod(0o640)
    with atomic_write(target) as handle:
        handle.write("second")
    assert target.read_text() == "second"
    assert target.stat().st_mode & 0o777 == 0o640


# --- never clobber: links, FIFOs, devices, full disks --------------------


def _mount_tmpfs(folder, options):
    """A real tmpfs at ``folder`` (a test's own folder), or skip."""
    folder.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)],
        capture_output=True,
        check=False,
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    return folder


@pytest.fixture
def read_only(tmp_path):
    """A folder nobody, root included, can write in."""
    if os.geteuid() != 0:
        folder = tmp_path / "read-only"
        folder.mkdir()
        folder.chmod(0o555)
        yield folder
        folder.chmod(0o755)
        return
    folder = _mount_tmpfs(tmp_path / "read-only", "ro,size=64k")
    yield folder
    subprocess.run(["umount", str(folder)], check=True)


@pytest.fixture
def tiny_disk(tmp_path):
    """A real file system of 16 kB."""
    if os.geteuid() != 0:
        pytest.skip("mounting a small file system needs root")
    folder = _mount_tmpfs(tmp_path / "tiny", "size=16k")
    yield folder
    subprocess.run(["umount", str(folder)], check=True)


class Reader(threading.Thread):
    """Reads a FIFO to its end, as another process would.

    Its end is open (without blocking) before ``with`` returns, so a writer
    finds a reader; it then waits for the writer and reads all it writes.
    """

    def __init__(self, fifo):
        super().__init__(daemon=True)
        self.fifo, self.data = fifo, b""
        self.fd = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)

    def run(self):
        # a FIFO reports neither data nor a hang-up before its first writer
        poller = select.poll()
        poller.register(self.fd, select.POLLIN)
        poller.poll()
        os.set_blocking(self.fd, True)
        chunks = []
        while chunk := os.read(self.fd, 65536):
            chunks.append(chunk)
        os.close(self.fd)
        self.data = b"".join(chunks)

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.join(10.0)
        assert not self.is_alive()


# --- the writer itself ------------------------------------------------------


def test_a_setuid_file_is_replaced_with_ordinary_permissions(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")
    target.chmod(0o6755)
    with atomic_write(target) as handle:
        handle.write("new")
    assert target.read_text() == "new"
    assert stat.S_IMODE(target.stat().st_mode) == 0o755


def test_a_symlink_is_kept_and_its_target_written(tmp_path):
    real = tmp_path / "real.txt"
    real.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    with atomic_write(link) as handle:
        handle.write("new")
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text() == "new" and stat.S_ISREG(real.lstat().st_mode)


def test_a_fifo_is_written_in_place_and_one_without_reader_refused(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with Reader(fifo) as reader:
        with atomic_write(fifo, "wb") as handle:
            handle.write(b"through the pipe")
    assert reader.data == b"through the pipe"
    start = time.monotonic()
    with pytest.raises(ConfigurationError, match="FIFO that no process reads"):
        with atomic_write(fifo) as handle:
            handle.write("lost")
    assert time.monotonic() - start < 1.0
    assert stat.S_ISFIFO(fifo.lstat().st_mode)


def test_a_device_is_written_in_place_and_a_full_one_says_so(tmp_path):
    # private copies of /dev/null (1, 3) and /dev/full (1, 7): a wrong
    # writer would replace these, not the system's
    null, full = tmp_path / "null", tmp_path / "full"
    try:
        os.mknod(null, stat.S_IFCHR | 0o666, os.makedev(1, 3))
        os.mknod(full, stat.S_IFCHR | 0o666, os.makedev(1, 7))
    except PermissionError:
        pytest.skip("cannot make device nodes here")
    with atomic_write(null) as handle:
        handle.write("discarded")
    assert stat.S_ISCHR(null.lstat().st_mode)
    with pytest.raises(OutputFull, match=r"full'.*No space left") as caught:
        with atomic_write(full) as handle:
            handle.write("x" * 100_000)
    assert caught.value.path == str(full)
    assert stat.S_ISCHR(full.lstat().st_mode)
    assert not [p for p in tmp_path.iterdir() if p.name not in ("null", "full")]


def test_a_name_too_long_for_a_named_sibling_is_written(tmp_path):
    target = tmp_path / ("n" * 250 + ".json")
    with atomic_write(target) as handle:
        handle.write("{}")
    assert json.loads(target.read_text()) == {}
    assert list(tmp_path.iterdir()) == [target]


def test_a_size_limit_is_a_typed_error_that_keeps_the_file(tmp_path):
    target = tmp_path / "big.bin"
    target.write_bytes(b"kept")
    script = textwrap.dedent(
        """
        import resource, sys
        from robust_ctrl.errors import OutputFull
        from robust_ctrl.outputs import atomic_write
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
        try:
            with atomic_write(sys.argv[1], "wb") as handle:
                handle.write(bytes(100_000))
        except OutputFull as error:
            print(error)
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script, str(target)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    assert f"cannot write {str(target)!r}: File too large" in done.stdout
    assert "the file there was kept as it was" in done.stdout
    assert target.read_bytes() == b"kept"
    assert list(tmp_path.iterdir()) == [target]


# --- every output the toolkit writes ---------------------------------------


def _json_of(data):
    return json.loads(data)


def _csv_of(data):
    return list(csv.DictReader(io.StringIO(data.decode())))


def _urdf_of(data):
    assert data.startswith(b"<?xml") and b"</robot>" in data
    return data


CLI_OUTPUTS = {
    "benchmark --json": (
        lambda path: [
            *("benchmark", "--duration", "0.05", "--controllers", "pd"),
            *("--no-progress", "--json", str(path)),
        ],
        _json_of,
    ),
    "readings --json": (
        lambda path: [
            *("readings", "--readings", "default", "--duration", "0.05"),
            *("--json", str(path)),
        ],
        _json_of,
    ),
    "montecarlo --out": (
        lambda path: [
            *("montecarlo", "--runs", "1", "--duration", "0.05"),
            *("--controllers", "pd", "--workers", "1", "--no-progress"),
            *("--out", str(path), "--overwrite"),
        ],
        _csv_of,
    ),
    "urdf": (lambda path: ["urdf", str(path)], _urdf_of),
}


def _name(option):
    return "out.csv" if "montecarlo" in option else "out.json"


@pytest.mark.parametrize("option", CLI_OUTPUTS)
def test_each_cli_output_through_a_symlink_writes_its_target(option, tmp_path):
    argv, parse = CLI_OUTPUTS[option]
    real = tmp_path / "elsewhere" / _name(option)
    real.parent.mkdir()
    real.write_text("old")
    link = tmp_path / _name(option)
    link.symlink_to(real)
    assert main(argv(link)) == 0
    assert link.is_symlink() and os.readlink(link) == str(real)
    parse(real.read_bytes())


@pytest.mark.parametrize("option", CLI_OUTPUTS)
def test_each_cli_output_to_a_fifo_reaches_its_reader(option, tmp_path, capsys):
    argv, parse = CLI_OUTPUTS[option]
    fifo = tmp_path / _name(option)
    os.mkfifo(fifo)
    with Reader(fifo) as reader:
        assert main(argv(fifo)) == 0
    parse(reader.data)
    assert stat.S_ISFIFO(fifo.lstat().st_mode)
    capsys.readouterr()
    # no reader: one line naming the option, exit 2, the FIFO left alone
    assert main(argv(fifo)) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "FIFO that no process reads" in err
    flag = option.split()[-1] if option != "urdf" else "PATH"
    assert err.startswith(f"robust-ctrl: error: {flag}")
    assert stat.S_ISFIFO(fifo.lstat().st_mode)


@pytest.mark.parametrize("option", CLI_OUTPUTS)
def test_each_cli_output_in_a_read_only_folder_is_refused(option, read_only, capsys):
    argv, _ = CLI_OUTPUTS[option]
    start = time.monotonic()
    assert main(argv(read_only / _name(option))) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(read_only) in err
    # refused before any run
    assert time.monotonic() - start < 1.0
    assert not list(read_only.iterdir())


def test_json_to_stdout_sends_the_report_to_stderr(capsys):
    for argv in (
        ["benchmark", "--duration", "0.05", "--controllers", "pd", "--no-progress"],
        ["readings", "--readings", "default", "--duration", "0.05"],
    ):
        assert main([*argv, "--json", "-"]) == 0
        out, err = capsys.readouterr()
        assert isinstance(json.loads(out), dict), argv[0]
        assert "Conditions" in err or "Readings" in err
        assert not os.path.exists("-")


def test_a_campaign_table_to_stdout_is_refused(capsys):
    argv = ["montecarlo", "--runs", "1", "--out", "-"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("robust-ctrl: error: --out: a campaign table cannot go")
    assert len(err.splitlines()) == 1


@pytest.fixture(scope="module")
def short_log():
    problem = PaperScenario(duration=0.01).problem()
    return problem.run("pd")


def test_a_log_saved_through_a_symlink_a_fifo_or_a_read_only_folder(
    short_log, tmp_path, read_only
):
    real = tmp_path / "real.npz"
    real.write_bytes(b"old")
    link = tmp_path / "link.npz"
    link.symlink_to(real)
    short_log.save(link)
    assert link.is_symlink()
    assert np.array_equal(SimulationLog.load(real).t, short_log.t)
    fifo = tmp_path / "pipe.npz"
    os.mkfifo(fifo)
    with Reader(fifo) as reader:
        short_log.save(fifo)
    copy = tmp_path / "copy.npz"
    copy.write_bytes(reader.data)
    assert np.array_equal(SimulationLog.load(copy).tau, short_log.tau)
    with pytest.raises(ConfigurationError, match="FIFO that no process reads"):
        short_log.save(fifo)
    with pytest.raises(
        ConfigurationError, match=r"cannot write in .*(Read-only|Permission denied)"
    ):
        short_log.save(read_only / "run.npz")
    assert not list(read_only.iterdir())


def test_a_full_disk_during_a_campaign_names_the_kept_rows_and_resume(tiny_disk):
    base = PaperScenario(duration=0.05).problem()
    out = tiny_disk / "mc.csv"
    with pytest.raises(OutputFull) as caught:
        run_campaign(
            base, UncertaintyDistribution(), ("pd",), 40, seed=1, workers=1, out=out
        )
    message = str(caught.value)
    assert "No space left on device" in message
    assert f"kept in {str(out) + '.partial.csv'!r}" in message
    assert "resume=True (--resume) continues" in message
    assert not out.exists()
    assert (tiny_disk / "mc.csv.partial.csv").exists()


CAMPAIGN = textwrap.dedent(
    """
    import sys
    from robust_ctrl.campaign.montecarlo import UncertaintyDistribution, run_campaign
    from robust_ctrl.paper import PaperScenario

    run_campaign(
        PaperScenario(duration=0.2).problem(),
        UncertaintyDistribution(),
        ("pd",),
        200,
        seed=1,
        workers=1,
        out=sys.argv[1],
    )
    """
)


def test_a_running_campaigns_table_cannot_be_overwritten_or_resumed(tmp_path, capsys):
    out = tmp_path / "mc.csv"
    sidecar = tmp_path / "mc.csv.partial.csv"
    running = subprocess.Popen(
        [sys.executable, "-c", CAMPAIGN, str(out)], start_new_session=True
    )
    try:
        deadline = time.monotonic() + 60.0
        while not sidecar.exists() or len(sidecar.read_text().splitlines()) < 2:
            assert running.poll() is None, "the campaign ended before a row"
            assert time.monotonic() < deadline, "no row within 60 s"
            time.sleep(0.02)
        base = PaperScenario(duration=0.2).problem()
        for mode in ({"overwrite": True}, {"resume": True}):
            with pytest.raises(ConfigurationError, match="being written by another"):
                run_campaign(
                    base,
                    UncertaintyDistribution(),
                    ("pd",),
                    200,
                    seed=1,
                    out=out,
                    **mode,
                )
        # and the command line: one line naming --out, exit 2
        for mode in ("--overwrite", "--resume"):
            argv = ["montecarlo", "--runs", "200", "--controllers", "pd"]
            assert main([*argv, "--out", str(out), mode]) == 2
            err = capsys.readouterr().err.strip()
            assert len(err.splitlines()) == 1
            assert err.startswith("robust-ctrl: error: --out: ")
            assert "being written by another campaign" in err
        assert running.poll() is None
    finally:
        running.kill()
        running.wait()
    # its lock went with it: the table can be overwritten now
    again = run_campaign(
        PaperScenario(duration=0.2).problem(),
        UncertaintyDistribution(),
        ("pd",),
        1,
        seed=1,
        workers=1,
        out=out,
        overwrite=True,
    )
    assert len(again.rows) == 1
    assert not (tmp_path / "mc.csv.lock").exists()


def test_an_html_replay_saved_through_a_symlink_and_a_fifo(short_log, tmp_path):
    meshcat = pytest.importorskip("meshcat")
    from robust_ctrl.visualization.meshcat import replay_runs
    from robust_ctrl.visualization.meshcat_server import MeshcatServer

    robot = PaperScenario().problem().nominal
    with MeshcatServer() as server:
        viewer = meshcat.Visualizer(zmq_url=server.zmq_url)
        scene = replay_runs(viewer, robot, {"PD": short_log})
        real = tmp_path / "real.html"
        real.write_text("old")
        link = tmp_path / "replay.html"
        link.symlink_to(real)
        scene.save_html(link)
        fifo = tmp_path / "pipe.html"
        os.mkfifo(fifo)
        with Reader(fifo) as reader:
            scene.save_html(fifo)
        with pytest.raises(ConfigurationError, match="FIFO that no process reads"):
            scene.save_html(fifo)
        # the page asks the server for the scene: while it runs
        page = scene.static_html()
    assert link.is_symlink()
    assert real.read_text() == reader.data.decode() == page
    assert stat.S_ISFIFO(fifo.lstat().st_mode)
