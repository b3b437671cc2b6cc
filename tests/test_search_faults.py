"""The robustness search under real faults, and resumed from its rows.

Every fault is real: a pool worker of a running ``robust-ctrl robustness``
is SIGKILLed, the command's process group gets SIGINT, the command itself
is SIGKILLed, a Dask scheduler process is killed mid-search. The reference
each faulted study is checked against is an undisturbed study of the same
seed, run in this process (the workers and the executor do not change a
run's numbers), compared in every JSON field but the wall times.
"""

import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from conftest import dask_processes

from robust_ctrl.campaign.montecarlo import run_campaign
from robust_ctrl.caps import MAX_BUDGET, MAX_DRAWS
from robust_ctrl.errors import CampaignIncomplete, ConfigurationError
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.robustness.margin import robustness_margin
from robust_ctrl.robustness.phases import PHASES
from robust_ctrl.robustness.search import monte_carlo, worst_case
from robust_ctrl.robustness.study import run_study, study_to_json

#: A study whose generations are long enough (1 s runs, 8 members a task)
#: to catch a worker inside one.
STUDY = (
    "robustness",
    "--duration",
    "1",
    "--budget",
    "16",
    "--steps",
    "0",
    "--controllers",
    "smc_sat",
    "--no-progress",
)


def _without_times(value):
    if isinstance(value, dict):
        return {k: _without_times(v) for k, v in value.items() if k != "seconds"}
    if isinstance(value, list):
        return [_without_times(v) for v in value]
    return value


def _json(path):
    return _without_times(json.loads(Path(path).read_text()))


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """The undisturbed study's JSON (in this process) and its table."""
    from robust_ctrl.cli.main import main

    folder = tmp_path_factory.mktemp("straight")
    out, report = folder / "study.csv", folder / "study.json"
    assert main([*STUDY, "--json", str(report), "--out", str(out)]) == 0
    return _json(report), out.read_bytes()


def _command(*extra):
    return subprocess.Popen(
        [sys.executable, "-m", "robust_ctrl.cli", *STUDY, *extra],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _children(parent):
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as handle:
                fields = handle.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == parent and fields[0] != "Z":
            found.append(int(entry))
    return found


def _cpu_seconds(pid):
    with open(f"/proc/{pid}/stat") as handle:
        fields = handle.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _busy_workers(process, count, deadline=120.0):
    """``count`` pool workers of ``process`` that are inside a task."""
    end = time.monotonic() + deadline
    while time.monotonic() < end:
        assert process.poll() is None, "the study ended before its workers ran"
        workers = []
        for pid in _children(process.pid):
            try:
                if _cpu_seconds(pid) > 0.05:
                    workers.append(pid)
            except OSError:
                continue
        if len(workers) >= count:
            return workers
        time.sleep(0.01)
    raise AssertionError(f"no {count} busy workers within {deadline} s")


def _end(process):
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGKILL)
    process.wait()


def test_a_killed_worker_costs_the_search_nothing(straight, tmp_path):
    # today: KeyError: 0 at row = by_draw[draw.index]
    report = tmp_path / "study.json"
    study = _command("--workers", "2", "--json", str(report))
    try:
        (worker, *_) = _busy_workers(study, 1)
        os.kill(worker, signal.SIGKILL)
        _, stderr = study.communicate(timeout=300)
    finally:
        _end(study)
    assert study.returncode == 0, stderr
    assert stderr == ""
    assert _json(report) == straight[0]


def test_ctrl_c_is_one_line_from_the_parent_and_exit_130(tmp_path):
    # today: each worker's "Process ForkProcess-N: Traceback ... _Stopped"
    study = _command("--workers", "2")
    try:
        workers = _busy_workers(study, 2)
        os.killpg(study.pid, signal.SIGINT)  # what a terminal's Ctrl-C sends
        _, stderr = study.communicate(timeout=60)
    finally:
        _end(study)
    assert study.returncode == 130
    # one line: the search's worst so far (test_search_anytime.py), or that
    # it had none yet
    (line,) = stderr.strip().splitlines()
    assert line.startswith("robust-ctrl: interrupted")
    deadline = time.monotonic() + 5.0
    while [pid for pid in workers if _alive(pid)]:
        assert time.monotonic() < deadline, "a worker outlived the interrupted study"
        time.sleep(0.02)


def test_no_worker_outlives_a_search_killed_by_sigkill():
    # today: the workers of a killed study run on, re-parented
    study = _command("--workers", "2")
    try:
        workers = _busy_workers(study, 2)
        study.kill()
        study.wait()
        killed = time.monotonic()
        while [pid for pid in workers if _alive(pid)]:
            assert time.monotonic() - killed < 5.0, "a worker outlived its parent"
            time.sleep(0.02)
    finally:
        for pid in _children(1):
            if pid in workers:
                os.kill(pid, signal.SIGKILL)
        _end(study)


