"""Every run says whether it worked: settled error, saturation, limits, verdicts."""

import dataclasses
import math
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.simulation import simulate
from robust_ctrl.controllers.base import Controller
from robust_ctrl.engine.metrics import TrackingMetrics
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import (
    ConfigurationError,
    DesignWarning,
    InfeasibleReferenceError,
)
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.reference.joint_space import Sinusoid
from robust_ctrl.robots.scara import load_scara

SCARA_URDF = "urdf/scara.urdf"


def urdf_limits(path):
    """Position and velocity limits per joint, read from the URDF text itself."""
    root = ET.parse(path).getroot()
    limits = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if limit is not None and joint.get("type") in ("revolute", "prismatic"):
            limits[joint.get("name")] = {
                key: float(limit.get(key)) for key in ("lower", "upper", "velocity")
            }
    return limits


class Bang(Controller):
    """Twice the effort limit for the first ``switch`` periods, half of it after."""

    def __init__(self, limit, switch, period):
        self.nv = len(limit)
        self.gamma = np.ones(self.nv)
        self.limit = np.asarray(limit, dtype=float)
        self.switch_time = switch * period
        self.signs = np.where(np.arange(self.nv) % 2 == 0, 1.0, -1.0)

    def compute(self, x):
        scale = 2.0 if x.t < self.switch_time - 1e-12 else 0.5
        return scale * self.signs * self.limit

    def velocity_gain(self, x):
        return np.zeros((self.nv, self.nv))


def test_saturation_fraction_of_a_run_clipped_by_construction_is_exact():
    scara = load_scara()
    limit = scara.effort_limit
    period, periods, switch = 1e-3, 200, 70
    plant = Plant.from_model(scara, effort_limit=limit)
    reference = Sinusoid(np.zeros(4), np.full(4, 0.01))
    for record in ("full", "metrics"):
        run = simulate(
            plant,
            Bang(limit, switch, period),
            reference,
            periods * period,
            control_period=period,
            physics_step=1e-4,
            check_period=False,
            record=record,
        )
        # 70 of the 200 periods held 2 x limit, clipped to the limit; the
        # last instant's torque is held after the run and does not count
        assert np.array_equal(run.metrics.saturation, np.full(4, switch / periods))
    assert np.array_equal(run.metrics.peak_torque, limit)


def test_limit_excess_is_measured_against_the_urdf_limits():
    scara = load_scara()
    limits = urdf_limits(SCARA_URDF)
    names = scara.dof_names
    upper = np.array([limits[n]["upper"] for n in names])
    lower = np.array([limits[n]["lower"] for n in names])
    # joint 1 swings 0.2 rad past its upper limit, the others stay inside
    centre = 0.5 * (upper + lower)
    amplitude = np.array([upper[0] - centre[0] + 0.2, 0.1, 0.05, 0.1])
    reference = Sinusoid(centre, amplitude, 2.0, waveform="cos")
    problem = TrackingProblem.for_robot(
        scara,
        reference=reference,
        control_period=1e-3,
        duration=1.0,
        controllers=["computed_torque"],
        allow_infeasible=True,
    )
    log = problem.run("computed_torque")
    beyond = np.maximum(log.q - upper, lower - log.q).clip(min=0.0)
    m = log.metrics
    assert np.array_equal(m.position_excess, beyond.max(axis=0))
    assert m.position_excess[0] > 0.15
    assert m.position_excess_time[0] == log.t[np.argmax(beyond[:, 0])]
    assert np.all(np.isnan(m.position_excess_time[1:]))
    speed = np.abs(log.dq) - np.array([limits[n]["velocity"] for n in names])
    assert np.array_equal(m.velocity_excess, speed.clip(min=0.0).max(axis=0))
    verdict = problem.verdict(log)
    assert not verdict.passed
    assert any("joint1: position limit exceeded by" in r for r in verdict.reasons)


