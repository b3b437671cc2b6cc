"""Campaigns under real faults: killed workers, SIGTERM, interrupted outputs.

Every fault here is real: workers are SIGKILLed with os.kill, the campaign
process gets a real SIGTERM, Dask talks to real sockets. The reference each
faulted table is checked against is an undisturbed campaign of the same
seed (draws are a prefix: the first k draws of a longer campaign are the
draws of a k-run one).
"""

import csv
import json
import multiprocessing
import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import dying_draws
import pytest
from conftest import dask_processes

from robust_ctrl.campaign.montecarlo import read_campaign, run_campaign
from robust_ctrl.campaign.pool import run_draws
from robust_ctrl.campaign.scheduler import connect_scheduler, parse_scheduler_address
from robust_ctrl.campaign.table import CONDITION_COLUMNS
from robust_ctrl.engine.options import DEFAULT_PERIOD
from robust_ctrl.errors import CampaignIncomplete, ConfigurationError
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.paper.scenario import PaperScenario

CONTROLLERS = ("smc_sat", "pd")
DISTRIBUTION = UncertaintyDistribution(disturbance=1.0, initial_error=0.01)
SEED = 7
RUNS = 4
#: Draws of the undisturbed campaign: a few more than RUNS, for the faults
#: that need draws waiting while others run.
STRAIGHT_RUNS = 6


@pytest.fixture(scope="module")
def base():
    return PaperScenario(duration=0.2).problem()


@pytest.fixture(scope="module")
def straight(base):
    """The undisturbed campaign every faulted one is compared with."""
    return run_campaign(
        base, DISTRIBUTION, CONTROLLERS, STRAIGHT_RUNS, seed=SEED, workers=2
    )


def _rows_of(result, draws):
    return [r for r in result.rows if r["draw"] in draws]


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _children(parent):
    """Live child processes of ``parent`` that run its own program (forked)."""
    with open(f"/proc/{parent}/cmdline", "rb") as handle:
        program = handle.read()
    found = set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as handle:
                fields = handle.read().rsplit(")", 1)[1].split()
            with open(f"/proc/{entry}/cmdline", "rb") as handle:
                cmdline = handle.read()
        except OSError:
            continue
        if int(fields[1]) == parent and fields[0] != "Z" and cmdline == program:
            found.add(int(entry))
    return found


def _group(pgid):
    """Live processes of process group ``pgid``."""
    members = set()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as handle:
                    fields = handle.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] != "Z":
                members.add(int(entry))
    return members


def _cpu_ticks(pid):
    """CPU time ``pid`` has used (user + system), in clock ticks; 0 once gone."""
    try:
        with open(f"/proc/{pid}/stat") as handle:
            fields = handle.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0
    return int(fields[11]) + int(fields[12])


#: CPU a worker must spend after a result before it counts as inside its
#: next draw, in clock ticks: 0.04 s at 100 Hz, under a third of a draw (about
#: 0.13 s of CPU on the compiled engine: 8 draws on one worker took 1.05 s).
#: Two workers started together must both pass it before either draw ends.
IN_A_DRAW = 4


class Killer(threading.Thread):
    """SIGKILLs workers of this process while they are inside a draw.

    Armed by the campaign's ``arm_after``-th result, it kills ``count``
    workers, each once it has spent :data:`IN_A_DRAW` ticks of CPU since
    the arming (a worker idle between draws spends none). With
    ``together``, it waits until two workers are inside draws at once and
    kills the one that spent least (so the other's draw is taken down with
    the pool). ``before`` collects the draws whose rows came before the
    first kill, ``seen_after`` the workers alive at the results after it.
    """

    def __init__(self, count=1, arm_after=1, together=False):
        super().__init__(daemon=True)
        self.count, self.arm_after, self.together = count, arm_after, together
        self.results, self.killed, self.before = 0, [], set()
        self.armed, self.finished = threading.Event(), threading.Event()
        self.baseline, self.seen_after = {}, set()

    def on_result(self, rows):
        self.results += 1
        if self.killed:
            self.seen_after.update(_children(os.getpid()))
        else:
            self.before.update(r["draw"] for r in rows)
        if self.results == self.arm_after:
            self.baseline = {p: _cpu_ticks(p) for p in _children(os.getpid())}
            self.armed.set()

    def run(self):
        self.armed.wait()
        while len(self.killed) < self.count and not self.finished.is_set():
            spent = {
                pid: _cpu_ticks(pid) - self.baseline.get(pid, 0)
                for pid in _children(os.getpid()) - set(self.killed)
            }
            busy = {pid: t for pid, t in spent.items() if t >= IN_A_DRAW}
            if busy and (not self.together or len(busy) >= 2):
                victim = min(busy, key=busy.get)
                os.kill(victim, signal.SIGKILL)
                self.killed.append(victim)
            time.sleep(0.005)

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.finished.set()
        self.armed.set()  # a campaign that failed early never armed it
        self.join()