def _rows(path):
    if not path.exists():
        return 0
    return max(0, len(path.read_text().splitlines()) - 1)


def test_a_killed_search_resumes_to_the_uninterrupted_study(straight, tmp_path):
    from robust_ctrl.cli.main import main

    out, report = tmp_path / "study.csv", tmp_path / "study.json"
    log = tmp_path / "study.csv.partial.csv"
    study = _command("--workers", "2", "--out", str(out))
    try:
        deadline = time.monotonic() + 120.0
        # part-way: past the first generations, before the baseline
        while _rows(log) < 12:
            assert study.poll() is None, "the study ended before it was killed"
            assert time.monotonic() < deadline, "no 12 rows within 120 s"
            time.sleep(0.01)
        study.kill()
        study.wait()
    finally:
        _end(study)
    kept = _rows(log)
    assert 12 <= kept < len(straight[1].splitlines()) - 1
    arguments = [*STUDY, "--out", str(out), "--resume", "--json", str(report)]
    assert main(arguments) == 0
    assert _json(report) == straight[0]
    assert out.read_bytes() == straight[1]
    assert not log.exists()


def test_a_lost_dask_scheduler_ends_the_search_within_its_timeout(straight, tmp_path):
    # today: a bare KeyError, or a hang in the client's loop
    pytest.importorskip("distributed")
    from robust_ctrl.cli.main import main

    out, report = tmp_path / "study.csv", tmp_path / "study.json"
    log = tmp_path / "study.csv.partial.csv"
    started = []
    try:
        address, scheduler, worker = dask_processes()
        started += [scheduler, worker]
        study = _command(
            *("--scheduler", address, "--scheduler-timeout", "5"),
            *("--out", str(out)),
        )
        started.append(study)
        deadline = time.monotonic() + 120.0
        while _rows(log) < 2:
            assert study.poll() is None, "the study ended before a row"
            assert time.monotonic() < deadline, "no rows within 120 s"
            time.sleep(0.01)
        scheduler.kill()
        lost = time.monotonic()
        _, stderr = study.communicate(timeout=120)
        took = time.monotonic() - lost
    finally:
        for process in started:
            _end(process)
    assert study.returncode == 3, stderr
    (line,) = stderr.strip().splitlines()
    assert line.startswith("robust-ctrl: error: ")
    assert "are missing" in line and str(out) in line and "--resume" in line
    # the watch gives up 5 s after the loss; the rest is writing and exiting
    assert took < 5.0 + 15.0
    arguments = [*STUDY, "--out", str(out), "--resume", "--json", str(report)]
    assert main(arguments) == 0
    assert _json(report) == straight[0]
    assert out.read_bytes() == straight[1]


# --- the library: lost members, replays, caps -----------------------------------


@pytest.fixture(scope="module")
def problem():
    return PaperScenario(duration=0.2).problem()


def test_members_an_executor_loses_are_missing_not_an_internal_error(problem, tmp_path):
    executor = ThreadPoolExecutor(1)
    executor.shutdown()
    with pytest.raises(CampaignIncomplete) as raised:
        worst_case(problem, "smc_sat", budget=8, executor=executor)
    message = str(raised.value)
    assert "\n" not in message
    lost, total = raised.value.missing, raised.value.total
    assert lost == total > 0
    assert message.startswith(f"{lost} of {total} members of the smc_sat search")
    assert "pass out= (--out)" in message


def test_a_lost_member_keeps_the_members_evaluated_before(problem, tmp_path):
    out = tmp_path / "study.csv"
    spec = problem.design.default_spec()

    class LosesAfter(ThreadPoolExecutor):
        """Runs its first tasks, then refuses every submission (shut down)."""

        def __init__(self, tasks):
            super().__init__(1)
            self.left = tasks

        def submit(self, *args, **kwargs):
            self.left -= 1
            if self.left < 0:
                raise RuntimeError("cannot schedule new futures after shutdown")
            return super().submit(*args, **kwargs)

    with LosesAfter(2) as executor, pytest.raises(CampaignIncomplete) as raised:
        run_study(problem, ("smc_sat",), spec, budget=12, executor=executor, out=out)
    assert repr(str(out)) in str(raised.value)
    # the members of the two tasks that ran were kept
    assert 0 < _rows(out) < raised.value.total + 2
    straight = run_study(problem, ("smc_sat",), spec, budget=12)
    resumed = run_study(problem, ("smc_sat",), spec, budget=12, out=out, resume=True)
    assert _without_times(study_to_json(resumed)) == _without_times(
        study_to_json(straight)
    )


#: The studies a resume is checked on: the paper's 12-D box at budget 40
#: (vertices, hypercube, one pattern poll, CMA-ES), and a 4-D box of the
#: masses at budget 96 (vertices, hypercube, a pattern search from the worst
#: vertex, a CMA-ES run, a pattern search from the next worst point).
RESUMED = {
    "paper_box": (None, 40),
    "masses": (UncertaintyDistribution(mass=0.15, friction=0.0), 96),
}


