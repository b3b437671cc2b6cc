"""Laws over a batch, and batches of runs on different plants.

The reference semantics is a law's single-run ``compute`` and a run
simulated alone: every batched figure here is compared with those, bit for
bit, on the SCARA and on robots the paper never saw.
"""

import dataclasses
import warnings

import numpy as np
import pytest

from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.simulation import simulate, simulate_many
from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.controllers.adaptive_pd_smc import AdaptivePDSMC
from robust_ctrl.controllers.base import (
    BatchState,
    LawBatch,
    TrackingState,
    law_batch,
)
from robust_ctrl.controllers.pd import PDController, PIDController
from robust_ctrl.controllers.pd_smc import PDSlidingModeController
from robust_ctrl.controllers.registry import registration
from robust_ctrl.controllers.smc import SlidingModeController
from robust_ctrl.engine.sensor import Sensor
from robust_ctrl.errors import (
    ConfigurationError,
    ControllerFailed,
    ControlPeriodWarning,
    SimulationDiverged,
)
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import scale_links
from robust_ctrl.native.extension import native_available
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.reference.base import ReferencePoint

ENGINES = ["python", "native"] if native_available() else ["python"]


@pytest.fixture(scope="module")
def paper():
    return PaperScenario(duration=0.3).problem()


@pytest.fixture(scope="module")
def ur5():
    robot = RobotModel.from_example_robot_data("ur5").with_armature(0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return TrackingProblem.for_robot(robot, duration=0.05, control_period=1e-3)


def laws_with_own_gains(problem, name, nominal, count, rng):
    """``count`` laws of one key on ``nominal``, each with its own gains."""
    parameters = problem.design.parameters(name)
    laws = []
    for _ in range(count):
        scaled = {
            key: value * rng.uniform(0.8, 1.2, np.shape(value))
            if key in ("kp", "k", "phi", "adaptation_rate", "ki", "rho_max")
            else value
            for key, value in parameters.items()
        }
        if "kd" in scaled and "gamma" in scaled:
            scaled["gamma"] = scaled["kp"] / scaled["kd"]
        laws.append(registration(name).build(nominal, scaled))
    return laws


@pytest.mark.parametrize("robot", ["paper", "ur5"])
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_a_batch_is_its_laws_run_by_run_to_the_bit(request, robot, name):
    problem = request.getfixturevalue(robot)
    rng = np.random.default_rng(3)
    nominal = problem.nominal_model()
    batched = laws_with_own_gains(problem, name, nominal, 5, np.random.default_rng(1))
    alone = laws_with_own_gains(problem, name, nominal, 5, np.random.default_rng(1))
    batch = law_batch(batched)
    assert isinstance(batch, LawBatch)
    nq, nv = problem.nominal.nq, problem.nominal.nv
    for _ in range(40):
        t = float(rng.uniform(0, 1))
        r = problem.reference.sample(t)
        r = ReferencePoint(r.q, r.dq, r.ddq + rng.normal(0, 1, nv))
        Q = r.q + rng.normal(0, 0.05, (5, nq))
        V = r.dq + rng.normal(0, 0.5, (5, nv))
        # errors inside and outside a boundary layer of 0.02
        E, DE = r.q - Q, r.dq - V
        DE[::2] *= 1e-3
        x = BatchState(t, Q, V, r, E, DE)
        singles = [TrackingState(t, Q[b], V[b], r, E[b], DE[b]) for b in range(5)]
        torques = batch.compute(x)
        expected = np.array([law.compute(s) for law, s in zip(alone, singles)])
        np.testing.assert_array_equal(torques, expected)
        batch.advance(x, 1e-3)
        for law, s in zip(alone, singles):
            law.advance(s, 1e-3)
        if batch.state is not None:
            np.testing.assert_array_equal(batch.state, [law.state for law in alone])
    # the batch's own state, given back, is what each law alone reached
    batch.write_back()
    for mine, theirs in zip(batched, alone):
        np.testing.assert_array_equal(mine.state, theirs.state)


@pytest.mark.parametrize(
    "make",
    [
        lambda n: PDSlidingModeController(4, switching="tanh"),
        lambda n: PDSlidingModeController(4, switching="sign"),
        lambda n: SlidingModeController(n, switching="tanh"),
        lambda n: SlidingModeController(n, friction_compensation="none"),
        lambda n: AdaptivePDSMC(4, adaptation="switching_gain", rho_max=0.5),
        lambda n: AdaptivePDSMC(4, rho_max=0.01, rho0=0.005),
    ],
    ids=[
        "pdsmc-tanh",
        "pdsmc-sign",
        "smc-tanh",
        "smc-no-friction",
        "adaptive-sw-max",
        "adaptive-clipped",
    ],
)
def test_every_option_of_a_law_batches_to_the_bit(paper, make):
    nominal = paper.nominal_model()
    batched, alone = (
        [make(nominal) for _ in range(3)],
        [make(nominal) for _ in range(3)],
    )
    batch = law_batch(batched)
    rng = np.random.default_rng(5)
    for _ in range(60):
        r = ReferencePoint(*rng.normal(0, 1, (3, 4)))
        Q, V = rng.normal(0, 1, (2, 3, 4))
        E, DE = rng.normal(0, 0.03, (2, 3, 4))
        x = BatchState(0.5, Q, V, r, E, DE)
        singles = [TrackingState(0.5, Q[b], V[b], r, E[b], DE[b]) for b in range(3)]
        np.testing.assert_array_equal(
            batch.compute(x), [c.compute(s) for c, s in zip(alone, singles)]
        )
        batch.advance(x, 1e-3)
        for c, s in zip(alone, singles):
            c.advance(s, 1e-3)
    batch.write_back()
    for mine, theirs in zip(batched, alone):
        np.testing.assert_array_equal(mine.state, theirs.state)


def test_a_subclass_or_a_replaced_compute_runs_on_its_own():
    class Scheduled(PDController):
        def compute(self, x):
            return 2.0 * super().compute(x)

    assert law_batch([Scheduled(4), Scheduled(4)]) is None
    patched = PDController(4)
    patched.compute = lambda x: np.zeros(4)
    assert law_batch([patched, PDController(4)]) is None
    assert law_batch([PDController(4)]) is not None


def draws(problem, count, seed=0):
    """``count`` plants around the true one: masses and friction drawn."""
    rng = np.random.default_rng(seed)
    nominal = problem.nominal
    links = len(nominal.joint_names)
    return [
        Plant.from_model(
            scale_links(
                nominal,
                rng.uniform(0.85, 1.15, links),
                rng.uniform(0.85, 1.15, nominal.nv),
                rng.uniform(0.85, 1.15, nominal.nv),
            )
        )
        for _ in range(count)
    ]


@pytest.mark.parametrize("engine", ENGINES)
def test_runs_on_their_own_plants_are_each_run_alone(paper, engine):
    plants = draws(paper, 3)
    names = ["smc_sgn", "adaptive_additive", "pid"]
    runs = [(p, n) for p in plants for n in names]
    rng = np.random.default_rng(2)
    start = paper.reference.sample(0.0)
    q0 = start.q + rng.normal(0, 0.01, (len(runs), 4))
    options = dataclasses.replace(paper.options, engine=engine)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ControlPeriodWarning)
        together = simulate_many(
            [p for p, _ in runs],
            [paper.controller(n) for _, n in runs],
            paper.reference,
            paper.duration,
            q0=q0,
            options=options,
        )
        for b, (plant, name) in enumerate(runs):
            alone = simulate(
                plant,
                paper.controller(name),
                paper.reference,
                paper.duration,
                q0=q0[b],
                options=options,
            )
            for field in ("q", "dq", "tau", "controller_state"):
                np.testing.assert_array_equal(
                    getattr(together[b], field), getattr(alone, field)
                )
    # the draws differ, and so do their runs
    assert not np.array_equal(together[0].q, together[3].q)


