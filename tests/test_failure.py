"""A campaign's failure rate: its exact interval, and a stop that holds its confidence.

The interval is checked against the binomial tails summed here with
``math.comb`` and inverted by bisection (no Beta quantile); the stop rule,
on real campaigns whose every draw passes (a spec of max |e| <= 100) or
fails (max |e| <= 1e-12), against the closed form of a bound with no
failure: 1 - (a / K)^(1/n).
"""

import itertools
import json
import math

import pytest

from robust_ctrl.campaign.failure import (
    FIRST_LOOK,
    LOOK_GROWTH,
    FailureTarget,
    failure_rate,
    planned_looks,
)
from robust_ctrl.campaign.montecarlo import run_campaign
from robust_ctrl.cli.main import main
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.paper.scenario import PaperScenario

DISTRIBUTION = UncertaintyDistribution(mass=0.1, initial_error=0.001)
PASSES = TrackingSpec(max_error=100.0)
FAILS = TrackingSpec(max_error=1e-12)
LAW = ("smc_sat",)


def _at_most(x, n, p):
    """P(X <= x) for X ~ Binomial(n, p), summed term by term."""
    return math.fsum(math.comb(n, k) * p**k * (1 - p) ** (n - k) for k in range(x + 1))


def _root(f, low=0.0, high=1.0):
    """The p in [low, high] where the increasing ``f`` crosses 0 (bisection)."""
    for _ in range(200):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if f(middle) < 0 else (low, middle)
    return 0.5 * (low + high)


@pytest.mark.parametrize(
    ("x", "n"),
    [(0, 1), (0, 10), (10, 10), (1, 1), (3, 200), (1, 50), (49, 50), (0, 299), (7, 7)],
)
def test_the_interval_is_the_inversion_of_the_binomial_tails(x, n):
    tail = 0.025
    rate = failure_rate(x, n)
    # high: the p at which x or fewer failures become as rare as the tail
    high = 1.0 if x == n else _root(lambda p: tail - _at_most(x, n, p))
    # low: the p at which x or more failures become as rare as the tail
    low = 0.0 if x == 0 else _root(lambda p: (1 - _at_most(x - 1, n, p)) - tail)
    assert rate.high == pytest.approx(high, abs=1e-10)
    assert rate.low == pytest.approx(low, abs=1e-10)
    assert rate.estimate == x / n and (rate.failures, rate.draws) == (x, n)
    assert rate.low <= rate.estimate <= rate.high


def test_no_failure_in_299_draws_bounds_the_rate_below_one_percent_at_one_look():
    # 1 - 0.99^n >= 0.95: at p = 1 %, no failure in n draws has chance <= 5 %
    assert 1 - 0.99**299 >= 0.95 > 1 - 0.99**298
    assert FailureTarget(0.01, (299,)).met(0, 299)
    assert not FailureTarget(0.01, (298,)).met(0, 298)


def test_the_looks_are_the_documented_geometric_schedule():
    expected = sorted({math.ceil(FIRST_LOOK * LOOK_GROWTH**k) for k in range(60)} - {0})
    for runs in (1, 16, 17, 400, 10_000):
        looks = planned_looks(runs)
        assert looks == (*[n for n in expected if n < runs], runs)
    assert len(planned_looks(10_000)) == 30


@pytest.fixture(scope="module")
def base():
    return PaperScenario(duration=0.02).problem()


def _stop_of_no_failure(target, runs):
    """The first look n with 1 - (a / K)^(1/n) < target (a = 5 %)."""
    looks = planned_looks(runs)
    level = 0.05 / len(looks)
    return next(n for n in looks if 1 - level ** (1 / n) < target)


def test_a_one_look_campaign_stops_at_299_clean_draws_and_not_at_298(base):
    one = run_campaign(
        base,
        DISTRIBUTION,
        LAW,
        299,
        workers=1,
        spec=PASSES,
        target_failure=FailureTarget(0.01, (299,)),
    )
    assert one.target.stopped and one.target.draws == 299
    short = run_campaign(
        base,
        DISTRIBUTION,
        LAW,
        298,
        workers=1,
        spec=PASSES,
        target_failure=FailureTarget(0.01, (298,)),
    )
    assert not short.target.stopped and short.target.draws == 298
    assert short.target.bounds["smc_sat"] == pytest.approx(1 - 0.05 ** (1 / 298))


@pytest.fixture(scope="module")
def stopped(base, tmp_path_factory):
    """A corrected campaign capped at 400 draws, on 1 and on 2 workers."""
    folder = tmp_path_factory.mktemp("target")
    results = {}
    for workers in (1, 2):
        out = folder / f"w{workers}.csv"
        results[workers] = (
            run_campaign(
                base,
                DISTRIBUTION,
                LAW,
                400,
                workers=workers,
                out=out,
                spec=PASSES,
                target_failure=0.02,
            ),
            out.read_bytes(),
        )
    return results


def test_the_corrected_stop_is_at_the_closed_form_and_any_worker_count_agrees(
    stopped,
):
    (one, table_one), (two, table_two) = stopped[1], stopped[2]
    expected = _stop_of_no_failure(0.02, 400)
    assert expected == 292  # ln(0.05 / 16) / ln(0.98) = 285.5, next look 292
    assert one.target.stopped and one.target.draws == expected
    assert two.target == one.target
    assert table_one == table_two
    assert sorted({r["draw"] for r in one.rows}) == list(range(expected))
    rate = one.failure_rates()["smc_sat"]
    assert (rate.failures, rate.draws) == (0, expected)
    # two-sided at 95 %: no failure in n draws, high = 1 - 0.025^(1/n)
    assert rate.high == pytest.approx(1 - 0.025 ** (1 / expected))
    assert "stopped at 292 draws" in one.format_summary()


