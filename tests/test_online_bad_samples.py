"""The online controller after one absurd sample, and its clipping by default.

Before the fix, one sample with q = -1.7e308 (a sensor glitch) gave a
non-finite torque and was then integrated into the law's state at the next
call, so that every later good sample raised too (PID) and nothing said that
``reset()`` was needed; and ``problem.online(key)`` of the paper's scenario
returned torques beyond the URDF's 100-300 N m limits.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from robust_ctrl.closed_loop.online import OnlineController
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.base import Controller
from robust_ctrl.errors import ConfigurationError, ControlPeriodWarning
from robust_ctrl.paper import paper_reference
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.reference.joint_space import Sinusoid
from robust_ctrl.robots.scara import load_scara

PERIOD = 1e-3
#: The absurd sample of the issue: one joint read as -1.7e308.
ABSURD = -1.7e308
LAWS = ("pid", "pd", "adaptive_additive")


@pytest.fixture(scope="module")
def problem():
    with pytest.warns(Warning):  # the design's notes on the SCARA at 1 kHz
        return TrackingProblem.for_robot(
            load_scara(),
            reference=paper_reference(),
            control_period=PERIOD,
            duration=1.0,
        )


def measured(problem, k):
    """(t, q, v) at instant k of an arm lagging the reference by 0.01."""
    t = k * PERIOD
    r = problem.reference.sample(t)
    return t, r.q - 0.01, r.dq


@pytest.mark.parametrize("name", LAWS)
def test_one_absurd_sample_is_refused_and_the_next_good_one_goes_on(problem, name):
    controller = problem.online(name)
    for k in range(3):
        controller(*measured(problem, k))
    state = controller.law.state.copy()
    t, q, v = measured(problem, 3)
    q = q.copy()
    q[0] = ABSURD
    with pytest.raises(ConfigurationError, match="non-finite torque") as caught:
        controller(t, q, v)
    assert "the law's state is as the previous call left it" in str(caught.value)
    assert np.array_equal(controller.law.state, state)
    # what a controller that never saw the absurd sample gives, bit for bit
    untouched = problem.online(name)
    for k in (0, 1, 2):
        untouched(*measured(problem, k))
    for k in (4, 5, 6):
        tau = controller(*measured(problem, k))
        assert np.all(np.isfinite(tau))
        assert np.array_equal(tau, untouched(*measured(problem, k)))


def test_an_error_that_overflows_is_refused_before_the_law(problem):
    # q_d of 1e308 and q of -1e308: e = q_d - q overflows to inf
    far = Sinusoid(np.full(4, 1e308), np.full(4, 0.1))
    law = problem.controller("pid")
    controller = OnlineController(law, far, problem.true, control_period=PERIOD)
    controller(0.0, np.full(4, 1e308), np.zeros(4))
    state = law.state.copy()
    with pytest.raises(ConfigurationError, match=r"tracking error e is not finite"):
        controller(PERIOD, np.full(4, -1e308), np.zeros(4))
    assert np.array_equal(law.state, state)


class Counting(Controller):
    """A law whose state (a call count) its own restore cannot put back."""

    def __init__(self, nv):
        self.nv = nv
        self.gamma = np.ones(nv)
        self.reset()

    def reset(self):
        self.calls = 0.0

    def advance(self, x, dt):
        self.calls += 1.0

    @property
    def state(self):
        return np.array([self.calls])

    def compute(self, x):
        return 1e300 * x.e * 1e300 if self.calls >= 2 else np.zeros(self.nv)

    def velocity_gain(self, x):
        return np.zeros((self.nv, self.nv))


def test_where_the_state_cannot_be_put_back_the_error_says_reset(problem):
    controller = OnlineController(
        Counting(4), problem.reference, problem.true, control_period=PERIOD
    )
    for k in range(2):
        controller(*measured(problem, k))
    with pytest.raises(ConfigurationError, match=r"call reset\(\) before"):
        controller(*measured(problem, 2))
    controller.reset()
    assert np.array_equal(controller(*measured(problem, 0)), np.zeros(4))


@pytest.fixture(scope="module")
def paper():
    """The paper's scenario (no torque limits in its runs), over 1 s."""
    problem = dataclasses.replace(PaperScenario().problem(), duration=1.0)
    with pytest.warns(ControlPeriodWarning):  # PD-SMC's layer at 10 kHz
        return problem, problem.run("pd_smc")


def replay(online, log):
    return np.array([online(t, q, v) for t, q, v in zip(log.t, log.q, log.dq)])


def test_clip_false_replays_the_paper_run_bit_for_bit(paper):
    problem, log = paper
    assert not problem.effort_limits
    assert np.array_equal(replay(problem.online("pd_smc", clip=False), log), log.tau)


def test_the_paper_scenarios_online_controller_clips_to_the_urdf_limits(paper):
    problem, log = paper
    limit = problem.true.effort_limit
    # the URDF's limits, and a run that goes past one of them
    assert np.array_equal(limit, [300.0, 100.0, 200.0, 150.0])
    beyond = np.abs(log.tau) > limit
    assert beyond.any()
    tau = replay(problem.online("pd_smc"), log)
    assert np.all(np.abs(tau) <= limit)
    assert np.array_equal(tau[~beyond], log.tau[~beyond])
    assert np.array_equal(tau[beyond], (np.sign(log.tau) * limit)[beyond])
