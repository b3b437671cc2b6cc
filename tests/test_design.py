"""Gain design from the nominal model, the declared uncertainty and the rate."""

import itertools
import math
import warnings

import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.analysis.report import DesignReport
from robust_ctrl.analysis.zoh import zoh_limit
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.controllers.base import TrackingState
from robust_ctrl.controllers.pd_smc import PDSlidingModeController
from robust_ctrl.controllers.registry import make_controller, register, registration
from robust_ctrl.design.basis import ZOH_TARGET, DesignBasis
from robust_ctrl.errors import (
    ControlPeriodWarning,
    DesignNotice,
    DesignWarning,
    InfeasibleReferenceError,
)
from robust_ctrl.model.nominal import NominalModel
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import (
    UncertaintyDistribution,
    add_payload,
    scale_links,
)
from robust_ctrl.paper import paper_reference
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.reference.poses import default_reference

PERIOD = 1e-3
DECLARED = UncertaintyDistribution(
    mass=0.15, friction=0.15, payload_frame="tool0", payload_mass=1.0
)


@pytest.fixture(scope="module")
def ur5():
    return RobotModel.from_example_robot_data("ur5").with_armature(0.05)


@pytest.fixture(scope="module")
def basis(ur5):
    return DesignBasis.build(
        ur5, default_reference(ur5.model), DECLARED, PERIOD, duration=2.0
    )


@pytest.fixture(scope="module")
def report(basis):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignWarning)
        return DesignReport.design(basis)


def member(robot, rng, u=DECLARED):
    """A random member of the declared set: mass and inertia factors, payload."""
    links = robot.joint_names
    true = scale_links(robot, mass=rng.uniform(1 - u.mass, 1 + u.mass, len(links)))
    copy = true.copy()
    for joint in range(1, copy.model.njoints):
        body = copy.model.inertias[joint]
        factor = rng.uniform(1 - u.mass, 1 + u.mass)
        copy.model.inertias[joint] = pin.Inertia(
            body.mass, body.lever, factor * body.inertia
        )
    mass = rng.uniform(0.0, u.payload_mass)
    return add_payload(copy, u.payload_frame, mass) if mass > 0 else copy


def test_the_design_never_reads_the_true_plant(ur5):
    heavy = add_payload(scale_links(ur5, mass=np.full(6, 1.3)), "tool0", 3.0)
    light = scale_links(ur5, mass=np.full(6, 0.7))
    designs = [
        TrackingProblem.for_robot(
            ur5, true=true, uncertainty=DECLARED, control_period=PERIOD
        ).design
        for true in (heavy, light, ur5)
    ]
    for name in CONTROLLER_NAMES:
        first = designs[0].parameters(name)
        for other in designs[1:]:
            for key, value in first.items():
                np.testing.assert_array_equal(other.parameters(name)[key], value)


def test_every_designed_loop_meets_the_zoh_target_on_random_members_of_the_set(
    ur5, report
):
    # independent of the design's Loewner and coupling argument: CRBA of
    # random members, the laws' own velocity and layer gains, the eigenvalue
    rng = np.random.default_rng(4)
    reference = default_reference(ur5.model)
    times = np.linspace(0.0, 2.0, 9)
    nominal = NominalModel(ur5)
    worst = 0.0
    for _ in range(12):
        arm = member(ur5, rng)
        data = arm.model.createData()
        viscous = np.diag((1 + DECLARED.friction) * ur5.viscous)
        for t in times:
            r = reference.sample(float(t))
            x = TrackingState(t, r.q, r.dq, r, np.zeros(6), np.zeros(6))
            M = pin.crba(arm.model, data, r.q)
            M = np.triu(M) + np.triu(M, 1).T
            for name in CONTROLLER_NAMES:
                law = make_controller(name, nominal, report.parameters(name))
                K = law.velocity_gain(x) + np.diag(law.layer_gain(x)) + viscous
                mode = np.abs(np.linalg.eigvals(np.linalg.solve(M, K))).max()
                worst = max(worst, PERIOD * mode)
    assert worst <= ZOH_TARGET * (1 + 1e-9)
    assert worst > 0.5 * ZOH_TARGET  # the budget is used, not wasted


