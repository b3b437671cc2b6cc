"""Work bounded by what is asked: every size that scales memory has one cap.

Before, a task-space circle at a very low frequency tried to allocate 9 TiB
(its one period solved at 5 ms knots), a line whose move time was far beyond
the run solved inverse kinematics over the whole move, a log ``.npz`` with
two ``q.npy`` members was checked on one and read from the other, and a
subnormal ``max_error`` reported finished runs as diverged. Here the work
done is counted (knots solved, rows allocated), not timed or measured in
memory: those are benchmarks.
"""

from __future__ import annotations

import math
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from robust_ctrl import caps
from robust_ctrl.closed_loop.inputs import available_memory
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.closed_loop.simulation import simulate
from robust_ctrl.controllers.registry import make_controller
from robust_ctrl.engine.log import LogRecorder, SimulationLog
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.nominal import NominalModel
from robust_ctrl.model.plant import Plant
from robust_ctrl.reference.poses import default_reference
from robust_ctrl.reference.task_space import KNOT_SPACING, TaskSpaceReference
from robust_ctrl.robots.scara import load_scara

SCRIPT = [sys.executable, "-m", "robust_ctrl.cli"]
#: A SCARA pose with the elbow bent (its zero pose is stretched: singular).
POSE = np.array([0.5, 1.0, -0.2, 0.0])
RUN = 1.0
#: Knots over RUN at the default spacing: RUN / KNOT_SPACING intervals.
RUN_KNOTS = round(RUN / KNOT_SPACING) + 1


@pytest.fixture(scope="module")
def scara():
    return load_scara()


def frame_position(robot, q):
    """Where tool0 is at q, by Pinocchio's forward kinematics."""
    import pinocchio as pin

    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.model.getFrameId("tool0")].translation.copy()


# --- paths are solved over the run's duration only ---------------------------


def test_a_very_slow_circle_is_solved_over_the_run_only(scara):
    # one turn every 2 pi / 1e-6 s = 73 days: 1.3e9 knots before
    frequency = 1e-6
    reference = TaskSpaceReference.circle(
        scara, "tool0", radius=0.05, frequency=frequency, pose=POSE, horizon=RUN
    )
    assert len(reference.knots) == RUN_KNOTS
    assert reference.horizon == RUN
    # the frame is on the circle's formula at the run's times (forward
    # kinematics of the solved q, not the module's own evaluation)
    center = frame_position(scara, POSE)
    for t in (0.0, 0.37, RUN):
        q = reference.sample(t).q
        angle = frequency * t
        expected = center + 0.05 * np.array([math.cos(angle), math.sin(angle), 0.0])
        assert np.linalg.norm(frame_position(scara, q) - expected) < 1e-9
    # a time past the horizon is refused, not extrapolated
    with pytest.raises(ConfigurationError, match=r"outside \[0, 1\] s"):
        reference.sample(2.0)


def test_without_a_horizon_the_knot_cap_refuses_before_solving(scara):
    with pytest.raises(ConfigurationError) as caught:
        TaskSpaceReference.circle(
            scara, "tool0", radius=0.05, frequency=1e-6, pose=POSE
        )
    message = str(caught.value)
    assert f"MAX_KNOTS = {caps.MAX_KNOTS}" in message
    assert "horizon=" in message


