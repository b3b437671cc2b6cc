import csv
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from robust_ctrl.cli import main
from robust_ctrl.montecarlo import (
    UncertaintyDistribution,
    draw_conditions,
    read_campaign,
    run_campaign,
)
from robust_ctrl.paper import PaperScenario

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
    base = PaperScenario(duration=1.0, control_period=6e-4, physics_step=6e-4).problem()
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
def test_dask_local_cluster_gives_the_same_table(base, reference_table):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2,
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
            )
    assert result.rows == reference_table.rows


def test_bad_campaign_input_is_refused(base, tmp_path, capsys):
    with pytest.raises(ValueError, match="runs must be"):
        run_campaign(base, DISTRIBUTION, CONTROLLERS, 0)
    with pytest.raises(ValueError, match="workers must be"):
        run_campaign(base, DISTRIBUTION, CONTROLLERS, 2, workers=0)
    with pytest.raises(ValueError, match="controllers must be among"):
        run_campaign(base, DISTRIBUTION, ("lqr",), 2)
    with pytest.raises(OSError, match="cannot write"):
        run_campaign(base, DISTRIBUTION, CONTROLLERS, 2, out=tmp_path / "no" / "x.csv")
    with pytest.raises(ValueError, match="mass must be in"):
        UncertaintyDistribution(mass=1.5)
    assert main(["montecarlo", "--runs", "0", "--out", str(tmp_path / "a.csv")]) == 2
    assert (
        main(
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
    assert (
        main(["montecarlo", "--runs", "2", "--out", str(tmp_path / "no" / "a.csv")])
        == 2
    )
    assert "cannot write" in capsys.readouterr().err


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
    assert "IAE per joint over the campaign" in capsys.readouterr().out
    with out.open() as handle:
        assert len(list(csv.DictReader(handle))) == 4
    assert png.stat().st_size > 1000