def test_designed_laws_keep_eq_36_and_put_the_layer_inside_the_budget(report, basis):
    # eq. (36) kp = gamma kd, and kd^2 = 4 kp M^ (a double pole at -w)
    for name in ("pd_smc", "adaptive_additive", "adaptive_switching", "pd", "pid"):
        p = report.parameters(name)
        np.testing.assert_allclose(p["kp"] / p["kd"], report.laws[name].reached / 2)
        np.testing.assert_allclose(p["kd"] ** 2, 4.0 * p["kp"] * basis.inertia)
    smc = report.parameters("smc_sat")
    room = basis.gain_budget(full_mode=basis.bandwidth * basis.full_coupling)
    np.testing.assert_allclose(smc["k"] / smc["phi"], room, rtol=1e-12)
    assert np.all(smc["k"] >= 1.5 * basis.mismatch)
    pd_smc = report.parameters("pd_smc")
    assert np.all(pd_smc["k"] >= 1.5 * basis.required_torque)
    assert report.laws["smc_sat"].zoh <= ZOH_TARGET + 1e-9
    assert report.laws["smc_sat"].zoh_term == "layer"


def test_mismatch_and_rho_bounds_hold_on_members_and_are_met_at_vertices(scara):
    # the bound is a sum of per-parameter extremes; brute force over every
    # vertex of the box (each link's mass and rotational inertia at 1 +- 15 %)
    # must reach it, random members must stay below it
    u = UncertaintyDistribution(mass=0.15, friction=0.0)
    reference = paper_reference()
    basis = DesignBasis.build(scara, reference, u, 1e-3, duration=6.0, samples=7)
    nominal = NominalModel(scara)
    q, dq, ddq = basis.states
    joints = range(1, scara.model.njoints)
    worst_mismatch = np.zeros(4)
    worst_rho = np.zeros(4)
    for signs in itertools.product((-1.0, 1.0), repeat=8):
        arm = scara.copy()
        for j, (sm, si) in zip(joints, np.reshape(signs, (4, 2)), strict=True):
            body = arm.model.inertias[j]
            arm.model.inertias[j] = pin.Inertia(
                body.mass * (1 + 0.15 * sm), body.lever, body.inertia * (1 + 0.15 * si)
            )
        plant = Plant.from_model(arm)
        for k in range(len(basis.times)):
            true = plant.required_torque(0.0, q[k], dq[k], ddq[k])
            nom = nominal.inverse_dynamics_with_friction(q[k], dq[k], ddq[k])
            worst_mismatch = np.maximum(worst_mismatch, np.abs(true - nom))
            worst_rho = np.maximum(worst_rho, np.abs(true))
    np.testing.assert_allclose(basis.mismatch, worst_mismatch, rtol=1e-9, atol=1e-9)
    # rho counts the whole Coulomb level h on top of |rigid + viscous| (its
    # sign flips where dq_d crosses 0), so it is within 2 h of the sampled one
    coulomb = scara.coulomb
    assert np.all(basis.required_torque >= worst_rho - 1e-9)
    assert np.all(basis.required_torque <= worst_rho + 2 * coulomb + 1e-9)


def test_physics_step_divides_the_period_and_resolves_the_plant(basis):
    step = basis.physics_step()
    substeps = PERIOD / step
    assert substeps == pytest.approx(round(substeps), abs=1e-9)
    assert step <= 1e-4 + 1e-15
    assert step * basis.plant_mode <= 0.05


def test_the_period_is_never_chosen_silently(ur5):
    with pytest.warns(DesignNotice, match=r"designing for 0\.001 s"):
        problem = TrackingProblem.for_robot(ur5, duration=0.1)
    assert problem.control_period == 1e-3
    with pytest.warns(ControlPeriodWarning, match="below 0.0001 s"):
        TrackingProblem.for_robot(ur5, duration=0.1, control_period=5e-5)


