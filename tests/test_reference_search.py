"""The worst case over the reference: which trajectory breaks a law (issue 30, item 2).

Real searches on the paper's SCARA (2 s runs, its default laws and gains,
its declared box), the reference's amplitude and frequency searched beside
the plant's parameters.
"""

import csv
import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from robust_ctrl.analysis.report import DesignReport
from robust_ctrl.campaign.draw import gains_fingerprint
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.reference.joint_space import Quintic
from robust_ctrl.robustness.reference_box import ReferenceBox, check_bounds
from robust_ctrl.robustness.search import worst_case
from robust_ctrl.robustness.study import _value, run_study

BOX = {"amplitude": (0.5, 1.5), "frequency": (0.5, 2.0)}
# a law whose worst the reference search moves past the spec: measured
# (docs/guides/robustness.md), not derived; what is derived is asserted below
LAW = "pd_super_twisting"
# the laws and seeds for which it holds at budget 16: PD-SMC (one of the
# command's default laws) leaves joint 3's limit on a reference brushing it,
# PD-ST-SMC misses joint 4's accuracy on a larger, slower motion
BROKEN = ("pd_smc", "pd_super_twisting")


@pytest.fixture(scope="module")
def problem():
    return PaperScenario(duration=2.0).problem()


@pytest.fixture(scope="module")
def spec(problem):
    # the nominal motion's default spec, evaluated once and held
    return problem.design.default_spec()


def _feasible(problem, reference):
    basis = problem.design.basis
    check = DesignReport(
        "check", basis.rebuilt(reference, basis.uncertainty), {}, basis.physics_step()
    )
    return check.infeasibility_error(torque=problem.effort_limits) is None


# Section 6's gains are past the zero-order-hold limit on joint 4 at the
# paper's period (docs/guides/robustness.md): a run says so
@pytest.mark.filterwarnings("ignore::robust_ctrl.errors.ControlPeriodWarning")
@pytest.mark.parametrize("law", BROKEN)
def test_a_trajectory_in_the_box_breaks_a_law_the_fixed_reference_does_not(
    problem, spec, law
):
    fixed = worst_case(problem, law, None, spec, budget=16, seed=0)
    assert fixed.reference == {} and fixed.refused == 0
    assert fixed.passed and fixed.value <= 1.0
    references = ReferenceBox.of(BOX, problem)
    # the fixed search's worst member, on the nominal reference (inside the
    # box), is the reference search's first: the box's worst is then at
    # least as bad, by construction
    worst_unit = max(fixed.trace, key=lambda e: e.value).unit
    start = np.concatenate([worst_unit, references.anchor()])
    found = worst_case(
        problem, law, None, spec, budget=16, seed=0, start=[start], reference_box=BOX
    )
    assert found.value >= fixed.value
    assert found.passed is False and found.value > 1.0
    # the worst member again, run from its problem, judged by the held spec
    again = found.problem.run(law)
    assert spec.violation(again.metrics) == found.value
    assert not spec.verdict(again.metrics).passed
    # its reference is the nominal one's shape with the factors reported
    nominal, member = problem.reference, found.problem.reference
    a, w = (
        found.reference["reference_amplitude"],
        found.reference["reference_frequency"],
    )
    assert 0.5 <= a <= 1.5 and 0.5 <= w <= 2.0
    np.testing.assert_allclose(member.amplitude, a * nominal.amplitude, rtol=1e-12)
    np.testing.assert_allclose(member.frequency, w * nominal.frequency, rtol=1e-12)
    np.testing.assert_array_equal(member.origin, nominal.origin)
    assert (a, w) != (1.0, 1.0)
    # the gains are the nominal design's, the spec the one given
    assert gains_fingerprint(
        found.problem.design.laws[law].parameters
    ) == gains_fingerprint(problem.design.laws[law].parameters)
    assert found.problem.spec.describe() == spec.describe()
    # the most demanding corner (amplitude x 1.5, frequency x 2) takes the
    # prismatic joint 3 past its lower limit: centre - 1.5 a3 below it, at
    # the cosine's trough w t = pi, t = pi / 2 s inside the 2 s run; the
    # search asks for that corner among its first members, so at least one
    # candidate is refused, and none was run: every member ran feasible
    model = problem.nominal.model
    assert nominal.waveform[2] == "cos"
    assert nominal.origin[2] - 1.5 * nominal.amplitude[2] < model.lowerPositionLimit[2]
    assert math.pi / (2.0 * nominal.frequency[2]) < problem.duration
    assert found.refused >= 1
    assert found.evaluations == len(found.trace) <= found.budget == 16
    d = found.box.dimension
    for evaluation in found.trace:
        assert _feasible(problem, references.reference(evaluation.unit[d:]))
    assert "reference_amplitude=" in found.describe()


