import csv
import os
import pickle
import signal
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from robust_ctrl.campaign.draw import (
    draw_conditions,
    draw_parameters,
    lean_problem,
    problem_for,
)
from robust_ctrl.campaign.montecarlo import read_campaign, run_campaign
from robust_ctrl.campaign.table import ROW_METRICS
from robust_ctrl.cli.main import main
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.engine.metrics import TrackingMetrics
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.paper.scenario import PaperScenario

CONTROLLERS = ("smc_sat", "adaptive_additive")
DISTRIBUTION = UncertaintyDistribution(
    disturbance=2.0, position_noise=1e-5, initial_error=0.01
)


@pytest.fixture(scope="module")
def base():
    return PaperScenario(duration=0.2).problem()


@pytest.fixture(scope="module")
def reference_table(base):
    return run_campaign(base, DISTRIBUTION, CONTROLLERS, 4, seed=11, workers=1)


def test_same_seed_same_table_with_any_worker_count(base, reference_table, tmp_path):
    out = tmp_path / "two.csv"
    two = run_campaign(base, DISTRIBUTION, CONTROLLERS, 4, seed=11, workers=2, out=out)
    assert two.rows == reference_table.rows
    threads = run_campaign(
        base, DISTRIBUTION, CONTROLLERS, 4, seed=11, executor=ThreadPoolExecutor(2)
    )
    assert threads.rows == reference_table.rows
    other = run_campaign(base, DISTRIBUTION, CONTROLLERS, 4, seed=12, workers=1)
    assert other.rows != reference_table.rows
    loaded = read_campaign(out, CONTROLLERS, 4)
    np.testing.assert_array_equal(
        loaded.values("smc_sat"), reference_table.values("smc_sat")
    )
    # read back with its types: the very rows, ints as ints, None as None
    assert loaded.rows == reference_table.rows
    assert read_campaign(out).controllers == CONTROLLERS
    assert read_campaign(out).nv == 4


@pytest.mark.parametrize(
    "distribution",
    [UncertaintyDistribution(), DISTRIBUTION],
    ids=["compiled-loop", "disturbed-and-noisy"],
)
def test_the_table_does_not_depend_on_the_task_size(base, distribution):
    # tasks of 1, 3 (the last shorter) and all draws: the same rows, bit for
    # bit; undisturbed draws run one batch per task on the compiled loop,
    # disturbed and noisy ones on the Python engine, draw by draw
    laws = ("smc_sgn", "pd_smc", "adaptive_switching", "pid")
    tables = [
        run_campaign(base, distribution, laws, 5, seed=3, workers=1, task_size=size)
        for size in (1, 3, 5)
    ]
    assert tables[1].rows == tables[0].rows
    assert tables[2].rows == tables[0].rows
    assert {r["status"] for r in tables[0].rows} == {"ok"}


def test_table_has_one_row_per_draw_and_controller(reference_table):
    rows = reference_table.rows
    assert [(r["draw"], r["controller"]) for r in rows] == [
        (d, c) for d in range(4) for c in CONTROLLERS
    ]
    assert all(r["status"] == "ok" for r in rows)
    stats = reference_table.summary()["adaptive_additive"]
    values = reference_table.values("adaptive_additive")
    np.testing.assert_allclose(stats.mean, values.mean(axis=0))
    np.testing.assert_allclose(stats.worst, values.max(axis=0))
    assert stats.runs == 4 and stats.failed == 0


def test_summary_has_column_headers_with_units_and_registry_names(
    base, reference_table
):
    from robust_ctrl.controllers.registry import label
    from robust_ctrl.model.units import dof_units

    text = reference_table.format_summary(
        dof_names=base.nominal.dof_names, units=dof_units(base.nominal.model)
    )
    lines = text.splitlines()
    # a header row: one column per joint, each with its IAE unit (eq. 71);
    # joint3 of the SCARA slides
    assert lines[1].split() == [
        "statistic",
        "joint1",
        "(rad",
        "s)",
        "joint2",
        "(rad",
        "s)",
        "joint3",
        "(m",
        "s)",
        "joint4",
        "(rad",
        "s)",
    ]
    for key in CONTROLLERS:
        at = lines.index(f"{label(key)}: 4 runs finished, 0 diverged or failed")
        mean = [float(v) for v in lines[at + 1].split()[1:]]
        assert lines[at + 1].split()[0] == "mean"
        values = reference_table.values(key)
        np.testing.assert_allclose(mean, values.mean(axis=0), rtol=1e-3)
        worst = [float(v) for v in lines[at + 4].split()[1:]]
        np.testing.assert_allclose(worst, values.max(axis=0), rtol=1e-3)
    with pytest.raises(ConfigurationError, match="must have 4 entries"):
        reference_table.format_summary(dof_names=["a"])


