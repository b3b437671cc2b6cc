"""The readings of the paper: SMC's friction option, the verdicts, the variations."""

import json
import time

import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.controllers.base import TrackingState
from robust_ctrl.controllers.smc import SlidingModeController
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.nominal import NominalModel
from robust_ctrl.paper.readings import (
    ALL_READINGS,
    DEFAULT_READING,
    LAWS,
    Reading,
    format_readings,
    readings_to_json,
    run_readings,
)
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.reference.base import ReferencePoint

# Table 3 of the paper, IAE per link, as printed (docs/paper.md)
PAPER_PROPOSED = np.array([0.0122, 0.0176, 0.0031, 0.0017])
PAPER_SMC = np.array([0.0142, 0.0197, 0.0052, 0.0030])
SHORT = 0.5  # s: long enough for every law to leave its initial state


def random_tracking_state(rng):
    q = rng.uniform(-1.0, 1.0, 4)
    dq = rng.uniform(-1.0, 1.0, 4)
    dq[1] = 0.0  # sgn(0) = 0: no Coulomb torque on a joint at rest
    ref = ReferencePoint(
        q + rng.uniform(-0.1, 0.1, 4),
        dq + rng.uniform(-0.5, 0.5, 4),
        rng.uniform(-1.0, 1.0, 4),
    )
    return TrackingState(0.0, q, dq, ref, ref.q - q, ref.dq - dq)


def test_smc_without_friction_compensation_is_rnea_of_the_nominal_model(scara, rng):
    smc = SlidingModeController(
        NominalModel(scara), gamma=5.0, friction_compensation="none"
    )
    data = scara.model.createData()
    for _ in range(20):
        x = random_tracking_state(rng)
        ddq = x.reference.ddq + 5.0 * x.de
        expected = pin.rnea(scara.model, data, x.q, x.dq, ddq)
        np.testing.assert_allclose(smc.equivalent_control(x), expected, atol=1e-12)


def test_smc_nominal_friction_adds_exactly_v_dq_plus_h_sgn_dq(scara, rng):
    nominal = NominalModel(scara)
    with_friction = SlidingModeController(nominal, friction_compensation="nominal")
    without = SlidingModeController(nominal, friction_compensation="none")
    v, h = np.array(scara.model.damping), np.array(scara.model.friction)
    for _ in range(20):
        x = random_tracking_state(rng)
        friction = v * x.dq + h * np.sign(x.dq)
        np.testing.assert_allclose(
            with_friction.equivalent_control(x) - without.equivalent_control(x),
            friction,
            atol=1e-12,
        )


def test_smc_default_compensates_the_nominal_friction(scara, rng):
    nominal = NominalModel(scara)
    x = random_tracking_state(rng)
    default = SlidingModeController(nominal).compute(x)
    explicit = SlidingModeController(nominal, friction_compensation="nominal")
    np.testing.assert_array_equal(default, explicit.compute(x))


def test_smc_rejects_an_unknown_friction_compensation(scara):
    with pytest.raises(ConfigurationError, match=r"friction_compensation.*'nominal'"):
        SlidingModeController(NominalModel(scara), friction_compensation="coulomb")


def test_a_reading_refuses_what_it_may_not_change():
    with pytest.raises(ConfigurationError, match="duration"):
        Reading("long", "a longer run", scenario={"duration": 10.0})
    with pytest.raises(ConfigurationError, match="coulomb_sign"):
        Reading("odd", "an unknown timing", scenario={"coulomb_sign": "per_run"})
    with pytest.raises(ConfigurationError, match="proposed"):
        Reading("other", "another law", proposed="pid")
    problem = DEFAULT_READING.paper_scenario(0.01).problem()
    with pytest.raises(ConfigurationError, match=r"'loud'.*gain"):
        Reading("loud", "a bigger SMC", smc={"gain": 20.0}).controllers(problem)


def test_run_readings_refuses_repeated_names_and_bad_durations():
    with pytest.raises(ConfigurationError, match="distinct"):
        run_readings([DEFAULT_READING, DEFAULT_READING], duration=SHORT)
    with pytest.raises(ConfigurationError, match="duration"):
        run_readings([DEFAULT_READING], duration=0.0)


@pytest.fixture(scope="module")
def short_run():
    start = time.perf_counter()
    result = run_readings(ALL_READINGS, duration=SHORT)
    return result, time.perf_counter() - start


def test_the_progress_bar_ticks_once_per_reading(capsys):
    run_readings(ALL_READINGS[:2], duration=SHORT, progress=True)
    shown = capsys.readouterr().err
    assert "readings" in shown and "2/2" in shown


def test_a_short_run_of_every_reading_runs_them_all_in_order(short_run):
    result, wall = short_run
    assert [o.reading.name for o in result.outcomes] == [r.name for r in ALL_READINGS]
    assert 0.0 < result.wall_time <= wall


