"""A search says what its budget bought, shows its worst so far, keeps it on Ctrl-C.

The gain of the last quarter is recomputed from the search's own campaign
rows (``spec_value`` in draw order); the interruption is a real SIGINT to a
real ``robust-ctrl robustness`` process group, its one line checked against
the table the process wrote.
"""

import csv
import math
import os
import signal
import subprocess
import sys
import time

import pytest

from robust_ctrl.errors import RobustCtrlError, SearchInterrupted
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.robustness.search import last_quarter_gain, worst_case
from robust_ctrl.robustness.study import format_study, run_study, study_to_json

#: A friction box whose worst lies inside: the search improves on the
#: vertices late (the pattern search around the worst vertex).
FRICTION = UncertaintyDistribution(mass=0.0, friction=0.5)
#: A box of the masses alone, whose worst is the heavy vertex, run first.
MASSES = UncertaintyDistribution(mass=0.15, friction=0.0)


@pytest.fixture(scope="module")
def problem():
    return PaperScenario(duration=0.2).problem()


def _gain_of(values, budget):
    """The worst's rise after the first three quarters of the budget."""
    first = values[: max(1, math.ceil(0.75 * budget))]
    return max(values) - max(first)


@pytest.mark.parametrize(("box", "rises"), [("masses", False), ("friction", True)])
def test_the_last_quarter_gain_is_what_the_search_rows_show(problem, box, rises):
    spec = problem.design.default_spec()
    declared = MASSES if box == "masses" else FRICTION
    worst = worst_case(problem, "smc_sat", declared, spec, budget=40, seed=0)
    rows = sorted((e.row for e in worst.trace), key=lambda r: r["draw"])
    values = [float(r["spec_value"]) for r in rows]
    assert worst.evaluations == len(values) <= worst.budget == 40
    assert worst.value == max(values)
    gain = _gain_of(values, 40)
    assert (gain > 0) is rises
    assert worst.improvement_last_quarter == pytest.approx(gain, abs=0.0)
    before = max(values[:30])
    expected = gain / before if gain else 0.0
    assert worst.relative_improvement_last_quarter == pytest.approx(expected)


def test_the_gain_of_edge_cases():
    assert last_quarter_gain([1.0], 1) == (0.0, 0.0)
    assert last_quarter_gain([0.0, 0.0, 0.0, 2.0], 4) == (2.0, math.inf)
    assert last_quarter_gain([1.0, 0.5, 0.2, math.inf], 4) == (math.inf, math.inf)
    # a search that ended early gains nothing after its end
    assert last_quarter_gain([1.0, 3.0], 8) == (0.0, 0.0)
    assert last_quarter_gain([-2.0, -2.0, -2.0, -1.0], 4) == (1.0, 0.5)


def test_the_study_prints_and_exports_the_runs_and_the_gain_and_shows_progress(
    problem, capsys
):
    spec = problem.design.default_spec()
    study = run_study(
        problem,
        ("smc_sat",),
        spec,
        FRICTION,
        budget=40,
        seed=1,
        steps=0,
        progress=True,
    )
    worst = study.laws[0].worst
    shown = capsys.readouterr().err
    # the bar's last word on the search at alpha 1 is its worst
    assert f"smc_sat alpha 1: worst {worst.value:.3g} after" in shown
    text = format_study(study)
    assert f"found in {worst.evaluations} of 40 runs" in text
    assert "the last quarter of the budget raised the worst by" in text
    data = study_to_json(study)["laws"]["smc_sat"]
    assert data["worst_evaluations"] == worst.evaluations
    assert data["worst_budget"] == 40
    assert data["worst_improvement_last_quarter"] == worst.improvement_last_quarter


def test_an_interrupted_search_raises_with_the_worst_of_what_it_evaluated(problem):
    spec = problem.design.default_spec()
    seen = []

    def interrupt_after_two_batches(n, value):
        seen.append((n, value))
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(SearchInterrupted) as raised:
        worst_case(
            problem,
            "smc_sat",
            FRICTION,
            spec,
            budget=40,
            seed=1,
            on_progress=interrupt_after_two_batches,
        )
    partial = raised.value.partial
    assert isinstance(raised.value, RobustCtrlError)
    assert not isinstance(raised.value, KeyboardInterrupt)
    assert partial.evaluations == seen[-1][0] == len(partial.trace)
    assert partial.value == seen[-1][1] == max(e.value for e in partial.trace)
    assert partial.budget == 40
    message = str(raised.value)
    assert "\n" not in message and "interrupted" in message
    assert f"{partial.evaluations} of 40 members" in message
    assert float(partial.row["spec_value"]) == partial.value


#: A study whose search at alpha 1 runs several batches of 1 s runs.
STUDY = (
    "robustness",
    "--duration",
    "1",
    "--budget",
    "48",
    "--steps",
    "0",
    "--controllers",
    "smc_sat",
    "--no-progress",
    "--workers",
    "2",
)


def _search_rows(path, search="alpha=1.0"):
    if not path.exists():
        return []
    with path.open(newline="") as handle:
        return [r for r in csv.DictReader(handle) if r["search"] == search]


def test_ctrl_c_on_the_cli_names_the_worst_so_far_in_one_line(tmp_path):
    out = tmp_path / "study.csv"
    log = tmp_path / "study.csv.partial.csv"
    study = subprocess.Popen(
        [sys.executable, "-m", "robust_ctrl.cli", *STUDY, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120.0
        # past the vertices and the hypercube, inside CMA-ES's generations
        while len(_search_rows(log)) < 20:
            assert study.poll() is None, "the study ended before its search"
            assert time.monotonic() < deadline, "no 20 rows within 120 s"
            time.sleep(0.01)
        os.killpg(study.pid, signal.SIGINT)  # what a terminal's Ctrl-C sends
        _, stderr = study.communicate(timeout=60)
    finally:
        if study.poll() is None:
            os.killpg(study.pid, signal.SIGKILL)
        study.wait()
    assert study.returncode == 130, stderr
    (line,) = stderr.strip().splitlines()
    assert line.startswith(
        "robust-ctrl: interrupted: worst found so far for SMC (sat) at alpha 1: "
    )
    assert "(--resume continues)" in line and str(out) in line
    evaluated = int(line.split(" after ")[1].split(" of 48 runs")[0])
    rows = _search_rows(out)
    # the batches done; the rows of the one cut short are kept beside them
    assert 1 <= evaluated <= len(rows)
    worst = max(float(r["spec_value"]) for r in rows if int(r["draw"]) < evaluated)
    assert f"violation {worst:.3g} " in line