def test_a_killed_worker_makes_its_draw_failed_rows(base, straight):
    # one worker: after draw 0, the next draw it spends CPU on is draw 1
    with Killer() as killer:
        result = run_campaign(
            base,
            DISTRIBUTION,
            CONTROLLERS,
            RUNS,
            seed=SEED,
            workers=1,
            task_size=1,
            on_result=killer.on_result,
        )
    assert len(killer.killed) == 1 and not _alive(killer.killed[0])
    assert [(r["draw"], r["controller"]) for r in result.rows] == [
        (d, c) for d in range(RUNS) for c in CONTROLLERS
    ]
    failed = result.failures()
    assert [r["draw"] for r in failed] == [1] * len(CONTROLLERS)
    assert all(r["status"] == "failed" for r in failed)
    assert all(r["message"] == "worker died: signal 9" for r in failed)
    assert all(r["iae_1"] is None for r in failed)
    # the failed draw's rows still say what was drawn
    assert [r["mass_1"] for r in failed] == [
        r["mass_1"] for r in _rows_of(straight, {1})
    ]
    # the later draws ran on a fresh pool, as if nothing had happened
    assert killer.seen_after and killer.killed[0] not in killer.seen_after
    assert _rows_of(result, {0, 2, 3}) == _rows_of(straight, {0, 2, 3})


def test_a_killed_worker_costs_its_whole_task(base, straight):
    # tasks of two draws on one worker: {0, 1} arrive, then the worker is
    # killed inside {2, 3}, whose draws are all failed rows
    with Killer(arm_after=2) as killer:
        result = run_campaign(
            base,
            DISTRIBUTION,
            CONTROLLERS,
            RUNS,
            seed=SEED,
            workers=1,
            task_size=2,
            on_result=killer.on_result,
        )
    assert len(killer.killed) == 1 and killer.before == {0, 1}
    failed = result.failures()
    assert [r["draw"] for r in failed] == [2] * len(CONTROLLERS) + [3] * len(
        CONTROLLERS
    )
    assert all(r["message"] == "worker died: signal 9" for r in failed)
    assert _rows_of(result, {0, 1}) == _rows_of(straight, {0, 1})


def test_draws_a_broken_pool_took_down_run_again(base, straight):
    # two workers, inside draws 2 and 3 (draws 4 and 5 wait) when one is
    # killed: its draw is failed rows; the other was only taken down with
    # the pool, and runs again on a fresh one (on a loaded machine the
    # first pair both inside their draws may be a later one)
    with Killer(arm_after=2, together=True) as killer:
        result = run_campaign(
            base,
            DISTRIBUTION,
            CONTROLLERS,
            STRAIGHT_RUNS,
            seed=SEED,
            workers=2,
            task_size=1,
            on_result=killer.on_result,
        )
    assert len(killer.killed) == 1
    failed = result.failures()
    (lost,) = {r["draw"] for r in failed}
    assert {0, 1} <= killer.before and lost not in killer.before
    assert all(r["message"] == "worker died: signal 9" for r in failed)
    assert killer.seen_after and not killer.seen_after & set(killer.killed)
    others = set(range(STRAIGHT_RUNS)) - {lost}
    assert _rows_of(result, others) == _rows_of(straight, others)


