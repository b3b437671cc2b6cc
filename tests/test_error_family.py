"""Every error a user can cause is a RobustCtrlError naming what was wrong.

A table of bad calls across the public API, each run for real: the error must
derive from RobustCtrlError (and stay a ValueError or TypeError where one was
documented), and its message must name the parameter.
"""

import numpy as np
import pytest

from robust_ctrl import (
    AdaptivePDSMC,
    ComputedTorqueController,
    DesignBasis,
    JointFriction,
    NominalModel,
    OnlineController,
    PDController,
    PDSlidingModeController,
    PIDController,
    Plant,
    Quintic,
    RobotModel,
    RobustCtrlError,
    RunOptions,
    SampledTrajectory,
    ScaraParameters,
    Sinusoid,
    SlidingModeController,
    TrackingProblem,
    integral_absolute_error,
    load_scara,
    make_controller,
    paper_reference,
    simulate,
)
from robust_ctrl.campaign.montecarlo import run_campaign
from robust_ctrl.model.uncertainty import (
    UncertaintyDistribution,
    add_payload,
    paper_uncertainty,
    scale_links,
)
from robust_ctrl.paper.scenario import PaperScenario

SCARA = load_scara()
NOMINAL = NominalModel(SCARA)
REFERENCE = paper_reference()
PLANT = Plant.from_model(SCARA)


def started_online():
    """An online PD controller that has seen t = 0.5 s."""
    online = OnlineController(PDController(4), REFERENCE, SCARA)
    online(0.5, np.zeros(4), np.zeros(4))
    return online


def campaign(**changes):
    base = PaperScenario(duration=0.01).problem()
    arguments = {"runs": 1, "seed": 0, **changes}
    return run_campaign(base, UncertaintyDistribution(), ["pd"], workers=1, **arguments)


