"""Worst cases, margins and verification, each held to something independent."""

import csv
import dataclasses
import itertools
import json
import math
import subprocess
import sys
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from robust_ctrl.analysis.bounds import mismatch_along_reference
from robust_ctrl.campaign.draw import draw_conditions, problem_for, run_draw
from robust_ctrl.campaign.montecarlo import read_campaign, run_campaign
from robust_ctrl.campaign.table import ROW_METRICS, TABLE_FORMAT
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.simulation import simulate_many
from robust_ctrl.errors import ConfigurationError, DesignWarning
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import UncertaintyDistribution, scale_links
from robust_ctrl.robustness import (
    TrackingSpec,
    UncertaintyBox,
    robustness_margin,
    sufficient_margin,
    verify,
    worst_case,
)
from robust_ctrl.robustness.search import monte_carlo

LINK = (
    '<inertial><origin xyz="0.15 0 0"/><mass value="{m}"/>'
    '<inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial>'
)
# a two-link arm in a vertical plane (gravity acts), viscous and Coulomb
# friction on both joints, armature declared: small enough for many runs
ARM = f"""<robot name="vertical_arm">
  <link name="base"/>
  <link name="upper">{LINK.format(m=2.0)}</link>
  <link name="fore">{LINK.format(m=1.0)}</link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <axis xyz="0 1 0"/><dynamics damping="0.5" friction="0.3"/>
    <limit effort="60" lower="-3" upper="3" velocity="5"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="fore"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 1 0"/><dynamics damping="0.2" friction="0.1"/>
    <limit effort="30" lower="-3" upper="3" velocity="5"/></joint>
</robot>"""
BOX = UncertaintyDistribution(mass=0.3, friction=0.3, inertia_scaling="none")


@pytest.fixture(scope="module")
def arm():
    return RobotModel.from_urdf_string(ARM).with_armature(0.01)


@pytest.fixture(scope="module")
def problem(arm):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignWarning)
        return TrackingProblem.for_robot(
            arm,
            uncertainty=BOX,
            control_period=1e-3,
            duration=1.0,
            controllers=["pd", "smc_sat", "pd_smc"],
        )


def settled_errors(problem, law, members):
    """Max settled |e| of each member's run, through the public API alone."""
    plants = [dataclasses.replace(problem, true=m).plant() for m in members]
    outcomes = simulate_many(
        plants,
        [problem.controller(law) for _ in members],
        problem.reference,
        problem.duration,
        options=problem.options.replace(record="metrics"),
    )
    return np.array([o.metrics.settled_max_error.max() for o in outcomes])


def member(arm, unit, box=BOX):
    """The arm at unit coordinates (mass 1, mass 2, viscous 1, 2, Coulomb 1, 2)."""
    factors = 1.0 + box.mass * (2.0 * np.asarray(unit) - 1.0)
    return scale_links(
        arm, factors[:2], factors[2:4], factors[4:], inertia_scaling="none"
    )


@pytest.fixture(scope="module")
def enumerated(arm, problem):
    """PD's settled error on every vertex of the 6-parameter box, enumerated."""
    vertices = [np.array(v, dtype=float) for v in itertools.product((0, 1), repeat=6)]
    values = settled_errors(problem, "pd", [member(arm, v) for v in vertices])
    return vertices, values


def test_the_box_names_every_drawn_parameter_as_the_table_does(arm):
    box = UncertaintyBox.of(BOX, arm)
    assert box.names == (
        "mass_1",
        "mass_2",
        "viscous_1",
        "viscous_2",
        "coulomb_1",
        "coulomb_2",
    )
    assert np.allclose(box.lower, 0.7) and np.allclose(box.upper, 1.3)
    assert box.largest_alpha == pytest.approx(0.999 / 0.3)
    half = box.scaled(0.5, arm)
    assert np.allclose(half.lower, 0.85) and half.names == box.names
    frictionless = arm.copy()
    frictionless.model.damping[:] = 0.0
    assert UncertaintyBox.of(BOX, frictionless).names == (
        "mass_1",
        "mass_2",
        "coulomb_1",
        "coulomb_2",
    )
    with pytest.raises(ConfigurationError, match=r"alpha must be in \[0, 3.33"):
        UncertaintyBox.of(BOX, arm, 3.4)