def test_help_says_how_the_default_draws_differ_from_the_paper(base, capsys):
    with pytest.raises(SystemExit):
        main(["montecarlo", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "link 4's included" in text and "scales with its mass" in text
    assert "Section 6 base" not in text
    # what it says is what the defaults draw: link 4's mass varies, and the
    # drawn plant's rotational inertia follows each link's mass
    draws = draw_conditions(UncertaintyDistribution(), base.nominal, 8, seed=0)
    assert np.ptp([d.mass[3] for d in draws]) > 0.01
    plant = problem_for(base, UncertaintyDistribution(), draws[0]).true.model
    nominal = base.nominal.model
    for joint in range(1, nominal.njoints):
        ratio = plant.inertias[joint].mass / nominal.inertias[joint].mass
        np.testing.assert_allclose(ratio, draws[0].mass[joint - 1], rtol=1e-12)
        np.testing.assert_allclose(
            plant.inertias[joint].inertia, ratio * nominal.inertias[joint].inertia
        )


def test_draws_are_reproducible_and_inside_the_distribution(base):
    a = draw_conditions(DISTRIBUTION, base.nominal, 20, seed=3)
    b = draw_conditions(DISTRIBUTION, base.nominal, 20, seed=3)
    assert all(np.array_equal(x.mass, y.mass) for x, y in zip(a, b))
    masses = np.array([d.mass for d in a])
    assert np.all((masses >= 0.85) & (masses <= 1.15))
    assert len({d.sensor_seed for d in a}) == 20


def test_campaign_with_diverging_draws_completes_and_reports_them(tmp_path):
    # Joint 4's zero-order-hold limit is about 6.4e-4 s with kd = 60 on the
    # nominal arm and scales with its inertia: at 6e-4 s, draws lighter than
    # about 0.94 x nominal diverge, heavier ones do not.
    base = PaperScenario(
        duration=1.0002, control_period=6e-4, physics_step=6e-4
    ).problem()
    wide = UncertaintyDistribution(mass=0.5, friction=0.0)
    out = tmp_path / "diverging.csv"
    result = run_campaign(base, wide, ("pd",), 8, seed=5, workers=1, out=out)
    failures = result.failures()
    finished = [r for r in result.rows if r["status"] == "ok"]
    assert failures and finished
    assert all(r["status"] == "diverged" and "joint4" in r["message"] for r in failures)
    assert all(float(r["mass_4"]) < 1.0 for r in failures)
    # the pre-run stability check warned about those draws; the rows keep it
    assert all("stability limit" in r["message"] for r in failures)
    with out.open() as handle:
        assert len(list(csv.DictReader(handle))) == 8


def test_interrupted_campaign_keeps_what_finished(base, tmp_path):
    out = tmp_path / "partial.csv"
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
            6,
            seed=1,
            workers=1,
            out=out,
            on_result=stop_after_two,
        )
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 2 * len(CONTROLLERS)


@pytest.mark.slow
def test_dask_cluster_gives_the_same_table_and_a_lost_worker_is_failed_rows(
    base, reference_table
):
    distributed = pytest.importorskip("distributed")
    import dask

    killed = []

    def kill_the_worker(rows):
        if not killed:
            (pid,) = client.run(os.getpid).values()
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    # no retry of a task whose worker died: it is reported (KilledWorker)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with distributed.LocalCluster(
            n_workers=1,
            threads_per_worker=1,
            host="127.0.0.1",
            dashboard_address=None,
            processes=True,
        ) as cluster:
            assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
            with distributed.Client(cluster) as client:
                result = run_campaign(
                    base,
                    DISTRIBUTION,
                    CONTROLLERS,
                    4,
                    seed=11,
                    executor=client.get_executor(),
                    on_result=kill_the_worker,
                )
    assert killed
    assert [(r["draw"], r["controller"]) for r in result.rows] == [
        (r["draw"], r["controller"]) for r in reference_table.rows
    ]
    lost = {r["draw"] for r in result.failures()}
    assert lost and 0 not in lost
    assert all("KilledWorker" in r["message"] for r in result.failures())
    ok = [r for r in result.rows if r["draw"] not in lost]
    assert ok == [r for r in reference_table.rows if r["draw"] not in lost]