def test_refused_candidates_use_no_budget_and_the_search_is_repeatable(problem, spec):
    first = worst_case(problem, LAW, None, spec, budget=6, seed=3, reference_box=BOX)
    second = worst_case(problem, LAW, None, spec, budget=6, seed=3, reference_box=BOX)
    assert first.refused >= 1
    assert first.evaluations == 6
    assert [e.value for e in first.trace] == [e.value for e in second.trace]
    assert first.reference == second.reference


def test_bad_reference_boxes_are_refused_by_name(problem):
    for bad, said in (
        ({"size": (1.0, 2.0)}, "unknown key 'size'"),
        ({"radius": (0.0, 2.0)}, "radius must be factors 0 < low <= high"),
        ({"center_x": (0.01, -0.01)}, "center_x must be offsets in m low <= high"),
        ({"amplitude": (1.5, 0.5)}, "amplitude must be factors 0 < low <= high"),
        ({"frequency": (0.0, 2.0)}, "frequency must be factors 0 < low <= high"),
        ({"amplitude": (1.0, math.inf)}, "finite"),
        ({"amplitude": "wide"}, "amplitude must be (low, high)"),
        ({}, "reference_box"),
    ):
        with pytest.raises(ConfigurationError, match="reference_box") as raised:
            check_bounds(bad)
        assert said in str(raised.value)
    assert list(check_bounds({"frequency": (1, 2), "amplitude": (1, 1)})) == [
        "amplitude",
        "frequency",
    ]
    start = problem.reference.sample(0.0).q
    quintic = dataclasses.replace(
        problem,
        reference=Quintic(start, start + 0.1, 1.0, problem.nominal.model),
    )
    with pytest.raises(ConfigurationError, match=r"Quintic.*Sinusoid.*amplitude"):
        ReferenceBox.of(BOX, quintic)
    # a circle's keys on a sinusoid: known, but not this reference's
    assert check_bounds({"center_x": (-0.02, 0.02)}) == {"center_x": (-0.02, 0.02)}
    with pytest.raises(ConfigurationError, match=r"'radius' does not apply") as raised:
        ReferenceBox.of({"radius": (0.8, 1.2)}, problem)
    assert "joint-space Sinusoid" in str(raised.value)
    assert "('amplitude', 'frequency')" in str(raised.value)


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "robust_ctrl.cli", "robustness", *args],
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.mark.parametrize(
    "text",
    ["amplitude=1.5:0.5", "radius=1:2", "amplitude=0:2", "amplitude", "amplitude=a:b"],
)
def test_the_command_refuses_a_bad_reference_box_in_one_line(text):
    done = _cli("--reference-box", text)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "--reference-box" in lines[0]
    assert "Traceback" not in done.stderr


def test_the_command_reports_the_worst_reference(tmp_path):
    out = tmp_path / "study.json"
    done = _cli(
        "--controllers",
        LAW,
        "--duration",
        "1",
        "--budget",
        "4",
        "--steps",
        "0",
        "--reference-box",
        "amplitude=0.5:1.5,frequency=0.5:2",
        "--json",
        str(out),
    )
    assert done.returncode == 0, done.stderr
    assert "reference amplitude x 0.5-1.5, frequency x 0.5-2" in done.stdout
    assert "reference_amplitude=" in done.stdout
    study = json.loads(out.read_text())
    assert study["reference_box"] == "reference amplitude x 0.5-1.5, frequency x 0.5-2"
    law = study["laws"][LAW]
    assert set(law["worst_reference"]) == {"reference_amplitude", "reference_frequency"}
    assert 0.5 <= law["worst_reference"]["reference_amplitude"] <= 1.5
    assert 0.5 <= law["worst_reference"]["reference_frequency"] <= 2.0
    assert law["reference_refused"] >= 0


def test_a_study_resumes_under_its_reference_box_only(tmp_path):
    problem = PaperScenario(duration=0.5).problem()
    spec = problem.design.default_spec()
    out = tmp_path / "study.csv"

    def study(box, **options):
        return run_study(
            problem,
            [LAW],
            spec,
            # beyond the 4 plant vertices on the nominal reference
            budget=8,
            steps=0,
            out=out,
            reference_box=box,
            **options,
        )

    def rows():
        with out.open(newline="") as table:
            return list(csv.DictReader(table))

    done = study(BOX)
    first = rows()
    # the members ran on their own references: the table says which
    assert len({row["reference"] for row in first}) > 1
    again = study(BOX, resume=True)
    assert rows() == first
    assert again.laws[0].worst.value == done.laws[0].worst.value
    assert again.laws[0].worst.reference == done.laws[0].worst.reference
    with pytest.raises(ConfigurationError, match="another study") as refused:
        study({"amplitude": (0.5, 1.2)}, resume=True)
    assert len(str(refused.value).splitlines()) == 1
    assert "amplitude x 0.5-1.2" in str(refused.value)
    with pytest.raises(ConfigurationError, match="another study"):
        study(None, resume=True)