@pytest.mark.parametrize("engine", ENGINES)
def test_runs_on_plants_with_and_without_motors_are_each_run_alone(paper, engine):
    from robust_ctrl.model.motor import JointMotor

    plain = draws(paper, 2)
    motors = [
        None,
        JointMotor(4, time_constant=2e-3, delay=0.4e-3),
        JointMotor(4, delay=[0.0, 1.5e-3, 0.0, 0.2e-3], resolution=0.05),
    ]
    plants = [
        Plant(p.dynamics, p.friction, effort_limit=p.effort_limit, motor=m)
        for p in plain
        for m in motors
    ]
    names = ["smc_sat", "computed_torque"] * 3
    options = dataclasses.replace(paper.options, engine=engine)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ControlPeriodWarning)
        together = simulate_many(
            plants,
            [paper.controller(n) for n in names],
            paper.reference,
            0.1,
            options=options,
        )
        for b, (plant, name) in enumerate(zip(plants, names, strict=True)):
            alone = simulate(
                plant, paper.controller(name), paper.reference, 0.1, options=options
            )
            for field in ("q", "dq", "tau", "tau_applied"):
                np.testing.assert_array_equal(
                    getattr(together[b], field), getattr(alone, field)
                )
            assert (alone.tau_applied is None) == (plant.motor is None)
    # a motor changes the run
    assert not np.array_equal(together[0].q, together[1].q)