def _exit_code(argv):
    """The CLI's exit code, whether main returns it or argparse exits."""
    try:
        return main(argv)
    except SystemExit as leave:
        return leave.code


def test_bad_campaign_input_is_refused_before_any_run(base, tmp_path):
    def refused(match, **kwargs):
        with pytest.raises(ConfigurationError, match=match):
            run_campaign(
                base,
                DISTRIBUTION,
                kwargs.pop("controllers", CONTROLLERS),
                kwargs.pop("runs", 2),
                **kwargs,
            )

    refused("runs must be", runs=0)
    refused("runs must be", runs=True)
    refused("workers must be", workers=0)
    refused("worker_retries must be a whole number >= 0", worker_retries=-1)
    refused("worker_retries must be a whole number >= 0", worker_retries=True)
    refused("worker_retries must be a whole number >= 0", worker_retries=1.0)
    refused(
        "worker_retries applies to run_campaign's own process pools",
        executor=ThreadPoolExecutor(1),
        worker_retries=1,
    )
    refused("controllers must be among", controllers=("lqr",))
    refused("each once", controllers=("pd", "pd"))
    refused("out: folder .* does not exist", out=tmp_path / "no" / "x.csv")
    refused(
        r"out: .* must end in one of \('.csv', '.parquet'\)", out=tmp_path / "x.txt"
    )
    refused("need an out file", resume=True)
    existing = tmp_path / "kept.csv"
    existing.write_text("someone's data\n")
    refused("kept.csv' exists; pass overwrite=True .* or resume=True", out=existing)
    refused("not both", out=existing, overwrite=True, resume=True)
    # refused without touching it, and a resume of a file that is not a
    # campaign table is refused too (its columns say so)
    refused("has not this campaign's columns", out=existing, resume=True)
    assert existing.read_text() == "someone's data\n"
    with pytest.raises(ValueError, match="mass must be in"):
        UncertaintyDistribution(mass=1.5)
    assert (
        _exit_code(["montecarlo", "--runs", "0", "--out", str(tmp_path / "a.csv")]) == 2
    )
    assert (
        _exit_code(
            [
                "montecarlo",
                "--runs",
                "2",
                "--workers",
                "-1",
                "--out",
                str(tmp_path / "a.csv"),
            ]
        )
        == 2
    )
    # the command makes a missing folder; one that cannot be made (its parent
    # is a file) is refused before any run
    (tmp_path / "afile").write_text("")
    assert (
        _exit_code(
            ["montecarlo", "--runs", "2", "--out", str(tmp_path / "afile" / "a.csv")]
        )
        == 2
    )
    assert not (tmp_path / "a.csv").exists()


def test_unreachable_scheduler_fails_within_seconds(tmp_path, capsys):
    import time

    start = time.monotonic()
    code = main(
        [
            "montecarlo",
            "--runs",
            "2",
            "--scheduler",
            "tcp://127.0.0.1:9",
            "--out",
            str(tmp_path / "a.csv"),
            "--no-progress",
        ]
    )
    assert code == 2
    assert time.monotonic() - start < 15.0
    assert "cannot reach tcp://127.0.0.1:9" in capsys.readouterr().err


def test_cli_campaign_writes_table_and_plot(tmp_path, capsys):
    out, png = tmp_path / "mc.csv", tmp_path / "mc.png"
    assert (
        main(
            [
                "montecarlo",
                "--runs",
                "2",
                "--workers",
                "1",
                "--duration",
                "0.1",
                "--controllers",
                "pd",
                "smc_sat",
                "--out",
                str(out),
                "--plot",
                str(png),
                "--no-progress",
            ]
        )
        == 0
    )
    assert "IAE per joint over the finished runs" in capsys.readouterr().out
    with out.open() as handle:
        assert len(list(csv.DictReader(handle))) == 4
    assert png.stat().st_size > 1000


