"""The automatic physics step: Dormand-Prince 5(4) substeps per control period.

Expected values come from elsewhere than the code under test: a fixed 1e-5 s
RK4 run (PlantStep), the times a disturbance callback sees, the same run
without Coulomb friction, a run alone against the same run in a batch, and
the other engine.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.campaign.draw import study_conditions
from robust_ctrl.cli.run_options import add_run_options, run_options_from
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.engine.auto_step import AutoStep
from robust_ctrl.engine.fixed_step import PlantStep
from robust_ctrl.engine.options import RunOptions
from robust_ctrl.engine.physics import BatchLog, make_physics, usable_cores
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.friction import JointFriction
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.native import native_available
from robust_ctrl.robots.scara import load_scara

PERIOD = 1e-3
Q_TOL, DQ_TOL = 1e-10, 1e-8
#: The fine fixed step the automatic one is held against, in s.
FINE = 1e-5

native = pytest.mark.skipif(not native_available(), reason="native engine not built")


@pytest.fixture(scope="module")
def arms() -> dict[str, RobotModel]:
    """The SCARA, the UR5 and a double pendulum on continuous joints."""
    return {
        "scara": load_scara(),
        "ur5": RobotModel.from_example_robot_data("ur5"),
        "pendulum": RobotModel.from_example_robot_data("double_pendulum_continuous"),
    }


def plant_of(
    robot: RobotModel, coulomb: float, disturbance=None, viscous: float = 0.5
) -> Plant:
    """``robot`` with ``viscous`` N m s and ``coulomb`` N m on every joint."""
    friction = JointFriction(np.full(robot.nv, viscous), np.full(robot.nv, coulomb))
    return Plant(RigidBodyDynamics(robot), friction, disturbance)


#: (viscous, Coulomb) of each arm with friction on: the double pendulum's
#: links are 100x lighter (4e-4 kg m^2), so is its friction.
FRICTION = {"scara": (0.5, 2.0), "ur5": (0.5, 2.0), "pendulum": (0.005, 0.02)}


def fixed_period(plant: Plant, q, v, tau, step: float = FINE):
    """One control period in fixed RK4 steps, the sign held per step."""
    steps = PlantStep(plant, step, "rk4", "per_step", single=True)
    for i in range(round(PERIOD / step)):
        q, v = steps.step(i * step, q, v, tau)
    return q, v


def moving_states(robot: RobotModel, rng, count: int):
    """States whose joints move at 1 to 2 rad/s: no sign change in a period."""
    for _ in range(count):
        q = pin.randomConfiguration(robot.model, -np.ones(robot.nq), np.ones(robot.nq))
        v = rng.choice([-1.0, 1.0], robot.nv) * rng.uniform(1.0, 2.0, robot.nv)
        tau = rng.uniform(-1.0, 1.0, robot.nv)
        yield q, v, tau


@pytest.mark.parametrize("name", ["scara", "ur5", "pendulum"])
@pytest.mark.parametrize("friction", [False, True])
def test_a_period_meets_its_tolerance_against_a_fine_fixed_step(arms, name, friction):
    robot = arms[name]
    viscous, coulomb = FRICTION[name] if friction else (0.0, 0.0)
    plant = plant_of(robot, coulomb, viscous=viscous)
    rng = np.random.default_rng(3)
    for q, v, tau in moving_states(robot, rng, 4):
        q_fine, v_fine = fixed_period(plant, q, v, tau)
        assert np.all(np.sign(v_fine) == np.sign(v))  # no sign change inside
        auto = AutoStep(plant, PERIOD, Q_TOL, DQ_TOL, 1000)
        q_auto, v_auto = auto.advance(0.0, q, v, tau)
        gap_q = np.abs(pin.difference(robot.model, q_fine, q_auto)).max()
        assert gap_q <= Q_TOL
        assert np.abs(v_auto - v_fine).max() <= DQ_TOL
        # and coarser than the fine step: the point of it
        assert auto.counts().max < round(PERIOD / FINE)


def test_a_tighter_tolerance_takes_more_substeps_and_lands_closer(arms):
    plant = plant_of(arms["ur5"], 0.0)
    q, v, tau = next(moving_states(arms["ur5"], np.random.default_rng(5), 1))
    q_fine, _ = fixed_period(plant, q, v, 50.0 * tau)
    loose = AutoStep(plant, PERIOD, 1e-6, 1e-4, 1000)
    tight = AutoStep(plant, PERIOD, 1e-13, 1e-11, 1000)
    gaps = []
    for auto in (loose, tight):
        q_auto, _ = auto.advance(0.0, q, v, 50.0 * tau)
        gaps.append(np.abs(q_auto - q_fine).max())
    assert tight.counts().max > loose.counts().max
    assert gaps[1] <= 1e-13


def test_no_substep_passes_a_control_instant(arms):
    seen: list[float] = []

    def disturbance(t, q, dq):
        seen.append(t)
        return np.zeros_like(dq)

    plant = plant_of(arms["scara"], 2.0, disturbance)
    auto = AutoStep(plant, PERIOD, 1e-14, 1e-12, 1000)
    q, v, tau = next(moving_states(arms["scara"], np.random.default_rng(7), 1))
    for k in range(5):
        start = k * PERIOD
        seen.clear()
        q, v = auto.advance(start, q, v, 20.0 * tau)
        times = np.array(seen)
        end = start + PERIOD
        assert times.min() == start
        assert times.max() <= end * (1.0 + 1e-14)
        assert times.max() == pytest.approx(end, rel=1e-14)  # it lands on t_k+1
    counts = auto.counts()
    assert counts.min > 1  # several substeps, the last one shortened


def test_a_sign_change_makes_more_substeps_than_the_same_period_without_friction(
    arms,
):
    robot = arms["scara"]
    # joint 1 moves at 5 mrad/s and is braked hard: it turns within the period
    q = np.zeros(robot.nq)
    v = np.array([0.005, 1.0, 1.0, 1.0])
    tau = np.array([-30.0, 0.0, 0.0, 0.0])
    counts = {}
    for coulomb in (0.0, 2.0):
        auto = AutoStep(plant_of(robot, coulomb), PERIOD, Q_TOL, DQ_TOL, 1000)
        _, v_end = auto.advance(0.0, q, v, tau)
        assert v_end[0] < 0.0
        counts[coulomb] = auto.counts()
    assert counts[2.0].max > counts[0.0].max
    assert counts[2.0].rejected > 0


def test_a_joint_held_by_friction_stays_exactly_at_rest_in_one_substep(arms):
    robot = arms["scara"]
    # at rest, gravity held, pushed with less than its 2 N m of Coulomb
    # friction: it sticks, exactly, the right-hand side smooth
    auto = AutoStep(plant_of(robot, 2.0), PERIOD, Q_TOL, DQ_TOL, 1000)
    q, v = np.zeros(robot.nq), np.zeros(robot.nv)
    gravity = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    for k in range(3):
        q, v = auto.advance(k * PERIOD, q, v, gravity + 0.5)
    counts = auto.counts()
    assert counts.max == 1
    assert counts.limit_hits == 0
    assert np.array_equal(v, np.zeros(robot.nv))
    assert np.array_equal(q, np.zeros(robot.nq))


def test_max_substeps_binds_and_is_counted(arms):
    plant = plant_of(arms["ur5"], 0.0)
    q, v, tau = next(moving_states(arms["ur5"], np.random.default_rng(9), 1))
    auto = AutoStep(plant, PERIOD, 1e-20, 1e-20, 3)
    for k in range(4):
        q, v = auto.advance(k * PERIOD, q, v, tau)
    counts = auto.counts()
    assert (counts.periods, counts.max, counts.limit_hits) == (4, 3, 4)


@pytest.fixture(scope="module")
def scara_problem() -> TrackingProblem:
    """The SCARA with Coulomb friction designed at 1 kHz (auto by default)."""
    with pytest.warns():
        return TrackingProblem.for_robot(
            load_scara(), control_period=PERIOD, duration=0.05
        )


def test_for_robot_takes_the_automatic_step_and_its_report_says_so(scara_problem):
    options = scara_problem.options
    assert options.physics_step == "auto"
    assert options.step_tolerance == (Q_TOL, DQ_TOL)
    text = str(scara_problem.design)
    assert "physics step auto (Dormand-Prince 5(4)" in text
    conditions = study_conditions(scara_problem, ["pd"])["pd"]
    assert conditions["step_rule"] == "auto"
    assert conditions["step_tolerance_q"] == Q_TOL
    assert conditions["step_tolerance_dq"] == DQ_TOL


LAWS = ["pd", "computed_torque", "smc_sat"]


@pytest.mark.parametrize("engine", ["python", pytest.param("native", marks=native)])
def test_a_run_in_a_batch_is_its_lone_run_bit_for_bit(scara_problem, engine):
    problem = dataclasses.replace(
        scara_problem, duration=0.02 if engine == "python" else 0.05
    )
    batch = problem.run_many(LAWS, engine=engine)
    for name, together in zip(LAWS, batch, strict=True):
        alone = problem.run(name, engine=engine)
        assert np.array_equal(together.q, alone.q)
        assert np.array_equal(together.dq, alone.dq)
        assert together.substeps == alone.substeps


@native
def test_the_engines_agree_bit_for_bit(scara_problem):
    problem = dataclasses.replace(scara_problem, duration=0.02)
    python = problem.run_many(LAWS, engine="python")
    compiled = problem.run_many(LAWS, engine="native")
    for a, b in zip(python, compiled, strict=True):
        assert np.array_equal(a.q, b.q)
        assert np.array_equal(a.dq, b.dq)
        assert a.substeps == b.substeps
        # friction events ran: a joint held exactly at rest, or an event located
        assert np.any(a.dq[1:] == 0.0) or a.substeps.rejected > 0


@native
@pytest.mark.parametrize("name", ["ur5", "pendulum"])
def test_the_engines_agree_on_a_period_of_every_joint_kind(arms, name):
    robot = arms[name]
    viscous, coulomb = FRICTION[name]
    plant = plant_of(robot, coulomb, viscous=viscous)
    states = list(moving_states(robot, np.random.default_rng(11), 3))
    ends = {}
    for engine in ("python", "native"):
        log = BatchLog.empty(2, len(states), robot.nq, robot.nv)
        for b, (q, v, tau) in enumerate(states):
            log.q[0, b], log.dq[0, b], log.tau[0, b] = q, v, 30.0 * tau
        physics = make_physics(
            plant,
            log,
            PERIOD,
            1,
            "rk4",
            "per_step",
            engine,
            step_tolerance=(1e-12, 1e-10),
        )
        physics.advance(0, 0.0)
        ends[engine] = (log.q[1].copy(), log.dq[1].copy())
        assert physics.substep_counts(0).max > 1
    assert np.array_equal(ends["python"][0], ends["native"][0])
    assert np.array_equal(ends["python"][1], ends["native"][1])


def aba_calls_of(
    plant: Plant, robot: RobotModel, engine: str, monkeypatch, push: float = 0.5
):
    """ABA calls of 6 automatic periods from rest under gravity + ``push`` N m.

    The Python engine's are counted at ``pin.aba`` itself, the compiled
    one's by its stepper. Returns (calls, substep counts).
    """
    periods = 6
    log = BatchLog.empty(periods + 1, 1, robot.nq, robot.nv)
    q = pin.neutral(robot.model)
    gravity = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    log.q[0, 0], log.dq[0, 0] = q, 0.0
    log.tau[:, 0] = gravity + push
    calls = [0]
    aba = pin.aba

    def counted(*arguments):
        calls[0] += 1
        return aba(*arguments)

    physics = make_physics(
        plant, log, PERIOD, 1, "rk4", "per_step", engine, step_tolerance=(Q_TOL, DQ_TOL)
    )
    with monkeypatch.context() as patch:
        patch.setattr(pin, "aba", counted)
        for k in range(periods):
            physics.advance(k, k * PERIOD)
    counts = physics.substep_counts(0)
    if engine == "native":
        assert calls[0] == 0
        calls[0] = physics.stepper.aba_calls(0)
    return calls[0], counts


@native
def test_the_aba_calls_counted_are_those_dormand_prince_makes(arms, monkeypatch):
    robot = arms["scara"]
    # frictionless, the held torque never changes: first same as last, so a
    # period costs its first stage and six stages per substep tried
    calls, counts = aba_calls_of(
        plant_of(robot, 0.0), robot, "native", monkeypatch, push=300.0
    )
    substeps = round(counts.mean * counts.periods)
    assert counts.rejected > 0 and substeps > counts.periods
    assert calls == counts.periods + 6 * (substeps + counts.rejected)
    # with Coulomb friction a sign change refreshes the first stage: more
    # calls than that, as many as the Python engine makes at pin.aba
    plant = plant_of(robot, 2.0)
    calls, counts = aba_calls_of(plant, robot, "native", monkeypatch)
    python, python_counts = aba_calls_of(plant, robot, "python", monkeypatch)
    assert counts == python_counts
    substeps = round(counts.mean * counts.periods)
    assert calls > counts.periods + 6 * (substeps + counts.rejected)
    assert calls == python


@native
def test_a_fixed_step_counts_its_stages(arms):
    robot = arms["ur5"]
    for integrator, stages in (("rk4", 4), ("semi_implicit_euler", 1)):
        log = BatchLog.empty(4, 2, robot.nq, robot.nv)
        log.q[0] = pin.neutral(robot.model)
        log.dq[0], log.tau[:] = 0.0, 1.0
        physics = make_physics(
            plant_of(robot, 2.0), log, PERIOD / 5, 5, integrator, "per_step", "native"
        )
        for k in range(3):
            physics.advance(k, k * PERIOD)
        assert physics.stepper.aba_calls(1) == 3 * 5 * stages


@native
def test_a_native_batch_spreads_over_the_usable_cores(arms):
    robot = arms["scara"]
    log = BatchLog.empty(2, 8, robot.nq, robot.nv)
    physics = make_physics(
        plant_of(robot, 0.0), log, PERIOD, 1, "rk4", "per_step", "native"
    )
    assert physics.stepper.threads == min(8, usable_cores())


def test_campaign_tasks_keep_one_thread(scara_problem):
    from robust_ctrl.campaign.draw import draw_conditions, problem_for
    from robust_ctrl.model.uncertainty import UncertaintyDistribution

    distribution = UncertaintyDistribution()
    (draw,) = draw_conditions(distribution, scara_problem.nominal, 1, seed=0)
    task = problem_for(scara_problem, distribution, draw)
    assert task.options.threads == 1
    assert task.options.physics_step == "auto"


@pytest.mark.parametrize(
    ("changes", "named"),
    [
        ({"step_tolerance": (1e-10, 0.0)}, "step_tolerance \\(dq\\)"),
        ({"step_tolerance": (1e-10, 1e-8, 1e-6)}, "step_tolerance"),
        ({"step_tolerance": float("nan")}, "step_tolerance \\(q\\)"),
        ({"max_substeps": 0}, "max_substeps"),
        ({"physics_step": "fine"}, "physics_step"),
        (
            {"physics_step": "auto", "integrator": "semi_implicit_euler"},
            "integrator",
        ),
        ({"physics_step": "auto", "coulomb_sign": "per_stage"}, "coulomb_sign"),
    ],
)
def test_bad_automatic_step_options_are_refused_by_name(changes, named):
    with pytest.raises(ConfigurationError, match=named):
        RunOptions(**changes)


def test_the_command_line_reads_auto_and_the_tolerance():
    parser = argparse.ArgumentParser()
    defaults = RunOptions(control_period=PERIOD)
    add_run_options(parser, defaults)
    args = parser.parse_args(
        ["--physics-step", "auto", "--step-tolerance", "1e-9", "1e-7"]
    )
    options = run_options_from(args, defaults)
    assert options.physics_step == "auto"
    assert options.step_tolerance == (1e-9, 1e-7)
    assert run_options_from(parser.parse_args([]), defaults).physics_step is None