def test_a_slow_rate_names_the_joints_it_cannot_hold():
    bare = RobotModel.from_example_robot_data("ur5")
    with pytest.warns(DesignWarning, match="shoulder_lift_joint") as caught:
        problem = TrackingProblem.for_robot(
            bare, duration=0.1, control_period=1e-2, bandwidth=50.0
        )
    assert "armature" in str(caught[0].message)
    unmet = problem.design.unmet()
    assert unmet and all(problem.design.laws[n].zoh <= ZOH_TARGET + 1e-9 for n in unmet)


def test_an_infeasible_reference_is_named_before_anything_runs():
    arm = RobotModel.from_example_robot_data(
        "talos_arm", locked_joints=["gripper_left_joint"]
    )
    frame = arm.model.frames[arm.model.nframes - 1].name
    declared = UncertaintyDistribution(payload_frame=frame, payload_mass=1.0)
    with pytest.warns(DesignWarning, match="arm_left_2_joint needs"):
        problem = TrackingProblem.for_robot(
            arm, uncertainty=declared, control_period=1e-3, duration=0.5
        )
    with pytest.raises(InfeasibleReferenceError) as raised:
        problem.run("smc_sat")
    error = raised.value
    joint = error.joints.index("arm_left_2_joint")
    # independent floor: the static gravity torque of the loaded, heavy arm
    heavy = add_payload(scale_links(arm, mass=np.full(arm.nv, 1.15)), frame, 1.0)
    q0 = problem.reference.sample(0.0).q
    gravity = pin.computeGeneralizedGravity(heavy.model, heavy.model.createData(), q0)
    index = arm.dof_names.index("arm_left_2_joint")
    assert error.required[joint] >= abs(gravity[index])
    assert error.required[joint] > error.limits[joint]


def test_the_paper_keeps_section_6_gains_and_its_layer_limits_are_named():
    problem = PaperScenario().problem()
    assert problem.design.source == "Section 6's gains"
    p = problem.design.parameters("pd_smc")
    np.testing.assert_array_equal(p["kp"], 300.0)
    np.testing.assert_array_equal(p["k"], 100.0)
    law = PDSlidingModeController(4)
    plant = Plant.from_model(problem.true)
    limit, joint, term = zoh_limit(plant, law, paper_reference(), np.linspace(0, 6, 7))
    # k / phi (M^-1)_44 T = 5000 x 52 x 1e-4 = 26 against 2
    assert limit < 1e-4 and (joint, term) == (3, "layer")
    with pytest.warns(ControlPeriodWarning, match="layer term on 'joint4'"):
        PaperScenario(duration=0.01).problem().run("pd_smc")
    with warnings.catch_warnings():
        warnings.simplefilter("error", ControlPeriodWarning)
        # a whole number of periods in 0.01 s, each at most half the limit
        period = 0.01 / math.ceil(0.01 / (limit / 2))
        PaperScenario(
            duration=0.01, control_period=period, physics_step=period
        ).problem().run("pd_smc")


def test_the_registry_refuses_a_second_law_under_a_taken_key():
    entry = registration("smc_sat")
    assert entry.label == "SMC (sat)" and entry.model_based
    with pytest.raises(ValueError, match="already registered"):
        register(
            "smc_sat",
            entry.law,
            label="again",
            model_based=True,
            design=entry.design,
            paper=entry.paper,
        )


def test_the_design_as_json_is_strict_json_holding_the_basis_numbers():
    import json

    from robust_ctrl.robots.scara import load_scara

    problem = TrackingProblem.for_robot(load_scara(), control_period=1e-3)
    data = json.loads(json.dumps(problem.design.to_json(), allow_nan=False))
    basis = problem.design.basis
    np.testing.assert_array_equal(data["joints"]["inertia_max"], basis.inertia)
    np.testing.assert_array_equal(data["joints"]["mismatch"], basis.mismatch)
    assert data["dof_names"] == problem.design.joint_names
    from robust_ctrl.design.basis import ZOH_LIMIT

    for name, law in problem.design.laws.items():
        # a JSON bool, never the string numpy's bool would print
        assert data["laws"][name]["zoh_stable"] is bool(law.zoh < ZOH_LIMIT)
        np.testing.assert_array_equal(
            [np.nan if v is None else v for v in data["laws"][name]["envelope"]],
            law.envelope,
        )