def test_with_a_retry_a_killed_worker_costs_no_draw(base, straight):
    with Killer(together=True) as killer:
        result = run_campaign(
            base,
            DISTRIBUTION,
            CONTROLLERS,
            RUNS,
            seed=SEED,
            workers=2,
            worker_retries=1,
            task_size=1,
            on_result=killer.on_result,
        )
    assert len(killer.killed) == 1 and not _alive(killer.killed[0])
    # the pool was replaced (new workers) and every draw ran to the end: the
    # killed one and the one its pool took down were run again
    assert killer.seen_after and killer.killed[0] not in killer.seen_after
    assert result.rows == _rows_of(straight, range(RUNS))


def test_a_draw_that_kills_its_worker_more_than_its_retries_is_failed_rows(
    base, straight
):
    # one worker and one retry: draw 1 is killed, rerun first on a fresh
    # pool, killed again there, and then failed
    with Killer(count=2) as killer:
        result = run_campaign(
            base,
            DISTRIBUTION,
            CONTROLLERS,
            RUNS,
            seed=SEED,
            workers=1,
            worker_retries=1,
            task_size=1,
            on_result=killer.on_result,
        )
    assert len(killer.killed) == 2
    failed = result.failures()
    assert [r["draw"] for r in failed] == [1] * len(CONTROLLERS)
    assert all(r["message"] == "worker died: signal 9" for r in failed)
    assert _rows_of(result, {0, 2, 3}) == _rows_of(straight, {0, 2, 3})


def test_a_worker_dead_before_its_pool_could_list_it_is_still_blamed(monkeypatch):
    # the CI failure: a parent starved of CPU on a loaded machine had not yet
    # listed the fresh pool's worker when the worker died, so its draw was
    # failed as "worker died", with no signal; a submit that returns late
    # stands for the starved parent, the death is a real SIGKILL
    submit = ProcessPoolExecutor.submit

    def late(self, *args, **kwargs):
        future = submit(self, *args, **kwargs)
        time.sleep(0.3)
        return future

    monkeypatch.setattr(ProcessPoolExecutor, "submit", late)
    rows = []
    run_draws(
        dying_draws.dies_at_draw_0,
        [dying_draws.Draw(i) for i in range(3)],
        dying_draws.failed_rows,
        rows.extend,
        lambda: None,
        executor=None,
        workers=1,
        worker_retries=0,
    )
    assert sorted(rows, key=lambda r: r["draw"]) == dying_draws.BLAMED


@pytest.mark.parametrize("method", multiprocessing.get_all_start_methods())
def test_a_killed_worker_is_blamed_whatever_starts_the_workers(method):
    # spawn (macOS's default) and forkserver (Linux's from Python 3.14) start
    # a worker that is not a fork of the campaign, forkserver's not even its
    # child
    script = _started_by(method) + textwrap.dedent(
        """
        import json
        import dying_draws as d
        from robust_ctrl.campaign.pool import run_draws

        if __name__ == "__main__":
            rows = []
            draws = [d.Draw(i) for i in range(3)]
            run_draws(d.dies_at_draw_0, draws, d.failed_rows, rows.extend,
                      lambda: None, executor=None, workers=2, worker_retries=0)
            print(json.dumps(sorted(rows, key=lambda r: r["draw"])))
        """
    )
    path = os.pathsep.join(
        [str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]
    )
    ran = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": path},
        check=False,
    )
    assert ran.returncode == 0, ran.stderr
    assert json.loads(ran.stdout) == dying_draws.BLAMED


#: A campaign: argv is out, runs, and optionally duration and "overwrite".
CAMPAIGN_SCRIPT = textwrap.dedent(
    """
    import sys
    from robust_ctrl.campaign.montecarlo import UncertaintyDistribution, run_campaign
    from robust_ctrl.paper import PaperScenario

    run_campaign(
        PaperScenario(duration=float((sys.argv[3:] or [0.2])[0])).problem(),
        UncertaintyDistribution(disturbance=1.0, initial_error=0.01),
        ("smc_sat", "pd"),
        int(sys.argv[2]),
        seed=7,
        workers=2,
        out=sys.argv[1],
        overwrite=sys.argv[4:] == ["overwrite"],
    )
    """
)