def test_table_records_every_drawn_parameter(base, reference_table):
    draws = draw_conditions(DISTRIBUTION, base.nominal, 4, seed=11)
    for row in reference_table.rows:
        draw = draws[row["draw"]]
        for j in range(4):
            assert row[f"mass_{j + 1}"] == draw.mass[j]
            assert row[f"viscous_{j + 1}"] == draw.viscous[j]
            assert row[f"coulomb_{j + 1}"] == draw.coulomb[j]
            tau_d = draw.disturbance
            assert row[f"disturbance_amplitude_{j + 1}"] == tau_d.amplitude[j]
            assert row[f"disturbance_frequency_{j + 1}"] == tau_d.frequency[j]
            assert row[f"disturbance_phase_{j + 1}"] == tau_d.phase[j]
            assert row[f"initial_error_{j + 1}"] == draw.initial_error[j]
            assert 0.0 <= row[f"disturbance_amplitude_{j + 1}"] <= 2.0
            assert abs(row[f"initial_error_{j + 1}"]) <= 0.01
        assert row["payload"] == 0.0 and row["payload_frame"] == ""
        assert row["sensor_seed"] == draw.sensor_seed
        assert isinstance(row["sensor_seed"], int)
        assert row["position_noise"] == 1e-5 and row["velocity_noise"] == 0.0
        assert row["inertia_scaling"] == "with_mass"
        assert row["diverged_time"] is None and row["diverged_joint"] is None
    # no disturbance drawn: its columns are empty, not zeros
    quiet = draw_conditions(UncertaintyDistribution(), base.nominal, 1, seed=0)[0]
    parameters = draw_parameters(quiet, UncertaintyDistribution())
    assert parameters["disturbance_amplitude_1"] is None
    assert parameters["disturbance_phase_4"] is None


@pytest.mark.filterwarnings("ignore::robust_ctrl.errors.ControlPeriodWarning")
def test_metrics_only_campaign_equals_metrics_of_full_logs(base, reference_table):
    # the campaign records metrics only (streamed); the full logs of the same
    # draws, integrated afterwards by TrackingMetrics.from_log, must agree
    draws = draw_conditions(DISTRIBUTION, base.nominal, 4, seed=11)
    for draw in draws[:2]:
        problem = problem_for(base, DISTRIBUTION, draw)
        assert problem.options.record == "metrics"
        logs = problem.run_many(CONTROLLERS, record="full")
        for name, log in zip(CONTROLLERS, logs, strict=True):
            full = TrackingMetrics.from_log(log.t, log.e, log.tau)
            (row,) = [
                r
                for r in reference_table.rows
                if r["draw"] == draw.index and r["controller"] == name
            ]
            for metric in ROW_METRICS:
                stored = [row[f"{metric}_{j + 1}"] for j in range(4)]
                np.testing.assert_allclose(stored, getattr(full, metric), rtol=1e-12)