def test_a_run_that_stops_leaves_its_batch_bit_identical(paper):
    # the second run starts faster than the divergence limit on joint 2 and
    # stops at once; the runs of the same law (and batch) go on
    plants = draws(paper, 3)
    dq0 = np.tile(paper.reference.sample(0.0).dq, (3, 1))
    dq0[1, 1] = 2.0 * paper.options.divergence_speed
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ControlPeriodWarning)
        outcomes = simulate_many(
            plants,
            [paper.controller("pid") for _ in plants],
            paper.reference,
            paper.duration,
            dq0=dq0,
            options=paper.options,
        )
        alone = simulate(
            plants[2],
            paper.controller("pid"),
            paper.reference,
            paper.duration,
            options=paper.options,
        )
    assert isinstance(outcomes[1], SimulationDiverged) and outcomes[1].joint == 1
    assert outcomes[1].time == pytest.approx(paper.control_period)
    np.testing.assert_array_equal(outcomes[2].q, alone.q)
    np.testing.assert_array_equal(outcomes[2].controller_state, alone.controller_state)


class GivesUp(LawBatch):
    """A batch that always raises: its laws must then run one by one."""

    def compute(self, x):
        raise RuntimeError("batched table lookup failed")


class Lookup(PDController):
    """A PD law with a batch of its own that fails, and a single compute that
    raises from ``t_raise`` on."""

    def __init__(self, t_raise=np.inf):
        super().__init__(4)
        self.t_raise = t_raise

    def compute(self, x):
        if x.t >= self.t_raise:
            raise ZeroDivisionError("gain schedule hit zero")
        return super().compute(x)

    @classmethod
    def batch(cls, controllers):
        return GivesUp(controllers)


def test_a_batch_that_raises_falls_back_to_its_laws_one_by_one(paper):
    plant = paper.plant()
    outcomes = simulate_many(
        plant,
        [Lookup(), Lookup(t_raise=0.1)],
        paper.reference,
        0.2,
        options=paper.options,
    )
    alone = simulate(
        plant, PDController(4), paper.reference, 0.2, options=paper.options
    )
    np.testing.assert_array_equal(outcomes[0].q, alone.q)
    assert isinstance(outcomes[1], ControllerFailed)
    assert "Lookup.compute raised ZeroDivisionError" in str(outcomes[1])
    assert outcomes[1].time == pytest.approx(0.1)