def test_a_resume_under_the_target_gives_the_straight_table(base, stopped, tmp_path):
    _, table = stopped[1]
    lines = table.decode().splitlines(keepends=True)
    out = tmp_path / "resumed.csv"
    # a crash left the first 100 draws, some past the stop are not needed
    (tmp_path / "resumed.csv.partial.csv").write_text("".join(lines[:101]))
    resumed = run_campaign(
        base,
        DISTRIBUTION,
        LAW,
        400,
        workers=2,
        out=out,
        resume=True,
        spec=PASSES,
        target_failure=0.02,
    )
    assert out.read_bytes() == table
    assert resumed.target == stopped[1][0].target
    # resumed again, with nothing left to run: the same table
    again = run_campaign(
        base,
        DISTRIBUTION,
        LAW,
        400,
        workers=1,
        out=out,
        resume=True,
        spec=PASSES,
        target_failure=0.02,
    )
    assert again.rows == resumed.rows and out.read_bytes() == table


def test_a_campaign_that_fails_everywhere_reaches_its_cap_and_says_so(base):
    result = run_campaign(
        base, DISTRIBUTION, LAW, 20, workers=1, spec=FAILS, target_failure=0.5
    )
    assert not result.target.stopped and result.target.draws == 20
    assert result.target.bounds == {"smc_sat": 1.0}
    rate = result.failure_rates()["smc_sat"]
    assert (rate.failures, rate.draws, rate.estimate, rate.high) == (20, 20, 1.0, 1.0)
    # every draw failing: low = 0.025^(1/n)
    assert rate.low == pytest.approx(0.025 ** (1 / 20))
    text = result.format_summary()
    assert "the cap of 20 draws came first" in text and "above the target" in text


def test_failure_rates_count_diverged_and_failed_rows_and_need_a_verdict(base):
    judged = run_campaign(base, DISTRIBUTION, LAW, 3, workers=1, spec=PASSES)
    rows = [dict(r) for r in judged.rows]
    rows[0]["status"] = "diverged"
    rows[1]["status"], rows[1]["verdict"] = "failed", "fail"
    relabelled = type(judged)(rows, judged.controllers, judged.nv)
    assert relabelled.failure_rates()["smc_sat"].failures == 2
    unjudged = run_campaign(base, DISTRIBUTION, LAW, 2, workers=1)
    assert unjudged.failure_rates() == {}
    assert "Clopper-Pearson" not in unjudged.format_summary()


def test_bad_targets_are_refused_by_name_before_any_run(base, tmp_path):
    for bad in (0.0, 1.0, -0.1, math.nan):
        with pytest.raises(ConfigurationError, match="target_failure must be in"):
            run_campaign(base, DISTRIBUTION, LAW, 5, spec=PASSES, target_failure=bad)
    with pytest.raises(ConfigurationError, match="target_failure needs a spec"):
        run_campaign(base, DISTRIBUTION, LAW, 5, target_failure=0.01)
    with pytest.raises(ConfigurationError, match="last look must be the cap"):
        run_campaign(
            base,
            DISTRIBUTION,
            LAW,
            5,
            spec=PASSES,
            target_failure=FailureTarget(0.01, (4,)),
        )
    with pytest.raises(ConfigurationError, match="looks must be increasing"):
        FailureTarget(0.01, (5, 5))
    with pytest.raises(ConfigurationError, match="failures must be"):
        failure_rate(3, 2)


def _cli(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as leave:
        code = leave.code
    return code, capsys.readouterr()


def test_the_cli_reports_the_rate_and_the_stop_in_text_and_json(tmp_path, capsys):
    out = tmp_path / "mc.csv"
    common = ["montecarlo", "--out", str(out), "--controllers", "smc_sat"]
    common += ["--duration", "0.02", "--mass", "0.1", "--no-progress"]
    code, seen = _cli(
        [
            *common,
            "--runs",
            "20",
            "--spec",
            "max_error=1e-12",
            "--target-failure",
            "0.5",
            "--json",
            "-",
            "--workers",
            "1",
        ],
        capsys,
    )
    assert code == 0, seen.err
    data = json.loads(seen.out)
    assert data["target"]["stopped"] is False and data["target"]["draws"] == 20
    assert data["target"]["correction"] == "bonferroni"
    assert data["laws"]["smc_sat"]["failure"]["failures"] == 20
    assert "the cap of 20 draws came first" in seen.err
    assert "20 of 20 draws fail" in seen.err
    for argv, option in (
        (
            [*common, "--runs", "5", "--target-failure", "0.01", "--overwrite"],
            "--target-failure needs --spec",
        ),
        (
            [*common, "--runs", "5", "--target-failure", "1.5", "--overwrite"],
            "--target-failure",
        ),
    ):
        code, seen = _cli(argv, capsys)
        assert code == 2
        (line,) = seen.err.strip().splitlines()
        assert option in line


def test_the_looks_never_repeat_and_end_at_the_cap():
    for runs in range(1, 200):
        looks = planned_looks(runs)
        assert looks[-1] == runs
        assert all(b > a for a, b in itertools.pairwise(looks))