def test_a_line_longer_than_the_run_is_solved_over_the_run(scara):
    move = 10.0
    short = TaskSpaceReference.line(
        scara,
        "tool0",
        displacement=[0.05, 0.0, 0.0],
        duration=move,
        pose=POSE,
        horizon=RUN,
    )
    assert len(short.knots) == RUN_KNOTS
    # the whole move, solved at the same knot times, is the same reference
    # over the run (the warm start of each knot is its predecessor's)
    whole = TaskSpaceReference.line(
        scara, "tool0", displacement=[0.05, 0.0, 0.0], duration=move, pose=POSE
    )
    assert len(whole.knots) == round(move / KNOT_SPACING) + 1
    times = np.linspace(0.0, RUN, 101)
    for a, b in zip(short.sample_many(times), whole.sample_many(times)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    # a line of a day within a run of 1 s: 201 knots, not 17 million
    day = TaskSpaceReference.line(
        scara,
        "tool0",
        displacement=[0.05, 0.0, 0.0],
        duration=86_400.0,
        pose=POSE,
        horizon=RUN,
    )
    assert len(day.knots) == RUN_KNOTS


def test_a_horizon_at_least_the_path_solves_the_whole_path(scara):
    reference = TaskSpaceReference.circle(
        scara, "tool0", radius=0.05, frequency=2 * math.pi, pose=POSE, horizon=5.0
    )
    # one period of 1 s, repeating: defined at every time
    assert reference.horizon == math.inf
    assert len(reference.knots) == RUN_KNOTS
    np.testing.assert_allclose(
        reference.sample(3.25).q, reference.sample(0.25).q, rtol=0, atol=1e-12
    )


def test_a_problem_longer_than_its_references_horizon_is_refused(scara):
    reference = TaskSpaceReference.line(
        scara,
        "tool0",
        displacement=[0.05, 0.0, 0.0],
        duration=10.0,
        pose=POSE,
        horizon=RUN,
    )
    with pytest.raises(ConfigurationError, match=r"horizon \(1 s\)"):
        TrackingProblem.for_robot(
            scara,
            reference=reference,
            control_period=1e-3,
            duration=2.0,
            controllers=["pd"],
        )


@pytest.mark.parametrize(
    "path",
    [
        "circle,frame=tool0,radius=0.05,frequency=1e-6",
        "line,frame=tool0,displacement=[0.05 0 0],move_time=86400",
    ],
)
def test_the_command_line_solves_the_path_over_duration(path, tmp_path):
    pose = "pose=[" + " ".join(map(str, POSE)) + "]"
    result = subprocess.run(
        [
            *SCRIPT,
            "track",
            "--robot",
            "scara",
            "--path",
            f"{path},{pose}",
            "--duration",
            str(RUN),
            "--controllers",
            "pd",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert "settled task |e|" in result.stdout


# --- logged samples -----------------------------------------------------------


def test_a_full_log_above_the_cap_is_refused_before_it_is_allocated():
    nq = nv = 4
    per_row = LogRecorder.bytes_needed(2, 1, nq, nv, 0) // 2
    rows = caps.MAX_LOG_BYTES // per_row + 2
    with pytest.raises(ConfigurationError, match="MAX_LOG_BYTES = 1073741824"):
        LogRecorder(rows, 1, nq, nv, 0, np.ones(nv), None)
    # record_every=4, which the message proposes, brings it under the cap
    assert LogRecorder.bytes_needed(rows, 4, nq, nv, 0) <= caps.MAX_LOG_BYTES


def test_a_run_whose_full_log_exceeds_the_cap_is_refused_before_stepping(scara):
    reference = default_reference(scara)
    law = make_controller("pd", NominalModel(scara), {"kp": 100.0, "kd": 20.0})
    # 4000 s at 1 kHz: 4e6 rows of 37 floats, 1.2 GB
    available = available_memory()
    if available is not None and available < 2 * caps.MAX_LOG_BYTES:
        pytest.skip("the memory check refuses this run before the cap")
    with pytest.raises(ConfigurationError, match="MAX_LOG_BYTES"):
        simulate(
            Plant.from_model(scara),
            law,
            reference,
            4000.0,
            control_period=1e-3,
            physics_step=1e-3,
            check_period=False,
        )


# --- log archives -------------------------------------------------------------


def test_a_log_with_two_members_of_one_name_is_refused_naming_it(scara, tmp_path):
    reference = default_reference(scara)
    law = make_controller("pd", NominalModel(scara), {"kp": 100.0, "kd": 20.0})
    log = simulate(
        Plant.from_model(scara),
        law,
        reference,
        0.01,
        control_period=1e-3,
        physics_step=1e-4,
        check_period=False,
    )
    saved = tmp_path / "saved.npz"
    log.save(saved)
    assert np.array_equal(SimulationLog.load(saved).q, log.q)
    rows, nq = log.q.shape
    forged = tmp_path / "two-q.npz"
    with (
        zipfile.ZipFile(saved) as source,
        zipfile.ZipFile(forged, "w") as target,
    ):
        for info in source.infolist():
            target.writestr(info.filename, source.read(info))
        # a second q.npy, far larger than the first: one checked, one read
        header = np.lib.format.header_data_from_array_1_0(np.empty((rows, nq)))
        header["shape"] = (2**28, nq)
        with pytest.warns(UserWarning, match="Duplicate name"):
            with target.open("q.npy", "w") as stream:
                np.lib.format.write_array_header_1_0(stream, header)
                stream.write(bytes(64))
    with pytest.raises(ConfigurationError) as caught:
        SimulationLog.load(forged)
    assert "two of its members name the array q: 'q.npy' and 'q.npy'" in str(
        caught.value
    )
    # q beside q.npy names the same array for numpy's reader
    beside = tmp_path / "q-beside.npz"
    with (
        zipfile.ZipFile(saved) as source,
        zipfile.ZipFile(beside, "w") as target,
    ):
        for info in source.infolist():
            target.writestr(info.filename, source.read(info))
        target.writestr("q", source.read("q.npy"))
    with pytest.raises(ConfigurationError, match=r"'q\.npy' and 'q'"):
        SimulationLog.load(beside)


# --- specs that cannot be compared ---------------------------------------------


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("max_error", 1e-310, "spec.max_error must be at least 2.225e-308"),
        ("max_error", [0.01, 0.01, 5e-324, 0.01], "spec.max_error must be at least"),
        ("max_error", math.inf, "spec.max_error must be finite, got inf"),
        ("max_saturation", 1e-320, "spec.max_saturation must be at least"),
        ("max_saturation", math.nan, "spec.max_saturation must be finite"),
    ],
)
def test_a_spec_that_cannot_be_compared_is_refused_naming_the_field(
    field, value, message
):
    with pytest.raises(ConfigurationError, match=message):
        TrackingSpec(**{field: value})
    # the smallest normal float is still a threshold a run can be held to
    assert TrackingSpec(**{field: float(np.finfo(float).tiny)}) is not None


def test_the_command_line_refuses_a_subnormal_spec_in_one_line():
    result = subprocess.run(
        [
            *SCRIPT,
            "track",
            "--robot",
            "scara",
            "--spec",
            "max_error=1e-310",
            "--duration",
            "0.1",
            "--controllers",
            "pd",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "--spec" in lines[0] and "max_error" in lines[0]


# --- one definition of each cap ---------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "cap"),
    [
        (["montecarlo", "--runs", str(caps.MAX_DRAWS + 1)], str(caps.MAX_DRAWS)),
        (["robustness", "--budget", str(caps.MAX_BUDGET + 1)], str(caps.MAX_BUDGET)),
        (["track", "--duration", "2e6"], f"{caps.MAX_DURATION:g}"),
    ],
)
def test_the_command_line_states_the_librarys_caps(argv, cap):
    result = subprocess.run(
        [*SCRIPT, *argv], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and cap in lines[0], result.stderr