@pytest.fixture(scope="module", params=sorted(RESUMED))
def full_study(request, problem, tmp_path_factory):
    """A study past the hypercube, its settings, JSON and table."""
    declared, budget = RESUMED[request.param]
    out = tmp_path_factory.mktemp("full") / "study.csv"
    spec = problem.design.default_spec()
    settings = {"uncertainty": declared, "budget": budget, "steps": 1}
    study = run_study(problem, ("smc_sat",), spec, out=out, **settings)
    return settings, _without_times(study_to_json(study)), out.read_bytes()


@pytest.mark.parametrize("kept", [0.1, 0.3, 0.5, 0.65, 0.8])
def test_a_search_resumed_from_any_prefix_of_its_rows_is_the_same_study(
    problem, full_study, tmp_path, kept
):
    # the cuts fall in the vertices, the hypercube, the global phase (the
    # pattern search and CMA-ES) and the baseline: each phase is replayed
    # from the rows (CMA-ES's state included)
    settings, report, table = full_study
    lines = table.decode().splitlines(keepends=True)
    cut = 1 + int(kept * (len(lines) - 1))
    out = tmp_path / "study.csv"
    (tmp_path / "study.csv.partial.csv").write_text("".join(lines[:cut]))
    spec = problem.design.default_spec()
    resumed = run_study(problem, ("smc_sat",), spec, out=out, resume=True, **settings)
    assert _without_times(study_to_json(resumed)) == report
    assert out.read_bytes() == table


def test_a_resume_of_another_study_is_refused_before_anything_is_written(
    problem, full_study, tmp_path
):
    settings, _, table = full_study
    out = tmp_path / "study.csv"
    out.write_bytes(table)
    spec = problem.design.default_spec()
    plan = f"plan 'seed=0 budget={settings['budget']}"
    with pytest.raises(ConfigurationError, match=plan) as raised:
        run_study(problem, ("smc_sat",), spec, seed=1, out=out, resume=True, **settings)
    assert "\n" not in str(raised.value)
    assert out.read_bytes() == table
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.csv"]


def test_a_table_the_earlier_phases_searched_is_refused_on_resume(
    problem, full_study, tmp_path
):
    # an edition-1 table (its plan without "phases=") asks for other
    # members past the hypercube: it must not be continued by these phases
    settings, _, table = full_study
    older = table.replace(f" phases={PHASES}".encode(), b"")
    assert older != table
    out = tmp_path / "study.csv"
    out.write_bytes(older)
    spec = problem.design.default_spec()
    with pytest.raises(ConfigurationError, match=f"phases={PHASES}") as raised:
        run_study(problem, ("smc_sat",), spec, out=out, resume=True, **settings)
    assert "\n" not in str(raised.value)
    assert out.read_bytes() == older
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.csv"]


def test_a_budget_above_its_cap_is_refused_naming_it(problem):
    # today: worst_case(..., budget=10**12) allocates 1.8 TiB
    with pytest.raises(ConfigurationError, match=f"MAX_BUDGET = {MAX_BUDGET}"):
        worst_case(problem, "smc_sat", budget=10**12)
    with pytest.raises(ConfigurationError, match=f"MAX_BUDGET = {MAX_BUDGET}"):
        robustness_margin(
            problem, "smc_sat", spec=problem.design.default_spec(), budget=10**12
        )
    with pytest.raises(ConfigurationError, match=f"MAX_DRAWS = {MAX_DRAWS}"):
        monte_carlo(problem, "smc_sat", runs=10**12)
    with pytest.raises(ConfigurationError, match=f"MAX_DRAWS = {MAX_DRAWS}"):
        run_campaign(problem, UncertaintyDistribution(), ("smc_sat",), MAX_DRAWS + 1)


def test_pool_and_task_sizes_above_their_caps_are_refused_by_the_library(problem):
    from robust_ctrl.caps import MAX_TASK_SIZE, MAX_WORKERS

    declared = UncertaintyDistribution()
    big = {"workers": MAX_WORKERS + 1}
    with pytest.raises(ConfigurationError, match=f"MAX_WORKERS = {MAX_WORKERS}"):
        run_campaign(problem, declared, ("smc_sat",), 2, **big)
    with pytest.raises(ConfigurationError, match=f"MAX_WORKERS = {MAX_WORKERS}"):
        worst_case(problem, "smc_sat", budget=4, **big)
    tasks = {"task_size": MAX_TASK_SIZE + 1}
    with pytest.raises(ConfigurationError, match=f"MAX_TASK_SIZE = {MAX_TASK_SIZE}"):
        run_campaign(problem, declared, ("smc_sat",), 2, **tasks)
    with pytest.raises(ConfigurationError, match=f"MAX_TASK_SIZE = {MAX_TASK_SIZE}"):
        monte_carlo(problem, "smc_sat", runs=4, **tasks)