def test_the_worst_vertex_found_by_enumeration_is_found_by_the_search(
    arm, problem, enumerated
):
    vertices, values = enumerated
    worst = int(np.argmax(values))
    top = vertices[worst]
    # the metric is monotone along every axis through the worst vertex (checked,
    # not assumed): so the worst of the box is that vertex
    for axis in range(6):
        line = np.linspace(1.0 - top[axis], top[axis], 5)
        points = [np.where(np.arange(6) == axis, x, top) for x in line]
        along = settled_errors(problem, "pd", [member(arm, p) for p in points])
        assert np.all(np.diff(along) >= -1e-12 * along.max()), (axis, along)
    found = worst_case(problem, "pd", BOX, budget=40, seed=3)
    # the last run snaps the worst onto its faces, unless it is there already
    assert 39 <= found.evaluations <= 40
    assert found.value >= 0.99 * values[worst]
    assert found.value <= values[worst] * (1 + 1e-9)
    # the member it names is re-simulated through the public API to the last bit
    assert found.problem.run("pd").metrics.settled_max_error.max() == found.value
    again = dataclasses.replace(problem, true=found.model).run("pd", record="metrics")
    assert again.metrics.settled_max_error.max() == found.value
    assert settled_errors(problem, "pd", [found.model])[0] == found.value
    # the same seed gives the same search
    twice = worst_case(problem, "pd", BOX, budget=40, seed=3)
    assert twice.value == found.value and twice.parameters == found.parameters
    assert set(found.parameters) >= set(found.box.names)


def test_the_search_beats_monte_carlo_at_the_same_budget(arm, problem, enumerated):
    _, values = enumerated
    found = worst_case(problem, "pd", BOX, budget=24, seed=0)
    draws = monte_carlo(problem, "pd", BOX, runs=24, seed=0)
    assert len(draws) == 24 and all(d.row["status"] == "ok" for d in draws)
    sampled = max(d.value for d in draws)
    assert found.value >= sampled
    # the first 8 of 24 draws are the campaign of 8 (the same seed)
    eight = monte_carlo(problem, "pd", BOX, runs=8, seed=0)
    assert [d.value for d in eight] == [d.value for d in draws[:8]]
    # Monte Carlo's worst is a member of the box: never above its worst vertex
    assert sampled <= values.max() * (1 + 1e-9)


def test_a_generation_split_over_an_executor_gives_the_same_search(problem):
    alone = worst_case(problem, "pd", BOX, budget=20, seed=1)
    with ThreadPoolExecutor(2) as pool:
        spread = worst_case(
            problem, "pd", BOX, budget=20, seed=1, executor=pool, task_size=3
        )
    assert spread.value == alone.value
    assert [e.value for e in spread.trace] == [e.value for e in alone.trace]


def test_the_margin_holds_at_its_alpha_and_breaks_above_it(arm, problem):
    nominal = problem.run("pd", record="metrics").metrics.settled_max_error
    # room for some uncertainty, not for all of it
    spec = TrackingSpec(max_error=1.3 * nominal, settle_time=0.5, max_saturation=0.05)
    margin = robustness_margin(problem, "pd", BOX, spec, budget=12, steps=3)
    assert 0.0 < margin.alpha < margin.largest_alpha
    assert margin.passing is not None and margin.breaking is not None
    assert margin.breaking.box.alpha > margin.alpha
    held = margin.passing.problem.run("pd")
    broken = margin.breaking.problem.run("pd")
    assert spec.verdict(held.metrics).passed
    assert not spec.verdict(broken.metrics).passed
    assert spec.violation(broken.metrics) == margin.breaking.value
    assert margin.evaluations == sum(w.evaluations for w in margin.searches)
    assert [a for a, _, _ in margin.steps][:2] == [0.0, 1.0]
    assert "alpha found" in str(margin)