#: (case, the call, the built-in kind it must also be, what the message names)
CASES = [
    # model loading
    (
        "urdf-missing",
        lambda: RobotModel.from_urdf("/no/such.urdf"),
        FileNotFoundError,
        "such.urdf",
    ),
    ("urdf-folder", lambda: RobotModel.from_urdf("/tmp"), IsADirectoryError, "folder"),
    ("urdf-not-xml", lambda: RobotModel.from_urdf_string("<robot"), ValueError, "URDF"),
    (
        "erd-unknown",
        lambda: RobotModel.from_example_robot_data("no_such_arm"),
        ValueError,
        "no_such_arm",
    ),
    ("model-type", lambda: RobotModel("scara"), TypeError, "model"),
    ("armature-negative", lambda: SCARA.with_armature(-1), ValueError, "armature"),
    ("armature-shape", lambda: SCARA.with_armature([1.0, 2.0]), ValueError, "armature"),
    (
        "armature-unknown-joint",
        lambda: SCARA.with_armature({"elbow": 0.1}),
        ValueError,
        "armature",
    ),
    ("lock-unknown-joint", lambda: SCARA.locked(["nope"]), ValueError, "nope"),
    ("urdf-path-type", lambda: RobotModel.from_urdf(3), TypeError, "path"),
    (
        "erd-name-type",
        lambda: RobotModel.from_example_robot_data(["ur5"]),
        TypeError,
        "name",
    ),
    ("scara-params-type", lambda: load_scara("table 2"), TypeError, "params"),
    ("armature-text", lambda: SCARA.with_armature("heavy"), ValueError, "armature"),
    ("lock-not-a-list", lambda: SCARA.locked(None), TypeError, "joint_names"),
    ("nominal-type", lambda: NominalModel("scara"), TypeError, "robot"),
    ("scara-gravity-text", lambda: ScaraParameters(gravity="g"), ValueError, "gravity"),
    ("friction-none-nv", lambda: JointFriction.none(-1), ValueError, "nv"),
    # uncertainty and payload
    ("level-text", lambda: paper_uncertainty(SCARA, level="high"), ValueError, "level"),
    ("payload-frame-type", lambda: add_payload(SCARA, None, 1.0), TypeError, "frame"),
    ("mass-width", lambda: UncertaintyDistribution(mass=1.5), ValueError, "mass"),
    (
        "friction-width",
        lambda: UncertaintyDistribution(friction=-0.1),
        ValueError,
        "friction",
    ),
    (
        "mass-not-a-number",
        lambda: UncertaintyDistribution(mass="a lot"),
        ValueError,
        "mass",
    ),
    (
        "payload-mass-nan",
        lambda: UncertaintyDistribution(payload_mass=np.nan),
        ValueError,
        "payload_mass",
    ),
    (
        "payload-frame-missing",
        lambda: add_payload(SCARA, "no_frame", 1.0),
        ValueError,
        "no_frame",
    ),
    (
        "payload-mass-negative",
        lambda: add_payload(SCARA, "tool0", -1.0),
        ValueError,
        "mass",
    ),
    (
        "payload-mass-text",
        lambda: add_payload(SCARA, "tool0", "heavy"),
        ValueError,
        "mass",
    ),
    (
        "payload-inertia-shape",
        lambda: add_payload(SCARA, "tool0", 1.0, rotational_inertia=np.eye(2)),
        ValueError,
        "rotational_inertia",
    ),
    (
        "payload-inertia-text",
        lambda: add_payload(SCARA, "tool0", 1.0, rotational_inertia="big"),
        ValueError,
        "rotational_inertia",
    ),
    (
        "payload-com-shape",
        lambda: add_payload(SCARA, "tool0", 1.0, com=[0.0, 0.0]),
        ValueError,
        "com",
    ),
    (
        "scale-negative",
        lambda: scale_links(SCARA, mass=[-1.0, 1.0, 1.0, 1.0]),
        ValueError,
        "mass",
    ),
    # controllers by key
    (
        "key-unknown",
        lambda: make_controller("smc_turbo", NOMINAL, {}),
        ValueError,
        "smc_turbo",
    ),
    (
        "key-bad-parameter",
        lambda: make_controller("pd", NOMINAL, {"gain": 1.0}),
        ValueError,
        "gain",
    ),
    (
        "key-absurd-gain",
        lambda: make_controller("pd", NOMINAL, {"kd": 1e308}),
        ValueError,
        "kd",
    ),
    ("key-type", lambda: make_controller(["pd"], NOMINAL, {}), TypeError, "name"),
    # controllers by class, bad gains
    ("pd-kp-negative", lambda: PDController(4, kp=-1.0), ValueError, "kp"),
    ("pd-kd-nan", lambda: PDController(4, kd=np.nan), ValueError, "kd"),
    ("pd-kd-absurd", lambda: PDController(4, kd=1e308), ValueError, "kd"),
    ("pid-ki-shape", lambda: PIDController(4, ki=[1.0, 2.0]), ValueError, "ki"),
    (
        "smc-phi-zero",
        lambda: SlidingModeController(NOMINAL, phi=0.0),
        ValueError,
        "phi",
    ),
    (
        "smc-switching",
        lambda: SlidingModeController(NOMINAL, switching="sgnn"),
        ValueError,
        "switching",
    ),
    ("pd-smc-k-text", lambda: PDSlidingModeController(4, k="big"), ValueError, "k"),
    (
        "adaptive-rate-inf",
        lambda: AdaptivePDSMC(4, adaptation_rate=np.inf),
        ValueError,
        "adaptation_rate",
    ),
    (
        "ct-kp-absurd",
        lambda: ComputedTorqueController(NOMINAL, kp=1e300),
        ValueError,
        "kp",
    ),
    ("nv-float", lambda: PDController(4.0), TypeError, "nv"),
    # references
    (
        "sinusoid-amplitude",
        lambda: Sinusoid(np.zeros(4), np.ones((2, 2))),
        ValueError,
        "amplitude",
    ),
    (
        "sinusoid-waveform",
        lambda: Sinusoid(np.zeros(4), np.ones(4), waveform="tri"),
        ValueError,
        "waveform",
    ),
    (
        "quintic-duration",
        lambda: Quintic(np.zeros(4), np.ones(4), -1.0),
        ValueError,
        "duration",
    ),
    (
        "sampled-times",
        lambda: SampledTrajectory([0.0, 0.0, 1.0], np.zeros((3, 4))),
        ValueError,
        "times",
    ),
    (
        "sampled-positions",
        lambda: SampledTrajectory([0.0, 1.0], np.zeros((3, 4))),
        ValueError,
        "positions",
    ),
    (
        "sinusoid-offset-text",
        lambda: Sinusoid("zero", np.ones(4)),
        ValueError,
        "offset",
    ),
    (
        "quintic-start-scalar",
        lambda: Quintic(0.0, np.ones(4), 1.0),
        ValueError,
        "start",
    ),
    # run options
    (
        "options-period",
        lambda: RunOptions(control_period=0.0),
        ValueError,
        "control_period",
    ),
    ("options-unknown", lambda: RunOptions().replace(speed=2), ValueError, "speed"),
    (
        "options-integrator",
        lambda: RunOptions(integrator="leapfrog"),
        ValueError,
        "integrator",
    ),
    ("options-delay", lambda: RunOptions(delay=-1), ValueError, "delay"),
    # simulate
    (
        "simulate-plant",
        lambda: simulate("scara", PDController(4), REFERENCE, 0.01),
        TypeError,
        "plant",
    ),
    (
        "simulate-duration",
        lambda: simulate(PLANT, PDController(4), REFERENCE, -1.0),
        ValueError,
        "duration",
    ),
    (
        "simulate-q0",
        lambda: simulate(PLANT, PDController(4), REFERENCE, 0.01, q0=np.zeros(3)),
        ValueError,
        "q0",
    ),
    (
        "simulate-nv",
        lambda: simulate(PLANT, PDController(2), REFERENCE, 0.01),
        ValueError,
        "nv",
    ),
    (
        "simulate-engine",
        lambda: simulate(PLANT, PDController(4), REFERENCE, 0.01, engine="gpu"),
        ValueError,
        "engine",
    ),
    # TrackingProblem.for_robot
    (
        "problem-nominal",
        lambda: TrackingProblem.for_robot("scara"),
        TypeError,
        "nominal",
    ),
    (
        "problem-period",
        lambda: TrackingProblem.for_robot(SCARA, control_period=-1e-3),
        ValueError,
        "control_period",
    ),
    (
        "problem-reference",
        lambda: TrackingProblem.for_robot(
            SCARA, reference=Sinusoid(np.zeros(2), np.ones(2)), control_period=1e-3
        ),
        ValueError,
        "reference",
    ),
    (
        "problem-controller",
        lambda: TrackingProblem.for_robot(
            SCARA, control_period=1e-3, controllers=["nope"]
        ),
        ValueError,
        "nope",
    ),
    (
        "problem-bandwidth",
        lambda: TrackingProblem.for_robot(SCARA, control_period=1e-3, bandwidth=0.0),
        ValueError,
        "bandwidth",
    ),
    (
        "problem-controllers-type",
        lambda: TrackingProblem.for_robot(SCARA, control_period=1e-3, controllers="pd"),
        TypeError,
        "controllers",
    ),
    (
        "problem-parameters-type",
        lambda: TrackingProblem.for_robot(
            SCARA, control_period=1e-3, controllers=["pd"], parameters={"pd": 3.0}
        ),
        TypeError,
        "parameters['pd']",
    ),
    (
        "design-uncertainty-type",
        lambda: DesignBasis.build(SCARA, REFERENCE, 0.15, 1e-3),
        TypeError,
        "uncertainty",
    ),
    # metrics
    ("iae-text", lambda: integral_absolute_error(np.arange(3.0), "e"), ValueError, "e"),
    (
        "iae-shape",
        lambda: integral_absolute_error(np.arange(3.0), np.zeros((2, 4))),
        ValueError,
        "signal",
    ),
    # OnlineController
    (
        "online-t-nan",
        lambda: started_online()(np.nan, np.zeros(4), np.zeros(4)),
        ValueError,
        "t must be finite",
    ),
    (
        "online-t-back",
        lambda: started_online()(0.4, np.zeros(4), np.zeros(4)),
        ValueError,
        "previous call's t = 0.5",
    ),
    (
        "online-q-shape",
        lambda: started_online()(0.6, np.zeros(3), np.zeros(4)),
        ValueError,
        "q must",
    ),
    (
        "online-stall",
        lambda: started_online()(5.5, np.zeros(4), np.zeros(4)),
        RuntimeError,
        "max_step",
    ),
    (
        "online-max-step",
        lambda: OnlineController(PDController(4), REFERENCE, SCARA, max_step=-1.0),
        ValueError,
        "max_step",
    ),
    (
        "online-law-type",
        lambda: OnlineController("pd", REFERENCE, SCARA),
        TypeError,
        "law",
    ),
    # run_campaign
    ("campaign-seed", lambda: campaign(seed=-1), ValueError, "seed"),
    ("campaign-seed-float", lambda: campaign(seed=1.5), ValueError, "seed"),
    ("campaign-runs", lambda: campaign(runs=0), ValueError, "runs"),
    (
        "campaign-controller",
        lambda: run_campaign(
            PaperScenario(duration=0.01).problem(),
            UncertaintyDistribution(),
            ["nope"],
            1,
        ),
        ValueError,
        "controllers",
    ),
]


