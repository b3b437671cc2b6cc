"""The online controller on hardware: stalls, time jumps, effort limits."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.closed_loop.online import OnlineController
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.base import TrackingState
from robust_ctrl.errors import (
    ConfigurationError,
    RobustCtrlError,
    StallError,
    StallWarning,
)
from robust_ctrl.paper import paper_reference
from robust_ctrl.robots.scara import ScaraParameters, load_scara

PERIOD = 1e-3
#: The SCARA's limits (ScaraParameters): 300 N m, 100 N m, 200 N, 150 N m.
LIMITS = np.array([300.0, 100.0, 200.0, 150.0])
#: A constant tracking error the arm keeps while its loop is stalled, rad (m).
OFFSET = np.array([0.02, 0.02, 0.01, 0.02])
STALL = 5.0
LAWS = ("pid", "adaptive_additive", "adaptive_switching")


@pytest.fixture(scope="module")
def problem():
    with pytest.warns(Warning):  # the design's notes on the SCARA at 1 kHz
        return TrackingProblem.for_robot(
            load_scara(),
            reference=paper_reference(),
            control_period=PERIOD,
            duration=1.0,
        )


def measured(problem, t):
    """(t, q, v) of an arm lagging the reference by OFFSET at time t."""
    r = problem.reference.sample(t)
    return t, r.q - OFFSET, r.dq


def online(problem, name, **options):
    law = problem.controller(name)
    return OnlineController(
        law, problem.reference, problem.true, control_period=PERIOD, **options
    )


def test_limits_come_from_the_model_and_a_problem_clips_unless_told(problem):
    assert np.array_equal(problem.true.effort_limit, LIMITS)
    assert np.array_equal(online(problem, "pid").effort_limit, LIMITS)
    assert online(problem, "pid", clip=False).effort_limit is None
    assert np.array_equal(problem.online("pid").effort_limit, LIMITS)
    # a problem run without limits still hands an arm clipped torques
    unlimited = dataclasses.replace(problem, effort_limits=False)
    assert np.array_equal(unlimited.online("pid").effort_limit, LIMITS)
    assert unlimited.online("pid", clip=False).effort_limit is None
    # the problem's period, and 10 of them as the longest step
    assert problem.online("pid").control_period == PERIOD
    assert problem.online("pid").max_step == pytest.approx(10 * PERIOD)


@pytest.mark.parametrize("name", LAWS)
def test_a_stall_is_refused_and_changes_nothing(problem, name):
    controller = online(problem, name)
    first = controller(*measured(problem, 0.5))
    state = controller.law.state.copy()
    with pytest.raises(StallError, match=r"t = 5\.5 s comes 5 s after .* t = 0\.5 s"):
        controller(*measured(problem, 0.5 + STALL))
    assert np.array_equal(controller.law.state, state)
    # the loop goes on one period later as if the refused call never came
    fresh = online(problem, name)
    assert np.array_equal(fresh(*measured(problem, 0.5)), first)
    assert np.array_equal(
        controller(*measured(problem, 0.501)), fresh(*measured(problem, 0.501))
    )


@pytest.mark.parametrize("name", LAWS)
def test_a_clamped_stall_integrates_max_step_only(problem, name):
    controller = online(problem, name, on_stall="clamp", clip=False)
    controller(*measured(problem, 0.5))
    with pytest.warns(StallWarning, match="integrates max_step only"):
        tau = controller(*measured(problem, 0.5 + STALL))
    # second path: the law itself, advanced by 10 periods from the same state
    law = problem.controller(name)
    states = [controller_state(problem, t) for t in (0.5, 0.5 + STALL)]
    law.advance(states[0], 10 * PERIOD)
    assert np.array_equal(tau, np.array(law.compute(states[1])))


def controller_state(problem, t):
    """The state x_k of the class docstring at ``t``, built here from its formula."""
    t, q, v = measured(problem, t)
    r = problem.reference.sample(t)
    e = pin.difference(problem.true.model, q, r.q)
    return TrackingState(t, q, v, r, e, r.dq - v)


@pytest.mark.parametrize("name", LAWS)
def test_torques_after_a_stall_never_exceed_the_limits(problem, name):
    # max_step = the stall itself: the law winds up over the whole 5 s
    free = online(problem, name, max_step=10.0, clip=False)
    clipped = online(problem, name, max_step=10.0)
    for t in (0.5, 0.5 + STALL):
        wanted, tau = free(*measured(problem, t)), clipped(*measured(problem, t))
        assert np.all(np.abs(tau) <= LIMITS)
        assert np.array_equal(tau, np.clip(wanted, -LIMITS, LIMITS))
    # the windup of the issue: unclipped, the stall's torque exceeds a limit
    beyond = np.abs(wanted) > LIMITS
    assert beyond.any()
    assert clipped.clipped_calls >= 1
    assert clipped.last_clipped == [
        name for name, out in zip(problem.true.dof_names, beyond, strict=True) if out
    ]
    clipped.reset()
    assert (clipped.clipped_calls, clipped.last_clipped) == (0, [])


@pytest.mark.parametrize("name", LAWS)
def test_missed_periods_advance_by_their_whole_number(problem, name):
    controller = online(problem, name, clip=False)
    law = problem.controller(name)
    states = [controller_state(problem, t) for t in (0.5, 0.504)]
    controller(*measured(problem, 0.5))
    tau = controller(*measured(problem, 0.504))  # three instants missed
    law.advance(states[0], 4 * PERIOD)
    assert np.array_equal(tau, np.array(law.compute(states[1])))


@pytest.mark.parametrize("name", LAWS)
def test_a_clock_jump_without_a_period_is_a_stall_too(problem, name):
    controller = OnlineController(
        problem.controller(name), problem.reference, problem.true
    )
    assert controller.max_step == 0.1
    controller(*measured(problem, 0.5))
    controller(*measured(problem, 0.6))  # 0.1 s: still integrated
    with pytest.raises(StallError, match=r"more than max_step = 0\.1 s") as caught:
        controller(*measured(problem, 0.75))
    assert (caught.value.t, caught.value.previous) == (0.75, 0.6)


@pytest.mark.parametrize("t", [np.nan, np.inf, -np.inf, "soon"])
def test_a_time_that_is_not_finite_is_refused(problem, t):
    controller = online(problem, "pid")
    controller(*measured(problem, 0.5))
    with pytest.raises(ConfigurationError, match="t must be"):
        controller(t, *measured(problem, 0.5)[1:])


def test_time_going_back_is_refused_naming_both_times(problem):
    controller = online(problem, "adaptive_additive")
    controller(*measured(problem, 0.5))
    state = controller.law.state.copy()
    with pytest.raises(
        ConfigurationError, match=r"earlier than the previous call's t = 0\.5 s"
    ) as caught:
        controller(*measured(problem, 0.499))
    assert "0.499" in str(caught.value)
    assert np.array_equal(controller.law.state, state)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"max_step": 0.0}, "max_step must be a finite number > 0"),
        ({"max_step": np.nan}, "max_step must be a finite number > 0"),
        ({"max_step": 1e-4}, r"max_step must be at least control_period = 0\.001"),
        ({"on_stall": "ignore"}, "on_stall must be one of"),
    ],
)
def test_bad_options_are_refused_naming_them(problem, options, message):
    with pytest.raises(ConfigurationError, match=message):
        online(problem, "pid", **options)


def test_clip_must_be_a_bool(problem):
    with pytest.raises(RobustCtrlError, match="clip must be a bool"):
        online(problem, "pid", clip="no")


def test_a_problem_run_that_saturates_is_replayed_bit_for_bit():
    # limits low enough that the PID's torque is clipped on every joint
    weak = ScaraParameters(effort_limits=(60.0, 10.0, 150.0, 1.0))
    with pytest.warns(Warning):
        problem = TrackingProblem.for_robot(
            load_scara(weak),
            reference=paper_reference(),
            control_period=PERIOD,
            duration=0.5,
            allow_infeasible=True,
        )
        log = problem.run("pid")
    controller = problem.online("pid")
    tau = np.array(
        [controller(t, q, v) for t, q, v in zip(log.t, log.q, log.dq, strict=True)]
    )
    assert np.array_equal(tau, log.tau)
    limits = np.array(weak.effort_limits)
    assert np.all(np.abs(tau) <= limits)
    # the limits bit: some torques sit on them
    assert controller.clipped_calls > 0
    assert np.any(np.isclose(np.abs(tau), limits, rtol=0, atol=0))


def test_a_joint_without_a_limit_is_not_clipped(problem):
    # effortLimit 0 means unknown in a URDF: that joint is left unlimited
    robot = problem.true.copy()
    robot.model.effortLimit[1] = 0.0
    controller = OnlineController(
        problem.controller("pid"), problem.reference, robot, max_step=10.0
    )
    free = OnlineController(
        problem.controller("pid"),
        problem.reference,
        robot,
        max_step=10.0,
        clip=False,
    )
    for t in (0.5, 0.5 + STALL):
        wanted, tau = free(*measured(problem, t)), controller(*measured(problem, t))
    assert abs(wanted[1]) > LIMITS[1]  # beyond what the URDF no longer states
    assert tau[1] == wanted[1]
    limited = [0, 2, 3]
    assert np.array_equal(
        tau[limited], np.clip(wanted[limited], -LIMITS[limited], LIMITS[limited])
    )
    assert "joint2" not in controller.last_clipped
