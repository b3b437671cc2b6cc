import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robust_ctrl.analysis.zoh import zoh_limit
from robust_ctrl.cli.main import main
from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.engine.metrics import integral_absolute_error
from robust_ctrl.paper.iae_table import format_report, run_benchmark
from robust_ctrl.paper.scenario import TABLE_3, PaperScenario

ROOT = Path(__file__).resolve().parents[1]


def test_benchmark_json_has_the_documented_schema(tmp_path, capsys):
    out = tmp_path / "iae.json"
    assert main(["benchmark", "--duration", "0.02", "--json", str(out)]) == 0
    report = capsys.readouterr().out
    assert "paper: proposed" in report and "0.0122" in report
    assert "Table 3 reproduced:" in report
    data = json.loads(out.read_text())
    assert set(data) == {
        "conditions",
        "results",
        "paper",
        "timing",
        "layer_limits",
        "warnings",
    }
    assert data["timing"]["batched"] is True and data["timing"]["aba_ratio"] > 1.0
    assert set(data["results"]) == set(CONTROLLER_NAMES)
    for entry in data["results"].values():
        for field in ("iae", "tv", "energy"):
            assert len(entry[field]) == 4
    assert data["paper"]["table_3_iae"]["smc"] == list(TABLE_3["smc"])
    assert data["conditions"]["initial_state"] == "on_reference"
    assert data["conditions"]["control_period"] == 1e-4


def test_each_controller_has_its_registry_name_in_the_report_and_the_readme():
    from robust_ctrl.controllers.registry import label

    result = run_benchmark(PaperScenario(duration=0.01))
    report = format_report(result).splitlines()
    at = report.index("IAE (eq. 71), rad s (link 3: m s)")
    rows = report[at + 3 : at + 3 + len(CONTROLLER_NAMES)]
    for key, row in zip(CONTROLLER_NAMES, rows, strict=True):
        name, values = row[: -4 * 10].rstrip(), row[-4 * 10 :].split()
        assert name == label(key)
        np.testing.assert_allclose(
            [float(v) for v in values], result.runs[key].metrics.iae, rtol=1e-3
        )
    # the README's table: one row per key, named by its label
    readme = (ROOT / "README.md").read_text()
    table = readme[readme.index("| IAE (rad s") :].split("\n\n")[0]
    named = {}
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[1].startswith("`"):
            named[cells[1].strip("`")] = cells[0]
    assert set(named) == set(CONTROLLER_NAMES)
    for key, name in named.items():
        assert name.startswith(label(key)), (key, name)


def test_benchmark_iae_is_the_metric_of_the_scenario_run(tmp_path):
    out = tmp_path / "iae.json"
    main(
        [
            "benchmark",
            "--duration",
            "0.05",
            "--controllers",
            "pd",
            "--sign",
            "-1",
            "--initial-state",
            "at_rest_at_zero",
            "--json",
            str(out),
        ]
    )
    scenario = PaperScenario(
        uncertainty_sign=-1, initial_state="at_rest_at_zero", duration=0.05
    )
    log = scenario.problem().run("pd")
    got = json.loads(out.read_text())["results"]["pd"]["iae"]
    np.testing.assert_allclose(got, integral_absolute_error(log.t, log.e), rtol=1e-12)