#: Processes a start method adds to a campaign's session beside its workers.
HELPERS = {"fork": 0, "spawn": 1, "forkserver": 2}


def _started_by(method):
    """A script's first lines: its processes started by ``method``.

    Python 3.14 starts them by forkserver on Linux: the workers are then the
    fork server's children, and the session also holds the server and the
    resource tracker.
    """
    return f"import multiprocessing\nmultiprocessing.set_start_method({method!r})\n"


def _sidecar(out):
    return out.with_name(out.name + ".partial.csv")


def _data_lines(path):
    try:
        return max(0, len(Path(path).read_text().splitlines()) - 1)
    except OSError:
        return 0


@pytest.mark.parametrize(
    ("stop", "codes"),
    # SIGTERM leaves with 143; Python ends itself by SIGINT on an uncaught
    # KeyboardInterrupt
    [(signal.SIGTERM, {143}), (signal.SIGINT, {-signal.SIGINT, 130})],
    ids=["SIGTERM", "SIGINT"],
)
@pytest.mark.parametrize("method", multiprocessing.get_all_start_methods())
def test_a_signal_ends_every_worker_and_keeps_finished_rows(
    base, straight, tmp_path, stop, codes, method
):
    out = tmp_path / "mc.csv"
    campaign = subprocess.Popen(
        [sys.executable, "-c", _started_by(method) + CAMPAIGN_SCRIPT, str(out), "40"],
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60.0
        while _data_lines(_sidecar(out)) == 0:
            assert campaign.poll() is None, "the campaign ended before a row"
            assert time.monotonic() < deadline, "no row within 60 s"
            time.sleep(0.02)
        # with forkserver and spawn, the session also holds the fork server
        # and the resource tracker
        workers = _group(campaign.pid) - {campaign.pid}
        assert workers
        campaign.send_signal(stop)
        sent = time.monotonic()
        code = campaign.wait(timeout=15.0)
        took = time.monotonic() - sent
    finally:
        if campaign.poll() is None:
            os.killpg(campaign.pid, signal.SIGKILL)
            campaign.wait()
    assert code in codes
    assert took < 5.0
    # a fork server and a resource tracker end on their pipes' end, just
    # after the campaign
    while [pid for pid in workers if _alive(pid)] or _group(campaign.pid):
        assert time.monotonic() - sent < 5.0, "a process outlived the campaign"
        time.sleep(0.02)
    # the finished rows, sorted, whole draws only, equal to a straight run's
    table = read_campaign(out)
    draws = sorted({r["draw"] for r in table.rows})
    assert 1 <= len(draws) < 40
    assert [(r["draw"], r["controller"]) for r in table.rows] == [
        (d, c) for d in draws for c in CONTROLLERS
    ]
    early = [d for d in draws if d < STRAIGHT_RUNS]
    assert _rows_of(table, early) == _rows_of(straight, early)
    assert not list(tmp_path.glob(".mc.csv.*")), "a temporary file was left"
    assert not _sidecar(out).exists()


def test_interrupted_then_resumed_campaign_equals_a_straight_one(
    base, straight, tmp_path
):
    out = tmp_path / "mc.csv"
    seen = []

    def stop_after_two(rows):
        seen.append(rows)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_campaign(
            base,
            DISTRIBUTION,
            CONTROLLERS,
            RUNS,
            seed=SEED,
            workers=2,
            out=out,
            on_result=stop_after_two,
        )
    kept = read_campaign(out).rows
    assert len(kept) == 2 * len(CONTROLLERS)
    assert not _sidecar(out).exists()
    # a campaign killed (kill -9) in the middle of an append leaves only its
    # sidecar, with a torn last line
    out.rename(_sidecar(out))
    with _sidecar(out).open("a") as handle:
        handle.write("5,smc_sat,ok,,,,0.9")
    with pytest.raises(ConfigurationError, match=r"partial\.csv' exists; pass"):
        run_campaign(base, DISTRIBUTION, CONTROLLERS, RUNS, seed=SEED, out=out)
    with pytest.raises(ConfigurationError, match="drawn differently"):
        run_campaign(
            base, DISTRIBUTION, CONTROLLERS, RUNS, seed=SEED + 1, out=out, resume=True
        )
    with pytest.raises(ConfigurationError, match="not among this campaign's"):
        run_campaign(base, DISTRIBUTION, ("pd",), RUNS, seed=SEED, out=out, resume=True)
    ran = []
    resumed = run_campaign(
        base,
        DISTRIBUTION,
        CONTROLLERS,
        RUNS,
        seed=SEED,
        workers=2,
        out=out,
        resume=True,
        on_result=ran.append,
    )
    assert len(ran) == RUNS - 2
    assert resumed.rows == read_campaign(out).rows == _rows_of(straight, range(RUNS))
    assert not _sidecar(out).exists()
    # a Parquet campaign that crashed left only its sidecar log: resume reads it
    pytest.importorskip("pyarrow")
    parquet = tmp_path / "mc.parquet"
    sidecar = tmp_path / "mc.parquet.partial.csv"
    lines = out.read_text().splitlines(keepends=True)
    sidecar.write_text("".join(lines[: 1 + 3 * len(CONTROLLERS)]))
    with pytest.raises(ConfigurationError, match=r"partial\.csv' exists"):
        run_campaign(base, DISTRIBUTION, CONTROLLERS, RUNS, seed=SEED, out=parquet)
    ran.clear()
    again = run_campaign(
        base,
        DISTRIBUTION,
        CONTROLLERS,
        RUNS,
        seed=SEED,
        workers=2,
        out=parquet,
        resume=True,
        on_result=ran.append,
    )
    assert len(ran) == RUNS - 3
    assert again.rows == read_campaign(parquet).rows == _rows_of(straight, range(RUNS))
    assert not sidecar.exists()


def test_overwrite_replaces_an_existing_table(base, straight, tmp_path):
    out = tmp_path / "mc.csv"
    out.write_text("old\n")
    # a stale sidecar of a crashed campaign: another campaign's rows
    _sidecar(out).write_text("draw,controller\n9,pd\n")
    result = run_campaign(
        base,
        DISTRIBUTION,
        CONTROLLERS,
        1,
        seed=SEED,
        workers=1,
        out=out,
        overwrite=True,
    )
    assert result.rows == _rows_of(straight, {0})
    assert read_campaign(out).rows == result.rows
    assert not _sidecar(out).exists()


# --- overwrite keeps the old table until the new one has rows ----------------


def _old_table(tmp_path):
    """An existing campaign table, and its bytes."""
    out = tmp_path / "old.csv"
    run_campaign(
        PaperScenario(duration=0.05).problem(),
        DISTRIBUTION,
        CONTROLLERS,
        2,
        seed=SEED + 3,
        workers=1,
        out=out,
    )
    return out, out.read_bytes()


def test_overwrite_stopped_by_sigint_before_a_draw_leaves_the_old_table(tmp_path):
    out, old = _old_table(tmp_path)
    # draws of 5 s of simulated time: none finishes before the signal
    campaign = subprocess.Popen(
        [sys.executable, "-c", CAMPAIGN_SCRIPT, str(out), "4", "5.0", "overwrite"],
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60.0
        while not (_sidecar(out).exists() and len(_children(campaign.pid)) >= 2):
            assert campaign.poll() is None, "the campaign ended before it ran"
            assert time.monotonic() < deadline, "no worker within 60 s"
            time.sleep(0.02)
        time.sleep(0.3)  # the workers are inside their first draws
        assert _data_lines(_sidecar(out)) == 0
        campaign.send_signal(signal.SIGINT)
        code = campaign.wait(timeout=15.0)
    finally:
        if campaign.poll() is None:
            os.killpg(campaign.pid, signal.SIGKILL)
            campaign.wait()
    assert code in {-signal.SIGINT, 130}
    assert out.read_bytes() == old
    assert not _sidecar(out).exists()
    assert not list(tmp_path.glob(".old.csv.*")), "a temporary file was left"


def test_overwrite_that_fails_before_a_draw_leaves_the_old_table(base, tmp_path):
    out, old = _old_table(tmp_path)
    closed = ThreadPoolExecutor(1)
    closed.shutdown()
    # nothing could start on it: every draw is missing, none is a result
    with pytest.raises(CampaignIncomplete, match="2 of 2 draws are missing"):
        run_campaign(
            base,
            DISTRIBUTION,
            CONTROLLERS,
            2,
            seed=SEED,
            executor=closed,
            out=out,
            overwrite=True,
        )
    assert out.read_bytes() == old
    assert not _sidecar(out).exists()


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_overwrite_interrupted_after_draws_keeps_a_table_of_them(
    base, straight, tmp_path, error
):
    out, _ = _old_table(tmp_path)
    seen = []

    def fail_on_second(rows):
        seen.append(rows)
        if len(seen) == 2:
            raise error("stop")

    with pytest.raises(error):
        run_campaign(
            base,
            DISTRIBUTION,
            CONTROLLERS,
            RUNS,
            seed=SEED,
            workers=1,
            out=out,
            overwrite=True,
            on_result=fail_on_second,
        )
    # one worker: draws finish in order; the old table's draws are gone
    assert read_campaign(out).rows == _rows_of(straight, {0, 1})
    assert not _sidecar(out).exists()


# --- a resumed table must have been run under the same conditions ------------

#: Each a study that differs from PaperScenario(duration=0.05) in one
#: condition, and the stored and new values as the refusal names them.
OTHER_STUDIES = {
    "duration": ({"duration": 0.1}, "duration = 0.05, this study 0.1"),
    "control_period": (
        {"control_period": 2e-4},
        "control_period = 0.0001, this study 0.0002",
    ),
    "physics_step": (
        {"physics_step": 5e-5},
        "physics_step = 0.0001, this study 5e-05",
    ),
    "integrator": (
        {"integrator": "semi_implicit_euler"},
        "integrator = 'rk4', this study 'semi_implicit_euler'",
    ),
    "coulomb_sign": (
        {"coulomb_sign": "per_stage"},
        "coulomb_sign = 'per_step', this study 'per_stage'",
    ),
    "delay": ({"delay": 1}, "delay = 0, this study 1"),
    "gains": ({"smc_gain": 12.0}, "its smc_sat rows have gains = '"),
}


@pytest.fixture(scope="module")
def short_table(tmp_path_factory):
    """A 0.05 s campaign's table, its bytes and rows."""
    out = tmp_path_factory.mktemp("short") / "mc.csv"
    result = run_campaign(
        PaperScenario(duration=0.05).problem(),
        DISTRIBUTION,
        CONTROLLERS,
        2,
        seed=SEED,
        workers=1,
        out=out,
    )
    return out, out.read_bytes(), result.rows


@pytest.mark.parametrize("condition", list(OTHER_STUDIES))
def test_resume_under_another_condition_is_refused_naming_it(
    short_table, tmp_path, condition
):
    _, old, _ = short_table
    out = tmp_path / "mc.csv"
    out.write_bytes(old)
    changes, message = OTHER_STUDIES[condition]
    ran = []
    with pytest.raises(ConfigurationError, match=re.escape(message)):
        run_campaign(
            PaperScenario(**{"duration": 0.05, **changes}).problem(),
            DISTRIBUTION,
            CONTROLLERS,
            4,
            seed=SEED,
            workers=1,
            out=out,
            resume=True,
            on_result=ran.append,
        )
    assert not ran
    assert out.read_bytes() == old
    assert not _sidecar(out).exists()


def test_table_records_its_conditions_typed_and_stable_across_processes(
    short_table,
):
    out, _, rows = short_table
    loaded = read_campaign(out).rows
    assert loaded == rows
    first = loaded[0]
    assert first["duration"] == 0.05 and type(first["duration"]) is float
    assert first["control_period"] == first["physics_step"] == DEFAULT_PERIOD
    assert (first["integrator"], first["coulomb_sign"]) == ("rk4", "per_step")
    assert first["delay"] == 0 and type(first["delay"]) is int
    gains = {r["controller"]: r["gains"] for r in loaded}
    # one fingerprint per controller, the same in every draw
    assert len({(r["controller"], r["gains"]) for r in loaded}) == len(CONTROLLERS)
    assert len(set(gains.values())) == len(CONTROLLERS)
    # another process (another hash() salt) gives the same fingerprints
    script = (
        "from robust_ctrl.campaign.montecarlo import study_conditions\n"
        "from robust_ctrl.paper import PaperScenario\n"
        "c = study_conditions(PaperScenario(duration=0.05).problem(), "
        f"{CONTROLLERS!r})\n"
        "print(' '.join(c[n]['gains'] for n in c))\n"
    )
    printed = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "PYTHONHASHSEED": "random"},
    ).stdout.split()
    assert printed == [gains[name] for name in CONTROLLERS]