def test_the_sufficient_margin_holds_on_every_vertex_of_its_box(arm, problem):
    sufficient = sufficient_margin(problem, "smc_sat")
    assert sufficient.bound == "mismatch" and 0.0 < sufficient.alpha
    k = problem.design.parameters("smc_sat")["k"]
    times = problem.design.basis.times
    nominal = problem.nominal_model()
    # brute force, outside the design's affine bounds: the true minus nominal
    # inverse dynamics of every vertex member, along the reference
    box = dataclasses.replace(
        BOX, mass=sufficient.alpha * BOX.mass, friction=sufficient.alpha * BOX.friction
    )
    worst = np.zeros(2)
    for v in itertools.product((0, 1), repeat=6):
        plant = dataclasses.replace(problem, true=member(arm, v, box)).plant()
        gap = mismatch_along_reference(plant, nominal, problem.reference, times)
        worst = np.maximum(worst, np.abs(gap).max(axis=0))
    assert np.all(worst < k)
    assert "sufficient (continuous time) >=" in str(sufficient)
    assert sufficient_margin(problem, "pd").alpha is None


def test_campaign_rows_carry_their_verdict(arm, problem, tmp_path):
    spec = TrackingSpec(max_error=1e-3, settle_time=0.5)
    base = dataclasses.replace(problem, spec=spec)
    draw = draw_conditions(BOX, arm, 3, seed=5)[2]
    (row,) = run_draw(base, BOX, draw, ("pd",))
    alone = problem_for(base, BOX, draw).run("pd")
    verdict = spec.verdict(alone.metrics, arm.dof_names)
    assert row["verdict"] == ("pass" if verdict.passed else "fail")
    assert row["spec_value"] == verdict.value
    assert row["spec_reason"] == "; ".join(verdict.reasons)
    assert row["table_format"] == TABLE_FORMAT and row["settle_time"] == 0.5
    for metric in ROW_METRICS:
        assert row[f"{metric}_1"] == getattr(alone.metrics, metric)[0]
    # a table of the layout before this one is not continued, in one line
    out = tmp_path / "mc.csv"
    with ThreadPoolExecutor(1) as pool:
        run_campaign(base, BOX, ("pd",), 2, executor=pool, out=out)
    table = read_campaign(out)
    assert {r["verdict"] for r in table.rows} <= {"pass", "fail"}
    with out.open(newline="") as handle:
        stored = list(csv.DictReader(handle))
    added = ("settled_max_error", "saturation", "position_excess", "velocity_excess")
    new = {"table_format", "settle_time", "spec", "verdict", "spec_value"}
    new |= {"spec_reason"} | {c for c in stored[0] if c.startswith(added)}
    old = tmp_path / "old.csv"
    with old.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, [c for c in stored[0] if c not in new])
        writer.writeheader()
        writer.writerows({k: v for k, v in r.items() if k not in new} for r in stored)
    with (
        ThreadPoolExecutor(1) as pool,
        pytest.raises(ConfigurationError, match=r"older layout .* pass overwrite=True"),
    ):
        run_campaign(base, BOX, ("pd",), 2, executor=pool, out=old, resume=True)


def test_verify_redesigns_a_failing_law_and_says_what_changed(arm, problem):
    spec = TrackingSpec(max_error=1e-9, settle_time=0.5)
    result = verify(problem, spec, ["smc_sat"], budget=6, rounds=2)
    assert result.met == {"smc_sat": False}
    rounds = [r for r in result.rounds if r.law == "smc_sat"]
    assert len(rounds) == 2 and rounds[1].design_alpha == 1.5
    assert "k" in rounds[1].changed and rounds[1].changed["k"] > 0.0
    assert "NOT met at this rate after 2 rounds" in str(result)
    assert (
        result.problem.design.parameters("smc_sat")["k"][0]
        > problem.design.parameters("smc_sat")["k"][0]
    )
    easy = TrackingSpec(max_error=1.0, settle_time=0.5)
    assert verify(problem, easy, ["pd"], budget=4).met == {"pd": True}