def test_a_failing_violation_never_prints_as_the_threshold():
    # PD-SMC's worst over the reference is 1.002: at 3 digits it would read 1
    assert _value(1.002) == "1.002"
    assert _value(1.0000004) == "1.0000004"
    assert _value(0.706) == "0.706" and _value(1.0) == "1"
    assert _value(math.inf) == "inf (diverged)"


# -- a task-space circle's radius, angular speed and centre ------------------

UR5_POSE = (0.0, -1.2, 1.5, -1.9, -1.57, 0.0)
CIRCLE_BOX = {"radius": (0.5, 3.0), "speed": (0.5, 2.0), "center_z": (-0.05, 0.05)}


@pytest.fixture(scope="module")
def circle_problem():
    import warnings

    from robust_ctrl.closed_loop.problem import TrackingProblem
    from robust_ctrl.model.robot_model import RobotModel
    from robust_ctrl.model.uncertainty import UncertaintyDistribution
    from robust_ctrl.reference.task_space import TaskSpaceReference

    ur5 = RobotModel.from_example_robot_data("ur5").with_armature(0.05)
    reference = TaskSpaceReference.circle(
        ur5, "tool0", radius=0.1, frequency=math.pi, pose=UR5_POSE, horizon=1.0
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return TrackingProblem.for_robot(
            ur5,
            reference=reference,
            uncertainty=UncertaintyDistribution(mass=0.15, friction=0.0),
            control_period=1e-3,
            duration=1.0,
            controllers=["smc_sat"],
        )


def test_a_circle_candidate_is_the_nominal_circle_scaled_and_moved(circle_problem):
    box = ReferenceBox.of(CIRCLE_BOX, circle_problem)
    assert box.names == (
        "reference_radius",
        "reference_speed",
        "reference_center_z",
    )
    nominal = circle_problem.reference.path
    # the anchor is the nominal circle itself
    assert box.reference(box.anchor()) is circle_problem.reference
    np.testing.assert_allclose(box.anchor(), [0.2, 1 / 3, 0.5])
    unit = np.array([0.2, 0.5, 0.75])
    member = box.reference(unit).path
    # radius x (0.5 + 0.2 * 2.5) = x 1, speed x (0.5 + 0.5 * 1.5) = x 1.25,
    # the centre 0.025 m higher
    assert member.radius == pytest.approx(nominal.radius, rel=1e-12)
    assert member.frequency == pytest.approx(1.25 * nominal.frequency, rel=1e-12)
    np.testing.assert_allclose(
        member.center, nominal.center + np.array([0.0, 0.0, 0.025]), atol=1e-12
    )
    np.testing.assert_array_equal(member.normal, nominal.normal)
    # the tool follows the candidate's circle (its inverse kinematics)
    times = np.linspace(0.0, 1.0, 9)
    assert np.max(box.reference(unit).task_error(times)) < 1e-9
    assert box.describe() == (
        "reference radius x 0.5-3, speed x 0.5-2, center_z -0.05 to +0.05 m"
    )
    with pytest.raises(ConfigurationError, match=r"'amplitude' does not apply"):
        ReferenceBox.of({"amplitude": (0.5, 1.5)}, circle_problem)


def test_a_circle_out_of_reach_is_refused_and_costs_no_run(circle_problem):
    spec = circle_problem.design.default_spec()
    box = ReferenceBox.of(CIRCLE_BOX, circle_problem)
    # radius x 3 = 0.3 m: past the UR5's reach from this posture (its
    # inverse kinematics says so), so the all-high corner is refused
    assert box._infeasibility(np.ones(3)) is not None
    found = worst_case(
        circle_problem, "smc_sat", None, spec, budget=8, seed=0, reference_box=box
    )
    assert found.refused >= 1
    assert found.evaluations == len(found.trace) == 8
    d = found.box.dimension
    for evaluation in found.trace:
        reference = box.reference(evaluation.unit[d:])
        assert _feasible(circle_problem, reference)
    assert set(found.reference) == set(box.names)
    again = worst_case(
        circle_problem, "smc_sat", None, spec, budget=8, seed=0, reference_box=box
    )
    assert [e.value for e in again.trace] == [e.value for e in found.trace]
    # the worst member again from its problem, judged by the held spec
    assert spec.violation(found.problem.run("smc_sat").metrics) == found.value


@pytest.mark.parametrize(
    ("box", "said"),
    [
        ("amplitude=0.5:1.5", "'amplitude' does not apply"),
        ("center_x=0.02:-0.02", "center_x must be offsets in m"),
        ("speed=0:2", "speed must be factors"),
    ],
)
def test_the_command_refuses_a_circle_box_that_does_not_fit_in_one_line(box, said):
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "robust_ctrl.cli",
            "robustness",
            "--robot",
            "ur5",
            "--armature",
            "0.05",
            "--path",
            "circle,frame=tool0,radius=0.1,frequency=3.14,pose=["
            + " ".join(map(str, UR5_POSE))
            + "]",
            "--reference-box",
            box,
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "--reference-box" in lines[0] and said in lines[0]