def test_a_table_without_its_conditions_is_refused_for_resume(short_table, tmp_path):
    stored, _, _ = short_table
    with stored.open(newline="") as handle:
        table = list(csv.DictReader(handle))
    out = tmp_path / "mc.csv"
    # the table as robust_ctrl wrote it before it recorded its conditions
    columns = [c for c in table[0] if c not in CONDITION_COLUMNS]
    with out.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(table)
    old = out.read_bytes()
    with pytest.raises(ConfigurationError, match="does not record the conditions"):
        run_campaign(
            PaperScenario(duration=0.05).problem(),
            DISTRIBUTION,
            CONTROLLERS,
            4,
            seed=SEED,
            workers=1,
            out=out,
            resume=True,
        )
    assert out.read_bytes() == old


@pytest.mark.parametrize(
    "address",
    ["", "foo", "tcp://h:notaport", "tcp://h:0", "h:65536", "udp://h:1", "tcp://:80"],
)
def test_malformed_scheduler_address_is_refused(address):
    with pytest.raises(ConfigurationError, match="scheduler"):
        connect_scheduler(address)


def test_scheduler_addresses_are_normalised():
    assert parse_scheduler_address("127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    assert parse_scheduler_address("tls://sched.lan:8786") == "tls://sched.lan:8786"
    assert parse_scheduler_address("tcp://[::1]:8786") == "tcp://[::1]:8786"


@pytest.mark.parametrize("answer", [None, b"HTTP/1.0 200 OK\r\n\r\nnot dask\r\n" * 8])
def test_a_listener_that_is_not_a_scheduler_fails_in_time(answer):
    pytest.importorskip("distributed")
    listener = socket.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    held = []

    def serve():
        while True:
            try:
                connection, _ = listener.accept()
            except OSError:
                return
            held.append(connection)
            if answer is not None:
                connection.sendall(answer)

    threading.Thread(target=serve, daemon=True).start()
    start = time.monotonic()
    try:
        with pytest.raises(
            ConfigurationError, match=f"cannot reach tcp://127.0.0.1:{port}"
        ):
            connect_scheduler(f"127.0.0.1:{port}", timeout=1.0)
    finally:
        listener.close()
        for connection in held:
            connection.close()
    assert time.monotonic() - start < 1.0 + 2.0


def test_dask_scheduler_campaign_equals_the_process_pool(base, straight):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        with connect_scheduler(cluster.scheduler_address) as client:
            result = run_campaign(
                base,
                DISTRIBUTION,
                CONTROLLERS,
                2,
                seed=SEED,
                executor=client.get_executor(),
            )
    assert result.rows == _rows_of(straight, {0, 1})


def test_draws_an_executor_cancels_are_missing_and_resume_runs_them(
    base, straight, tmp_path
):
    out = tmp_path / "mc.csv"
    pool = ThreadPoolExecutor(1)

    def shut_down_after_the_first(rows):
        # a real executor shut down under the campaign: its queued tasks are
        # cancelled, never run
        pool.shutdown(wait=False, cancel_futures=True)

    with pytest.raises(CampaignIncomplete, match=r"draws are missing") as caught:
        run_campaign(
            base,
            DISTRIBUTION,
            CONTROLLERS,
            RUNS,
            seed=SEED,
            executor=pool,
            task_size=1,
            out=out,
            on_result=shut_down_after_the_first,
        )
    kept = read_campaign(out).rows
    # the draw that ran is a row, the cancelled ones are none (not "failed")
    assert caught.value.missing == RUNS - len(kept) // len(CONTROLLERS) > 0
    assert caught.value.total == RUNS
    assert all(r["status"] == "ok" for r in kept)
    assert kept == _rows_of(straight, {r["draw"] for r in kept})
    ran = []
    resumed = run_campaign(
        base,
        DISTRIBUTION,
        CONTROLLERS,
        RUNS,
        seed=SEED,
        workers=2,
        out=out,
        resume=True,
        on_result=ran.append,
    )
    assert len(ran) == caught.value.missing
    assert resumed.rows == _rows_of(straight, range(RUNS))


def test_a_killed_dask_scheduler_leaves_missing_draws_that_resume_runs(tmp_path):
    pytest.importorskip("distributed")
    from robust_ctrl.cli.main import main

    common = [
        "montecarlo",
        "--runs",
        "12",
        "--task-size",
        "1",
        "--duration",
        "0.3",
        "--controllers",
        *CONTROLLERS,
        "--seed",
        str(SEED),
        "--no-progress",
    ]
    uninterrupted = tmp_path / "straight.csv"
    assert main([*common, "--out", str(uninterrupted), "--workers", "2"]) == 0
    out = tmp_path / "mc.csv"
    started = []
    try:
        address, scheduler, worker = dask_processes()
        started += [scheduler, worker]
        campaign = subprocess.Popen(
            [
                *(sys.executable, "-m", "robust_ctrl.cli", *common),
                *("--out", str(out), "--scheduler", address),
                *("--scheduler-timeout", "30"),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        started.append(campaign)
        deadline = time.monotonic() + 60.0
        while _data_lines(_sidecar(out)) == 0:
            assert campaign.poll() is None, "the campaign ended before a row"
            assert time.monotonic() < deadline, "no row within 60 s"
            time.sleep(0.01)
        scheduler.kill()
        _, stderr = campaign.communicate(timeout=60.0)
    finally:
        for process in started:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert campaign.returncode == 3
    (last,) = stderr.strip().splitlines()
    kept = {r["draw"] for r in read_campaign(out).rows}
    missing = 12 - len(kept)
    assert 0 < missing < 12, "the scheduler died before or after every draw"
    assert last == (
        f"robust-ctrl: error: {missing} of 12 draws are missing: they never ran "
        "or their results were lost on the executor; the finished draws are in "
        f"{str(out)!r}; --resume runs them"
    )
    # no row says "lost": what is there ran
    assert all(r["status"] == "ok" for r in read_campaign(out).rows)
    assert main([*common, "--out", str(out), "--resume", "--workers", "2"]) == 0
    assert out.read_bytes() == uninterrupted.read_bytes()


@pytest.mark.parametrize("method", multiprocessing.get_all_start_methods())
def test_workers_end_within_seconds_of_their_parents_kill_9(tmp_path, method):
    out = tmp_path / "mc.csv"
    campaign = subprocess.Popen(
        [sys.executable, "-c", _started_by(method) + CAMPAIGN_SCRIPT, str(out), "40"],
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60.0
        while _data_lines(_sidecar(out)) == 0:
            assert campaign.poll() is None, "the campaign ended before a row"
            assert time.monotonic() < deadline, "no row within 60 s"
            time.sleep(0.02)
        started = _group(campaign.pid) - {campaign.pid}
        # two workers, and spawn's resource tracker, forkserver's server too
        assert len(started) >= 2 + HELPERS[method]
        campaign.kill()
        campaign.wait()
        killed = time.monotonic()
        while [pid for pid in started if _alive(pid)]:
            assert time.monotonic() - killed < 5.0, "a process outlived its parent"
            time.sleep(0.02)
    finally:
        # whatever survived: the campaign's session
        for pid in _group(campaign.pid):
            os.kill(pid, signal.SIGKILL)
        if campaign.poll() is None:
            campaign.kill()
            campaign.wait()
    took = time.monotonic() - killed
    print(f"{method}: workers gone {took:.3f} s after the parent's kill -9")