def test_the_table_is_large():
    assert len(CASES) >= 30
    assert len({case for case, *_ in CASES}) == len(CASES)


@pytest.mark.filterwarnings("ignore")
@pytest.mark.parametrize(
    ("call", "kind", "names"),
    [case[1:] for case in CASES],
    ids=[case[0] for case in CASES],
)
def test_bad_input_is_a_robust_ctrl_error_naming_the_parameter(call, kind, names):
    with pytest.raises(RobustCtrlError) as caught:
        call()
    assert isinstance(caught.value, kind)
    assert names in str(caught.value)


class HugeDamping(PDController):
    """A PD law whose velocity gain reads 1e308: past any gain check."""

    def velocity_gain(self, x):
        return np.diag(np.full(self.nv, 1e308))


@pytest.mark.parametrize(
    "law",
    [HugeDamping(4), SlidingModeController(NOMINAL, phi=1e-310, switching="sat")],
    ids=["velocity-gain-1e308", "layer-gain-k-over-subnormal-phi"],
)
def test_the_period_check_refuses_what_overflows_naming_the_law(law):
    # M^-1 (K + L) overflows float64: numpy's eig would raise LinAlgError
    with pytest.raises(RobustCtrlError, match=type(law).__name__) as caught:
        simulate(PLANT, law, REFERENCE, 0.01, control_period=1e-3)
    assert isinstance(caught.value, ValueError)
    assert "too large" in str(caught.value)