def test_every_verdict_follows_from_the_runs_numbers(short_run):
    result, _ = short_run
    for o in result.outcomes:
        done = {law: r.metrics for law, r in o.runs.items() if r.metrics is not None}
        assert {"smc", o.reading.proposed} <= set(done), o.reading.name
        iae = {law: m.iae for law, m in done.items()}
        mine, smc = iae[o.reading.proposed], iae["smc"]
        adaptive = [iae[a] for a in ("additive", "switching_gain") if a in iae]
        c1 = all(min(a[j] for a in adaptive) < smc[j] for j in range(4))
        ratio = sum(mine) / sum(smc)
        ours = np.concatenate([mine, smc])
        paper = np.concatenate([PAPER_PROPOSED, PAPER_SMC])
        c3 = all(1 / 3 <= a / b <= 3 for a, b in zip(ours, paper, strict=True))
        tv = done[o.reading.proposed].tv
        c4 = all(tv[j] < done["smc"].tv[j] for j in range(4))
        v = o.verdicts
        assert (v["C1"].holds, v["C2"].holds, v["C3"].holds, v["C4"].holds) == (
            c1,
            0.2 <= ratio <= 0.4,
            c3,
            c4,
        ), o.reading.name
        assert v["C2"].value == pytest.approx(ratio, rel=1e-12)
        assert o.links_won("additive") == [
            j + 1 for j in range(4) if iae["additive"][j] < smc[j]
        ]


def test_a_run_that_ends_early_is_recorded_and_named_in_the_verdict(short_run):
    result, _ = short_run
    # L x 100 in the switching-gain reading: rho_hat / phi grows past what a
    # 1e-4 s zero-order hold can hold, and joint 4 runs away
    outcome = result.outcome("rate_x100")
    failed = outcome.runs["switching_gain"]
    assert failed.metrics is None and "joint4" in failed.diverged
    assert outcome.verdicts["C1"].note == "without switching_gain"
    assert "rate_x100 / switching_gain: simulation diverged" in format_readings(result)


def test_the_paper_row_checks_table_3_itself(short_run):
    result, _ = short_run
    paper = result.paper
    # Table 3 has the proposed law ahead on every link, by 0.57-0.89
    assert paper["C1"].holds
    assert paper["C1"].value == pytest.approx(max(PAPER_PROPOSED / PAPER_SMC))
    # ... but its sums are 0.0346 / 0.0421, nowhere near "about 30 %"
    assert paper["C2"].value == pytest.approx(0.0346 / 0.0421)
    assert not paper["C2"].holds
    assert paper["C3"].holds and paper["C3"].value == pytest.approx(1.0)
    assert paper["C4"].holds is None


def test_each_reading_changes_only_what_it_declares(short_run):
    result, _ = short_run
    default = result.outcome("default")

    def iae(name, law):
        return result.outcome(name).runs[law].metrics.iae

    def equal(name, law):
        return np.array_equal(iae(name, law), iae("default", law))

    # the switching-gain reading judges another law of the same runs
    assert all(equal("switching_gain", law) for law in LAWS)
    # SMC readings change SMC only, bit for bit
    for name in ("smc_friction_none", "smc_sat"):
        assert not equal(name, "smc"), name
        assert equal(name, "additive") and equal(name, "switching_gain"), name
    # the adaptation rate changes both adaptive laws, not SMC
    assert equal("rate_x100", "smc")
    assert not equal("rate_x100", "additive")
    # scenario readings: the scenario differs from the default's in exactly
    # the fields each declares, and every law sees it
    base = PaperScenario(duration=SHORT).conditions()
    for reading in ALL_READINGS:
        changed = reading.paper_scenario(SHORT).conditions()
        differs = {k for k in base if k not in ("q0", "dq0") and base[k] != changed[k]}
        assert differs == set(reading.scenario), reading.name
        if reading.scenario:
            assert not any(equal(reading.name, law) for law in LAWS), reading.name
    assert default.reading.scenario == {}


def test_the_table_and_json_carry_every_reading(short_run):
    result, _ = short_run
    text = format_readings(result)
    data = json.loads(json.dumps(readings_to_json(result), allow_nan=False))
    assert [r["name"] for r in data["readings"]] == [r.name for r in ALL_READINGS]
    for o, entry in zip(result.outcomes, data["readings"], strict=True):
        row = next(
            line for line in text.splitlines() if line.startswith(o.reading.name)
        )
        for claim, verdict in o.verdicts.items():
            assert verdict.cell() in row
            assert entry["verdicts"][claim]["holds"] == verdict.holds
        assert entry["runs"]["smc"]["iae"] == o.runs["smc"].metrics.iae.tolist()
        for law, run in o.runs.items():
            assert (entry["runs"][law]["iae"] is None) == (run.metrics is None)
    assert data["paper"]["verdicts"]["C4"]["value"] is None