def test_bad_search_input_is_refused_naming_it(problem):
    for call, match in (
        (lambda: worst_case(problem, "lqr"), "law must be one of"),
        (lambda: worst_case(problem, "pid"), "not in the problem's design"),
        (lambda: worst_case(problem, "pd", budget=0), "budget must be a whole number"),
        (lambda: worst_case(problem, "pd", metric="rms"), "metric must be one of"),
        (lambda: worst_case(problem, "pd", metric="violation"), "needs a spec"),
        (lambda: worst_case(problem, "pd", alpha=-1.0), "alpha must be in"),
        (
            lambda: robustness_margin(dataclasses.replace(problem, spec=None), "pd"),
            "needs a spec",
        ),
        (lambda: robustness_margin(problem, "pd", steps=-1), "steps must be"),
        (lambda: robustness_margin(problem, "pd", budget=0), "budget must be"),
        (lambda: worst_case(problem, "pd", seed=-1), "seed must be"),
        (lambda: worst_case(problem, "pd", seed=1.5), "seed must be"),
        (lambda: worst_case(problem, "pd", alpha="1"), "alpha must be a finite"),
        (lambda: worst_case(problem, "pd", start=[np.zeros(3)]), r"start\[i\]"),
        (lambda: worst_case(problem, "pd", uncertainty={"mass": 0.1}), "uncertainty"),
        (lambda: robustness_margin(problem, "pd", tolerance="x"), "tolerance"),
        (lambda: verify(problem, controllers="pd"), r"pass \['pd'\]"),
        (lambda: verify(problem, widen="2"), "widen must be"),
    ):
        with pytest.raises((ConfigurationError, TypeError), match=match):
            call()
    # a settle time past the end of the runs would judge nothing settled
    late = TrackingSpec(max_error=0.01, settle_time=2.0)
    with pytest.raises(
        ConfigurationError, match=r"settle_time \(2 s\) must not be past"
    ):
        worst_case(problem, "pd", BOX, late, budget=2)
    assert worst_case(problem, "pd", budget=np.int64(2)).evaluations == 2


def test_a_one_parameter_box_is_searched_on_a_grid_of_new_points(arm, problem):
    payload = UncertaintyDistribution(
        mass=0.0, friction=0.0, payload_frame="fore", payload_mass=1.0
    )
    found = worst_case(problem, "pd", payload, budget=6)
    units = [float(e.unit[0]) for e in found.trace]
    assert len(units) == len(set(units)) == 6
    assert {0.0, 1.0} <= set(units)
    # nearly massless links: the box still holds alpha = 1, as declared
    wide = UncertaintyBox.of(UncertaintyDistribution(mass=0.9995, friction=0.0), arm)
    assert wide.largest_alpha == 1.0 and np.allclose(wide.lower[:2], 0.0005)


def test_a_diverging_member_scores_inf_and_ends_the_search(arm):
    spec = TrackingSpec(max_error=0.01, settle_time=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignWarning)
        fast = TrackingProblem.for_robot(
            arm,
            uncertainty=BOX,
            control_period=1e-3,
            duration=1.0,
            controllers=["pd"],
            # T kd lambda_max(M^-1) is 2.1 on the lightest arm (unstable under
            # zero-order hold) and 1.8 on the heaviest
            parameters={"pd": {"kd": np.full(2, 28.0), "kp": np.full(2, 100.0)}},
            check_period=False,
            # unclipped: a saturated torque would hold the unstable mode in a
            # limit cycle instead of letting it diverge
            effort_limits=False,
        )
    assert fast.run("pd", record="metrics").metrics is not None  # nominal holds
    found = worst_case(fast, "pd", BOX, spec, budget=30)
    assert math.isinf(found.value) and found.row["status"] == "diverged"
    assert found.parameters["mass_1"] < 1.0 and found.parameters["mass_2"] < 1.0
    assert found.evaluations < 30
    assert found.passed is False


def _cli(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "robust_ctrl.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


def test_the_robustness_command_prints_and_writes_its_table(tmp_path):
    out = tmp_path / "r.json"
    done = _cli(
        "robustness",
        "--controllers",
        "smc_sat",
        "--budget",
        "4",
        "--steps",
        "1",
        "--duration",
        "0.2",
        "--no-progress",
        "--json",
        str(out),
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert "alpha found" in done.stdout and "SMC (sat)  " in done.stdout
    data = json.loads(out.read_text())
    entry = data["laws"]["smc_sat"]
    assert entry["evaluations"] >= 4 and entry["monte_carlo"][0]["runs"] == 4
    assert data["spec"].startswith("max |e| <=")
    for args, match in (
        (("--spec", "max_eror=1"), "unknown key 'max_eror'"),
        (("--spec", "settle_time=5"), "settle_time (5 s) must be shorter"),
        (("--spec", "max_error=[1 2]"), "max_error has 2 values; the arm has 4"),
        (("--budget", "0"), "--budget"),
    ):
        bad = _cli("robustness", "--duration", "0.2", *args, cwd=tmp_path)
        assert bad.returncode == 2, (args, bad.stderr)
        assert match in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