def test_delayed_and_sensed_runs_batch_to_the_bit(paper):
    sensor = Sensor(position_noise=1e-4, velocity="filtered_difference", seed=4)
    options = paper.options.replace(delay=3, sensor=sensor)
    names = ["adaptive_switching", "smc_sat", "pd_smc"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ControlPeriodWarning)
        together = simulate_many(
            paper.plant(),
            [paper.controller(n) for n in names * 2],
            paper.reference,
            paper.duration,
            options=options,
        )
        for b, name in enumerate(names * 2):
            alone = simulate(
                paper.plant(),
                paper.controller(name),
                paper.reference,
                paper.duration,
                options=options,
            )
            np.testing.assert_array_equal(together[b].tau, alone.tau)
            np.testing.assert_array_equal(
                together[b].controller_state, alone.controller_state
            )


def test_bad_batches_are_refused_with_their_names(paper, ur5):
    laws = [paper.controller("pd") for _ in range(2)]
    with pytest.raises(ConfigurationError, match=r"one per controller \(2\), got 3"):
        simulate_many([paper.plant()] * 3, laws, paper.reference, 0.01)
    with pytest.raises(
        ConfigurationError, match=r"plant\[1\] has joints \[\(.shoulder_pan_joint"
    ):
        simulate_many([paper.plant(), ur5.plant()], laws, paper.reference, 0.01)
    with pytest.raises(TypeError, match=r"plant\[1\] must be"):
        simulate_many([paper.plant(), "scara"], laws, paper.reference, 0.01)
    with pytest.raises(
        ConfigurationError, match=r"q0 must have shape \(4,\) or \(2, 4\)"
    ):
        simulate_many(paper.plant(), laws, paper.reference, 0.01, q0=np.zeros((3, 4)))
    nan = np.zeros((2, 4))
    nan[1, 2] = np.nan
    with pytest.raises(
        ConfigurationError, match=r"dq0 must be finite, got nan at row 1, index 2"
    ):
        simulate_many(paper.plant(), laws, paper.reference, 0.01, dq0=nan)


@pytest.mark.skipif(not native_available(), reason="the compiled engine was not built")
@pytest.mark.parametrize("robot", ["paper", "ur5"])
def test_the_compiled_loop_is_the_python_loop_to_the_bit(request, robot):
    # every registered law, several of each on their own plants, effort
    # limits where the robot has them: the compiled loop (engine "native")
    # against numpy laws on the Python engine
    problem = request.getfixturevalue(robot)
    plants = draws(problem, 2, seed=4)
    names = list(CONTROLLER_NAMES)
    runs = [(p, n) for p in plants for n in names]
    outcomes = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for engine in ("python", "native"):
            outcomes[engine] = simulate_many(
                [p for p, _ in runs],
                [problem.controller(n) for _, n in runs],
                problem.reference,
                problem.duration,
                options=problem.options.replace(engine=engine),
            )
    for python, native in zip(outcomes["python"], outcomes["native"]):
        assert type(python) is type(native)
        for field in ("q", "dq", "tau", "controller_state"):
            np.testing.assert_array_equal(
                getattr(python, field), getattr(native, field)
            )


@pytest.mark.skipif(not native_available(), reason="the compiled engine was not built")
def test_the_compiled_loop_hands_a_non_finite_torque_to_the_python_rows(paper):
    # kp = 1e12 (the largest gain taken) on an error of 1e300 rad is an
    # infinite torque at t = 0; with effort limits the loop must stop that
    # run before clipping hides it
    limited = Plant.from_model(paper.true, effort_limit=50.0)
    q0 = paper.reference.sample(0.0).q + np.array([1e300, 0.0, 0.0, 0.0])
    outcomes = {}
    for engine in ("python", "native"):
        laws = [PDController(4, kp=1e12), PDController(4)]
        outcomes[engine] = simulate_many(
            limited,
            laws,
            paper.reference,
            0.05,
            q0=q0,
            engine=engine,
            check_period=False,
        )
    for python, native in zip(outcomes["python"], outcomes["native"]):
        assert type(python) is type(native)
    bad = outcomes["native"][0]
    assert isinstance(bad, SimulationDiverged) and "non-finite torque" in str(bad)
    assert bad.time == 0.0 and bad.joint == 0
    np.testing.assert_array_equal(outcomes["python"][1].q, outcomes["native"][1].q)


