"""A refused reference comes with a centre pose where it fits, and that pose fits.

Bravo 7 (example-robot-data's ``bravo7_no_ee``) at its default reference,
centred mid-range, needs about 13.5 N m on joint2 over the declared +-15 %,
whose limit is 9 N m: refused for torque. A reference pushed against an
xArm 7 joint's upper limit is refused for position. In both cases the
proposal is checked here the way a user would: a new design for the
reference moved there, by :meth:`TrackingProblem.for_robot`, must accept it.
"""

import warnings

import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.analysis.feasibility import (
    _gravity_ratio,
    moved,
    propose_center,
    with_proposal,
)
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.errors import DesignWarning, InfeasibleReferenceError
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.reference.joint_space import Quintic
from robust_ctrl.reference.poses import default_reference


def design(robot, reference):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignWarning)
        return TrackingProblem.for_robot(
            robot,
            reference=reference,
            control_period=1e-3,
            duration=1.0,
            controllers=["smc_sat"],
        )


@pytest.fixture(scope="module")
def bravo():
    return RobotModel.from_example_robot_data("bravo7_no_ee").with_armature(0.01)


def test_a_torque_refusal_proposes_a_centre_that_passes_the_check(bravo):
    refused = design(bravo, default_reference(bravo))
    with pytest.raises(InfeasibleReferenceError) as caught:
        refused.run("smc_sat")
    error = caught.value
    assert "torque" in error.kinds and "joint2" in error.joints
    center = error.proposed_center
    assert center is not None and center.shape == (bravo.nq,)
    assert pin.isNormalized(bravo.model, center, 1e-9)
    assert "fits centred at center=[" in str(error)
    # the same shape, moved: accepted by a design of its own
    accepted = design(bravo, default_reference(bravo, center=center))
    assert accepted.design.infeasibility_error() is None
    # and joint2's need is below its limit, not merely reported so
    assert accepted.design.basis.required_torque[1] <= bravo.effort_limit[1]
    assert refused.design.basis.required_torque[1] > bravo.effort_limit[1]


def test_the_printed_centre_is_the_checked_one(bravo):
    # a user pastes the message's numbers: 12 digits give the same verdict
    refused = design(bravo, default_reference(bravo))
    error = with_proposal(
        refused.design.infeasibility_error(), refused.design.basis, refused.reference
    )
    shown = str(error).split("center=[", 1)[1].split("]", 1)[0]
    pasted = np.array([float(v) for v in shown.split()])
    np.testing.assert_allclose(pasted, error.proposed_center, rtol=1e-11)
    again = design(bravo, default_reference(bravo, center=pasted))
    assert again.design.infeasibility_error() is None


def test_a_position_refusal_proposes_a_centre_inside_the_limits():
    arm = RobotModel.from_example_robot_data("xarm7").with_armature(0.05)
    center = pin.neutral(arm.model)
    center[3] = arm.model.upperPositionLimit[3]  # 0.1 rad of motion past it
    refused = design(arm, default_reference(arm, center=center))
    error = refused.design.infeasibility_error()
    assert error is not None and "position" in error.kinds
    proposal = propose_center(refused.design.basis, refused.reference)
    assert proposal is not None
    accepted = design(arm, moved(refused.reference, proposal))
    assert accepted.design.infeasibility_error() is None
    reached = accepted.reference.sample_many(np.linspace(0.0, 1.0, 501))[0]
    assert np.all(reached <= arm.model.upperPositionLimit)
    assert np.all(reached >= arm.model.lowerPositionLimit)


def test_no_proposal_for_a_reference_that_is_not_a_sinusoid(bravo):
    start = pin.neutral(bravo.model)
    move = Quintic(start, start, 1.0, bravo.model)
    problem = design(bravo, default_reference(bravo))
    assert propose_center(problem.design.basis, move) is None
    error = problem.design.infeasibility_error()
    assert with_proposal(error, problem.design.basis, move) is error


def test_the_screen_counts_absolute_friction_bounds(bravo):
    # gravity is linear in the masses: the heaviest member's is 1.15 g(q);
    # absolute Coulomb bounds (0, 5) N m replace the model's level in the screen
    declared = UncertaintyDistribution(mass=0.15, coulomb=(0.0, 5.0))
    reference = default_reference(bravo)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignWarning)
        problem = TrackingProblem.for_robot(
            bravo,
            reference=reference,
            uncertainty=declared,
            control_period=1e-3,
            duration=1.0,
            controllers=["smc_sat"],
        )
    q = reference.origin
    gravity = pin.computeGeneralizedGravity(bravo.model, bravo.model.createData(), q)
    speed = np.abs(reference.amplitude * reference.frequency)
    expected = np.max(
        (1.15 * np.abs(gravity) + bravo.viscous * speed + 5.0) / bravo.effort_limit
    )
    ratio = _gravity_ratio(problem.design.basis, reference, [q])
    assert ratio[0] == pytest.approx(expected, rel=1e-12)
