"""The compiled loop on continuous joints: the Kinova Jaco2's laws run compiled.

A continuous (unbounded revolute) joint's configuration is a point on the
circle, (cos, sin): nq = 2, nv = 1, and its error q_d ⊖ q is
``pinocchio::difference``, not q_d - q. The Kinova (example-robot-data's
``kinova``) has three, ``JointModelRUBZ`` on joints 1, 4 and 6 (nq 9, nv 6).
The Python engine (numpy laws, numpy physics, ``pin.difference`` per run) is
the reference: every law's compiled run must be its run to the bit, at a
fixed physics step and at the automatic one, alone or beside a user's own
Python law, true or sensed and delayed.
"""

import warnings

import numpy as np
import pytest

from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.simulation import simulate_many
from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.controllers.base import Controller, law_batch
from robust_ctrl.controllers.pd import PDController
from robust_ctrl.engine.sensor import Sensor
from robust_ctrl.errors import CompiledLoopNotice, ControllerFailed
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import scale_links
from robust_ctrl.native.extension import law_rows, native_available
from robust_ctrl.reference.poses import default_reference

pytestmark = pytest.mark.skipif(
    not native_available(), reason="the compiled engine was not built"
)

DURATION = 0.2
#: The Kinova's continuous joints, as tangent (nv) indices.
CONTINUOUS = (0, 3, 5)


@pytest.fixture(scope="module")
def kinova():
    """A designed 1 kHz problem on the Kinova, its true arm off the nominal.

    Rotors of 0.05 kg m^2 (without them the wrist is past the 1 kHz
    zero-order-hold limit); the true links 10 % heavier with 1-3 N m of
    Coulomb and 0.5-2 N m s / rad of viscous friction, so that every law
    tracks with errors far above the 1e-8 rad where SO(2)'s difference
    rounds to 0 (tests/test_mujoco.py).
    """
    robot = RobotModel.from_example_robot_data("kinova").with_armature(0.05)
    true = scale_links(robot, mass=np.full(robot.nv, 1.1))
    true.model.friction[:] = np.linspace(1.0, 3.0, robot.nv)
    true.model.damping[:] = np.linspace(0.5, 2.0, robot.nv)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return TrackingProblem.for_robot(
            robot, true, control_period=1e-3, duration=DURATION
        )


def test_the_kinova_has_continuous_joints(kinova):
    model = kinova.nominal.model
    kinds = [model.joints[j].shortname() for j in range(1, model.njoints)]
    assert [kinds[i] for i in CONTINUOUS] == ["JointModelRUBZ"] * 3
    assert (model.nq, model.nv) == (9, 6)


def twin_of(problem, name):
    """The key of the compiled twin that ``name``'s law batch names."""
    return type(law_batch([problem.controller(name)])).TWIN


def run(problem, laws, engine, duration=DURATION, **options):
    """Outcomes of ``laws()`` on ``engine`` and the compiled-loop notices."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        outcomes = simulate_many(
            problem.plant(),
            laws(),
            problem.reference,
            duration,
            q0=problem.q0,
            dq0=problem.dq0,
            options=problem.options.replace(engine=engine, **options),
        )
    notices = [str(w.message) for w in caught if w.category is CompiledLoopNotice]
    return outcomes, notices


def assert_same_runs(python, native):
    for a, b in zip(python, native, strict=True):
        assert type(a) is type(b)
        a = a.log if isinstance(a, ControllerFailed) else a
        b = b.log if isinstance(b, ControllerFailed) else b
        for field in ("q", "dq", "tau", "controller_state", "e"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


@pytest.mark.parametrize("step", [1e-4, "auto"], ids=["fixed", "auto"])
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_every_law_runs_compiled_to_the_python_engines_bit(kinova, name, step):
    def laws():
        return [kinova.controller(name)]

    (python,), _ = run(kinova, laws, "python", physics_step=step)
    key = twin_of(kinova, name)
    before = law_rows()[key]
    (native,), notices = run(kinova, laws, "native", physics_step=step)
    assert notices == []
    assert (python.engine, python.compiled) == ("python", False)
    assert (native.engine, native.compiled) == ("native", True)
    # the twin computed the torques of every instant 0 .. n
    assert law_rows()[key] - before == round(DURATION / 1e-3) + 1
    assert_same_runs([python], [native])
    # a loop that tracks, on every continuous joint, not 0 == 0
    e = np.abs(python.e[:, CONTINUOUS])
    assert np.all(e.max(axis=0) > 1e-7) and e.max() < 0.1


class TanhPD(Controller):
    """A user's own law, no batch and so no compiled twin: PD plus k tanh(S)."""

    def __init__(self, nv, fail_at=None):
        self.nv = nv
        self.gamma = np.full(nv, 25.0)
        self.fail_at = fail_at

    def compute(self, x):
        if self.fail_at is not None and x.t >= self.fail_at:
            raise RuntimeError("the user's law gave up")
        S = self.gamma * x.e + x.de
        return 400.0 * x.e + 16.0 * x.de + 2.0 * np.tanh(S / 0.05)

    def velocity_gain(self, x):
        return np.diag(np.full(self.nv, 16.0))