def test_a_reference_past_the_joint_limits_is_refused_before_any_step():
    scara = load_scara()
    limits = urdf_limits(SCARA_URDF)
    upper = limits["joint2"]["upper"]
    # joint 2 at its upper limit + 0.05 at t = 0 (a cosine's peak: sampled
    # exactly); joint 3 at 1.5 m/s against its 1 m/s limit (0.05 m x 30 rad/s)
    offset = np.array([0.0, upper - 0.25, -0.2, 0.0])
    amplitude = np.array([0.1, 0.3, 0.05, 0.1])
    frequency = np.array([1.0, 1.0, 30.0, 1.0])
    reference = Sinusoid(offset, amplitude, frequency, waveform="cos")
    problem = TrackingProblem.for_robot(
        scara,
        reference=reference,
        control_period=1e-3,
        duration=1.0,
        controllers=["pd"],
    )
    with pytest.raises(InfeasibleReferenceError) as caught:
        problem.run("pd")
    error = caught.value
    assert "joint2 reaches" in str(error) and "position limit" in str(error)
    assert "joint3 moves at" in str(error)
    position = error.kinds.index("position")
    assert error.joints[position] == "joint2"
    assert error.required[position] == pytest.approx(upper + 0.05, abs=1e-12)
    assert error.limits[position] == upper
    assert error.times[position] == 0.0
    velocity = error.kinds.index("velocity")
    assert error.joints[velocity] == "joint3"
    # the peak |dq| = a w is sampled within (pi / (w T)) of it
    assert error.required[velocity] == pytest.approx(1.5, rel=1e-3)
    assert error.limits[velocity] == limits["joint3"]["velocity"]
    # the study of saturation and limits may still run it
    dataclasses.replace(problem, allow_infeasible=True, duration=0.01).run("pd")


def test_the_torque_check_adds_each_laws_switching_gain(ur5_armature):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignWarning)
        first = TrackingProblem.for_robot(
            ur5_armature,
            control_period=1e-3,
            duration=1.0,
            controllers=["smc_sgn", "pd"],
        )
    j = 1  # shoulder lift: the largest needed torque
    need = first.design.basis.required_torque[j]
    k = first.design.parameters("smc_sgn")["k"][j]
    limited = ur5_armature.copy()
    limited.model.effortLimit[j] = need + 0.5 * k
    with pytest.warns(DesignWarning, match="cannot fit under the effort limits") as w:
        problem = TrackingProblem.for_robot(
            limited, control_period=1e-3, duration=1.0, controllers=["smc_sgn", "pd"]
        )
    text = " ".join(str(x.message) for x in w if "cannot fit" in str(x.message))
    assert "on shoulder_lift_joint (needs" in text
    assert "smc_sgn" in text and "pd " not in text
    assert problem.design.overdriven() == {"smc_sgn": [j]}
    assert problem.design.infeasibility_error() is None
    assert "EXCEEDS AN EFFORT LIMIT" in str(problem.design)


@pytest.fixture(scope="module")
def ur5_armature():
    return RobotModel.from_example_robot_data("ur5").with_armature(0.05)


def synthetic(settled=0.0, saturation=None, excess=0.0):
    """Metrics of a made-up 2-joint run whose clauses are known in advance."""
    t = np.linspace(0.0, 2.0, 201)
    e = np.zeros((201, 2))
    e[t >= 1.0, 0] = settled
    e[0, 1] = 0.5  # before the settle time: never counts
    tau = np.zeros((201, 2))
    metrics = TrackingMetrics.from_log(t, e, tau, settle_time=1.0)
    return dataclasses.replace(
        metrics,
        saturation=np.zeros(2) if saturation is None else np.asarray(saturation),
        position_excess=np.array([0.0, excess]),
        position_excess_time=np.array([np.nan, 0.7 if excess else np.nan]),
    )


def test_the_verdict_names_joint_clause_and_amount():
    spec = TrackingSpec(max_error=0.01, settle_time=1.0, max_saturation=0.05)
    good = spec.verdict(synthetic(settled=0.005), ["a", "b"])
    assert good.passed and good.value == pytest.approx(0.5) and not good.reasons
    bad = spec.verdict(
        synthetic(settled=0.02, saturation=[0.0, 0.1], excess=0.3), ["a", "b"]
    )
    assert not bad.passed
    assert bad.value == pytest.approx(2.0)
    joined = "; ".join(bad.reasons)
    assert "a: max |e| after 1 s is 0.02 > max_error 0.01" in joined
    assert "b: at its effort limit 10 % of the time > max_saturation 5 %" in joined
    assert "b: position limit exceeded by 0.3 at t = 0.7 s" in joined
    assert str(bad).startswith("FAIL: ")
    per_joint = TrackingSpec(max_error=[0.01, 0.5], settle_time=1.0, limits=False)
    assert per_joint.verdict(
        synthetic(settled=0.02, excess=0.3)
    ).value == pytest.approx(2.0)