def test_benchmark_refuses_unwritable_json_before_running(tmp_path, capsys):
    # a missing folder is made, so the unwritable case is a folder that
    # cannot be: its parent is a file
    (tmp_path / "afile").write_text("")
    assert main(["benchmark", "--json", str(tmp_path / "afile" / "x.json")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_benchmark_refuses_unknown_controller(capsys):
    assert main(["benchmark", "--controllers", "lqr"]) == 2
    assert "--controllers" in capsys.readouterr().err


def test_benchmark_refuses_metrics_thinned_by_record_every(capsys):
    args = ["benchmark", "--duration", "0.01", "--record-every", "2"]
    assert main(args) == 2
    assert "--record-every" in capsys.readouterr().err


def layer_section(report):
    lines = report.splitlines()
    start = lines.index("Layer limits under the paper's gains")
    end = lines.index("Speed")
    return lines[start:end]


def pd_smc_lines(section):
    at = next(i for i, line in enumerate(section) if line.strip().startswith("PD-SMC "))
    return section[at] + section[at + 1]


def test_layer_section_names_pd_smc_chattering_on_joint4_at_the_default_period():
    names = ("pd_smc", "pd")
    result = run_benchmark(PaperScenario(duration=0.05), names, keep_logs=True)
    section = layer_section(format_report(result))
    line = pd_smc_lines(section)
    assert "joint4" in line and "exceeds it" in line and "chatters" in line
    # pd has no switching layer and holds its limit: not listed
    assert not any(s.strip().startswith("PD ") for s in section)
    # the simulator's own warning is folded into the line, not repeated raw
    assert not any(s.strip().startswith("warning") for s in section)
    assert any("PDSlidingModeController" in m for _, m in result.warnings)
    # the chattering figures are the joint's torque, read off the kept log
    limit = result.layer_limits["pd_smc"]
    tau = result.runs["pd_smc"].log.tau[:, 3]
    assert limit.joint == "joint4"
    assert limit.tv == pytest.approx(result.runs["pd_smc"].metrics.tv[3])
    assert limit.peak_to_peak == pytest.approx(tau.max() - tau.min())
    # beyond its limit the held layer gain overshoots every period, so the
    # layer term flips like a relay of amplitude k = 100 N m: swings of 2 k
    # and torque steps of the order of k at every period
    assert limit.peak_to_peak > 100.0
    assert limit.tv / (tau.shape[0] - 1) > 100.0


def test_layer_section_clears_pd_smc_at_a_period_within_its_limit():
    base = PaperScenario(duration=0.05).problem()
    controller = base.controller("pd_smc")
    controller.reset()
    times = np.linspace(0.0, 0.05, 21)
    limit, _, _ = zoh_limit(base.plant(), controller, base.reference, times)
    period = 0.5 * limit
    duration = 200 * period
    result = run_benchmark(
        PaperScenario(duration=duration, control_period=period), ("pd_smc",)
    )
    line = pd_smc_lines(layer_section(format_report(result)))
    assert "is within it" in line and "exceeds" not in line
    assert not any("PDSlidingModeController" in m for _, m in result.warnings)
    assert result.layer_limits["pd_smc"].limit > period


def test_benchmark_script_runs(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "iae_table.py"),
            "--duration",
            "0.01",
            "--controllers",
            "smc_sgn",
            "adaptive_additive",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert "SMC (sgn)" in result.stdout


def test_urdf_command_writes_the_checked_in_file(tmp_path):
    target = tmp_path / "scara.urdf"
    assert main(["urdf", str(target)]) == 0
    assert target.read_text() == (ROOT / "urdf" / "scara.urdf").read_text()


def test_batched_and_one_by_one_benchmarks_agree_to_the_bit():
    scenario = PaperScenario(duration=0.05)
    batched = run_benchmark(scenario, batched=True)
    alone = run_benchmark(scenario, batched=False)
    for name in CONTROLLER_NAMES:
        np.testing.assert_array_equal(
            batched.runs[name].metrics.iae, alone.runs[name].metrics.iae
        )


def test_layer_section_judges_the_adaptive_layer_at_the_estimate_its_run_reached():
    from robust_ctrl.controllers.adaptive_pd_smc import AdaptivePDSMC

    # at this period the initial estimate passes the check before the run
    scenario = PaperScenario(duration=0.5, control_period=0.5 / 1600)
    result = run_benchmark(scenario, ("adaptive_switching",), keep_logs=True)
    limit = result.layer_limits["adaptive_switching"]
    log = result.runs["adaptive_switching"].log
    # rho_hat only grows in this reading (d rho_hat / dt = L |S|), so its
    # layer gain rho_hat / phi is largest at the end: a law started there
    # has the limit the section reports
    reached = AdaptivePDSMC(
        4, adaptation="switching_gain", rho0=log.controller_state[-1]
    )
    problem = scenario.problem()
    times = np.linspace(0.0, 0.5, 21)
    expected = zoh_limit(problem.plant(), reached, problem.reference, times)[0]
    assert limit.limit == pytest.approx(expected, rel=1e-12)
    assert scenario.control_period < limit.initial_limit
    assert limit.limit < limit.initial_limit and limit.state_time == pytest.approx(0.5)
    line = next(
        s
        for s in layer_section(format_report(result))
        if "adaptive PD-SMC (switching gain)" in s
    )
    assert "exceeds it once the state has grown" in line


def test_a_metrics_only_benchmark_judges_the_adaptive_layer_at_its_last_estimate():
    full = PaperScenario(duration=0.5, control_period=0.5 / 1600)
    summary = PaperScenario(duration=0.5, control_period=0.5 / 1600, record="metrics")
    names = ("adaptive_switching",)
    from_log = run_benchmark(full, names).layer_limits["adaptive_switching"]
    from_summary = run_benchmark(summary, names).layer_limits["adaptive_switching"]
    # rho_hat only grows in this reading, so the summary's last estimate is
    # the log's worst one: both recordings give the same limit
    assert from_summary.state_time == pytest.approx(0.5)
    assert from_summary.limit == pytest.approx(from_log.limit, rel=1e-12)
    assert from_summary.limit < from_summary.initial_limit