class StuckIntegral(LawBatch):
    """A PID batch whose advance always raises: its laws then run one by one."""

    def __init__(self, controllers):
        super().__init__(controllers)
        self.inner = PIDController.batch(controllers)

    def compute(self, x):
        return self.inner.compute(x)

    def advance(self, x, dt):
        self.inner.integral += 1.0  # moves, then raises: must be undone
        raise FloatingPointError("integral table overflow")

    @property
    def state(self):
        return self.inner.integral


class WindsUp(PIDController):
    """A PID law with a failing batch, whose own advance raises from ``t_raise``."""

    def __init__(self, t_raise=np.inf):
        super().__init__(4)
        self.t_raise = t_raise

    def advance(self, x, dt):
        if x.t >= self.t_raise:
            raise OverflowError("integral wound up")
        super().advance(x, dt)

    @classmethod
    def batch(cls, controllers):
        return StuckIntegral(controllers)


def test_a_batch_whose_advance_raises_is_undone_and_run_law_by_law(paper):
    plant = paper.plant()
    options = paper.options
    outcomes = simulate_many(
        plant, [WindsUp(), WindsUp(t_raise=0.1)], paper.reference, 0.2, options=options
    )
    alone = simulate(plant, PIDController(4), paper.reference, 0.2, options=options)
    np.testing.assert_array_equal(outcomes[0].q, alone.q)
    np.testing.assert_array_equal(outcomes[0].controller_state, alone.controller_state)
    assert isinstance(outcomes[1], ControllerFailed)
    assert "WindsUp.advance raised OverflowError" in str(outcomes[1])


def test_a_delay_longer_than_a_chunk_reads_the_states_it_measured(paper, monkeypatch):
    # the delayed states must not be the chunk buffer's rows, which a delay
    # of more than a chunk would read after they were rewritten: SMC's RNEA
    # reads q and dq themselves
    from robust_ctrl.closed_loop import batch

    options = paper.options.replace(delay=100, check_period=False)
    names = ["smc_sat", "computed_torque"]

    def run():
        return simulate_many(
            paper.plant(),
            [paper.controller(n) for n in names],
            paper.reference,
            0.05,
            options=options,
        )

    long_chunks = run()
    monkeypatch.setattr(batch, "CHUNK", 64)
    short_chunks = run()
    for a, b in zip(long_chunks, short_chunks):
        np.testing.assert_array_equal(a.tau, b.tau)


FORKED = """
import multiprocessing, sys
import numpy as np
from robust_ctrl.paper import PaperScenario
from robust_ctrl.closed_loop.simulation import simulate_many

problem = PaperScenario(duration=0.02).problem()

def batch():
    laws = [problem.controller("pd") for _ in range(64)]
    outcomes = simulate_many(problem.plant(), laws, problem.reference, 0.02,
                             options=problem.options, threads=2, check_period=False)
    return outcomes[-1].q

def child(queue):
    queue.put(batch())

if __name__ == "__main__":
    mine = batch()  # OpenMP's threads start here, in the parent
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    process = context.Process(target=child, args=(queue,))
    process.start()
    theirs = queue.get(timeout=60)
    process.join(60)
    print("same" if np.array_equal(mine, theirs) else "different", process.exitcode)
"""


@pytest.mark.skipif(not native_available(), reason="the compiled engine was not built")
def test_a_process_forked_after_two_threads_stepped_does_not_hang(tmp_path):
    # GNU libgomp hangs in a forked child's first parallel region when the
    # parent had started OpenMP threads; the child must step on one thread
    import subprocess
    import sys

    script = tmp_path / "forked.py"
    script.write_text(FORKED)
    result = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["same", "0"]