def test_a_run_that_failed_or_did_not_settle_fails():
    spec = TrackingSpec(max_error=0.01, settle_time=1.0)
    t = np.linspace(0.0, 0.5, 51)
    early = TrackingMetrics.from_log(
        t, np.zeros((51, 2)), np.zeros((51, 2)), settle_time=1.0
    )
    verdict = spec.verdict(early, ["a", "b"])
    assert not verdict.passed and math.isinf(verdict.value)
    assert "a: the run stopped before t = 1 s" in verdict.reasons
    with pytest.raises(ConfigurationError, match="run with settle_time=1"):
        spec.verdict(TrackingMetrics.from_log(t, np.zeros((51, 2)), np.zeros((51, 2))))


def test_the_spec_parser_names_what_is_wrong():
    spec = TrackingSpec.parse(
        "max_error=[0.01 0.02],settle_time=1.5,max_saturation=0.1"
    )
    assert list(spec.max_error) == [0.01, 0.02]
    assert spec.settle_time == 1.5 and spec.max_saturation == 0.1 and spec.limits
    assert TrackingSpec.parse("limits=false").limits is False
    for text, match in (
        ("max_eror=0.1", "unknown key 'max_eror'; the keys are limits, max_error"),
        ("max_error=abc", "max_error must be a number or a bracketed list"),
        ("max_error=[0.1 0.2", "bracketed list"),
        ("max_error", "is not key=value"),
        ("limits=maybe", "limits must be true or false"),
        ("max_error=1,max_error=2", "given twice"),
        ("max_error=-1", r"spec.max_error must be > 0"),
        ("max_saturation=2", r"spec.max_saturation must be > 0 and <= 1"),
        ("settle_time=-1", "settle_time must be one finite number >= 0"),
        ("settle_time=[1 2]", "settle_time must be one finite number"),
        ("max_error=[0.1,0.2]", "separated by spaces or ';'"),
        ("max_error=[]", "bracketed list"),
    ):
        with pytest.raises(ConfigurationError, match=match):
            TrackingSpec.parse(text)


def test_for_robot_problems_carry_the_stated_default_spec(ur5_armature):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignWarning)
        problem = TrackingProblem.for_robot(
            ur5_armature, control_period=1e-3, duration=2.0, controllers=["smc_sat"]
        )
    spec = problem.spec
    q, _, _ = problem.reference.sample_many(np.linspace(0.0, 2.0, 4097))
    motion = q.max(axis=0) - q.min(axis=0)  # revolute joints: q is the angle
    assert np.allclose(spec.max_error, np.maximum(0.05 * motion, 1e-3), rtol=1e-6)
    # half of whatever duration a run has
    assert spec.settle_time is None and spec.max_saturation == 0.05 and spec.limits
    assert problem.options.settle_time is None
    assert "default tracking spec: max |e| <=" in str(problem.design)
    summary = problem.run("smc_sat", record="metrics")
    assert problem.verdict(summary).passed
    assert summary.metrics.settle_time == 1.0


def test_bad_specs_and_settle_times_are_refused_naming_them():
    three = TrackingMetrics.from_log(
        np.linspace(0.0, 1.0, 3), np.zeros((3, 3)), np.zeros((3, 3))
    )
    with pytest.raises(
        ConfigurationError, match=r"spec.max_error must be a scalar or shape \(3,\)"
    ):
        TrackingSpec(max_error=[0.1, 0.2]).verdict(three)
    with pytest.raises(TypeError, match=r"spec must be a robust_ctrl\.TrackingSpec"):
        TrackingProblem.for_robot(
            load_scara(),
            control_period=1e-3,
            duration=0.1,
            spec="max_error=1",
            controllers=["pd"],
        )
    for kwargs, match in (
        ({"settle_time": "x"}, "spec.settle_time must be numbers"),
        ({"settle_time": [1, 2]}, "spec.settle_time must be one finite number"),
        ({"max_error": "abc"}, "spec.max_error must be numbers"),
        ({"max_error": []}, "spec.max_error must be a number or a list"),
        ({"max_error": [[0.1]]}, "spec.max_error must be a number or a list"),
        ({"limits": "yes"}, "spec.limits must be True or False"),
    ):
        with pytest.raises(ConfigurationError, match=match):
            TrackingSpec(**kwargs)
    with pytest.raises(TypeError, match="text must be a str"):
        TrackingSpec.parse(None)
    per_joint = TrackingSpec(max_error=np.array([0.1, 0.2]))
    assert per_joint.max_error == (0.1, 0.2)  # frozen: kept as a tuple
    with pytest.raises(ConfigurationError, match="settle_time must be finite and >= 0"):
        simulate(
            Plant.from_model(load_scara()),
            Bang(np.ones(4), 1, 1e-3),
            Sinusoid(np.zeros(4), np.full(4, 0.01)),
            0.01,
            control_period=1e-3,
            settle_time=-1.0,
        )