def test_parquet_table_holds_the_same_rows_as_csv(base, reference_table, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "mc.parquet"
    # draws are a prefix of a longer campaign's: the first two of the four
    result = run_campaign(
        base, DISTRIBUTION, CONTROLLERS, 2, seed=11, workers=1, out=out
    )
    assert result.rows == reference_table.rows[: 2 * len(CONTROLLERS)]
    loaded = read_campaign(out)
    assert loaded.rows == result.rows
    assert isinstance(loaded.rows[0]["draw"], int)
    assert not (tmp_path / "mc.parquet.partial.csv").exists()
    schema = pq.read_schema(out)
    assert str(schema.field("sensor_seed").type) == "int64"
    assert str(schema.field("iae_1").type) == "double"


def test_a_period_warning_lands_on_the_rows_of_the_law_it_names(base):
    # at 1e-4 s PD-SMC's layer (k / phi = 5000) runs past its ZOH limit and the
    # simulator warns, naming PDSlidingModeController; SMC (sgn) has no layer
    result = run_campaign(
        base, UncertaintyDistribution(), ("smc_sgn", "pd_smc"), 1, seed=3, workers=1
    )
    by_law = {r["controller"]: r["message"] for r in result.rows}
    assert "PDSlidingModeController" in by_law["pd_smc"]
    assert "exceeds the estimated zero-order-hold stability limit" in by_law["pd_smc"]
    # SlidingModeController is a part of the name PDSlidingModeController
    assert by_law["smc_sgn"] == ""


def test_each_row_carries_the_warnings_of_its_own_law_only(base):
    # smc_sgn and smc_sat are one class (SlidingModeController), and so are
    # adaptive_additive and adaptive_switching (AdaptivePDSMC): smc_sat's
    # layer warning and the switching reading's unbounded-layer warning
    # must stay on their own rows
    laws = ("smc_sgn", "smc_sat", "adaptive_additive", "adaptive_switching")
    together = run_campaign(base, UncertaintyDistribution(), laws, 1, seed=3, workers=1)
    by_law = {r["controller"]: r["message"] for r in together.rows}
    assert "for SlidingModeController" in by_law["smc_sat"]
    assert "nothing bounds" in by_law["adaptive_switching"]
    # the second path: each law in a campaign of its own, where no other
    # law's warning can reach its row
    for name in laws:
        (alone,) = run_campaign(
            base, UncertaintyDistribution(), (name,), 1, seed=3, workers=1
        ).rows
        assert by_law[name] == alone["message"], name


def _edited(source, target, edit):
    """The CSV ``source`` with ``edit(header, rows)`` applied, as ``target``."""
    with source.open(newline="") as handle:
        header, *rows = list(csv.reader(handle))
    header, rows = edit(header, rows)
    with target.open("w", newline="") as handle:
        csv.writer(handle, lineterminator="\n").writerows([header, *rows])
    return target


def test_reading_a_damaged_table_names_the_file_the_column_and_the_row(base, tmp_path):
    good = tmp_path / "good.csv"
    run_campaign(base, UncertaintyDistribution(), ("pd",), 2, seed=1, out=good)
    assert len(read_campaign(good).rows) == 2

    def without_iae_2(header, rows):
        gone = header.index("iae_2")
        return (
            [c for i, c in enumerate(header) if i != gone],
            [[v for i, v in enumerate(r) if i != gone] for r in rows],
        )

    def word_in(column, row, word):
        def edit(header, rows):
            rows[row][header.index(column)] = word
            return header, rows

        return edit

    cases = [
        (without_iae_2, ["lacks the column(s) ['iae_2']"]),
        (word_in("payload", 1, "heavy"), ["line 3", "'payload'", "'heavy'", "number"]),
        (word_in("draw", 0, "1.5"), ["line 2", "'draw'", "whole number"]),
        (word_in("status", 0, "fine"), ["row 1", "'status'", "'fine'"]),
        (word_in("iae_1", 1, ""), ["row 2", "ok run", "'iae_1'"]),
    ]
    for number, (edit, fragments) in enumerate(cases):
        damaged = _edited(good, tmp_path / f"damaged{number}.csv", edit)
        with pytest.raises(ConfigurationError) as caught:
            read_campaign(damaged)
        message = str(caught.value)
        assert str(damaged) in message
        for fragment in fragments:
            assert fragment in message, (fragment, message)
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    typed = pa.Table.from_pylist(
        [{**r, "payload": "heavy"} for r in read_campaign(good).rows]
    )
    parquet = tmp_path / "damaged.parquet"
    pq.write_table(typed, parquet)
    with pytest.raises(
        ConfigurationError, match=r"damaged\.parquet.*'payload'.*string"
    ):
        read_campaign(parquet)


def test_a_task_ships_no_geometry_of_a_mesh_robot():
    robot = RobotModel.from_example_robot_data("ur5")
    problem = TrackingProblem.for_robot(
        robot, control_period=1e-3, duration=0.1, controllers=["pd"]
    )
    # the UR5's meshes, in the study and in its design's copy of the arm,
    # weigh about 190 MB pickled: none of them may travel with a task
    assert len(pickle.dumps(problem)) > 50e6
    lean = lean_problem(problem)
    assert len(pickle.dumps(lean)) < 1e6
    assert lean.design.basis.nominal.visual_model is None
    assert lean.run("pd", record="metrics").metrics is not None