#: The built-in laws of the mixed batches: a stateless, a stateful and a
#: model-based reading each.
BUILT_IN = ("smc_sat", "pd_smc", "adaptive_switching", "pid", "computed_torque")
#: The mixed batches' runs, in s (the Python engine's automatic step is slow).
MIXED_DURATION = 0.1


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"physics_step": 1e-4, "delay": 2},
        {
            "sensor": Sensor(
                position_noise=1e-5,
                velocity="filtered_difference",
                cutoff_hz=200.0,
                seed=3,
            ),
            "delay": 1,
        },
    ],
    ids=["true", "delayed", "sensed-delayed"],
)
def test_a_user_law_beside_compiled_ones_keeps_every_run_to_the_bit(kinova, options):
    # the sensed runs' noise is drawn in Python and handed to the compiled
    # laws with the delayed reference (q_d of nq entries, dq_d, ddq_d)
    nv = kinova.nominal.nv

    def laws():
        return [kinova.controller(n) for n in BUILT_IN] + [
            TanhPD(nv, fail_at=0.05),
            TanhPD(nv),
        ]

    python, _ = run(kinova, laws, "python", MIXED_DURATION, **options)
    native, notices = run(kinova, laws, "native", MIXED_DURATION, **options)
    assert isinstance(native[-2], ControllerFailed) and "gave up" in str(native[-2])
    assert_same_runs(python, native)
    logs = [o.log if isinstance(o, ControllerFailed) else o for o in native]
    assert [o.compiled for o in logs] == [True] * len(BUILT_IN) + [False, False]
    # said per run that computes in Python, naming its law
    assert len(notices) == 2 and all("TanhPD" in n for n in notices)


def test_a_continuous_pendulum_runs_compiled_as_the_python_engine():
    # the double pendulum of example-robot-data: two continuous joints, the
    # errors alone (PD reads nothing else) carry the manifold; rotors of
    # 0.01 kg m^2 keep kd / inertia within the 1 kHz loop's reach
    robot = RobotModel.from_example_robot_data(
        "double_pendulum_continuous"
    ).with_armature(0.01)
    assert (robot.nq, robot.nv) == (4, 2)

    def laws():
        return [
            PDController(robot.nv, kp=10.0, kd=1.0),
            PDController(robot.nv, kp=20.0, kd=1.0),
        ]

    outcomes = {}
    for engine in ("python", "native"):
        with warnings.catch_warnings():
            warnings.simplefilter("error", CompiledLoopNotice)
            outcomes[engine] = simulate_many(
                Plant.from_model(robot),
                laws(),
                default_reference(robot),
                0.5,
                engine=engine,
                control_period=1e-3,
            )
    assert [(o.engine, o.compiled) for o in outcomes["native"]] == [
        ("native", True)
    ] * 2
    assert_same_runs(outcomes["python"], outcomes["native"])
