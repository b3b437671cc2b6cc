import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import meshcat
import numpy as np
import pinocchio as pin
import pytest
from matplotlib.image import imread

from robust_ctrl.model import RobotModel
from robust_ctrl.paper import PaperScenario
from robust_ctrl.visualization.meshcat import RobotScene, replay_runs, trajectory_of
from robust_ctrl.visualization.meshcat_server import LOOPBACK, MeshcatServer

HERE = Path(__file__).resolve().parent


def alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as stat:  # a zombie is gone for our purpose
        return stat.read().split(")")[1].split()[0] != "Z"


def wait_gone(pid, timeout=10.0):
    deadline = time.monotonic() + timeout
    while alive(pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    return not alive(pid)


@pytest.fixture(scope="module")
def short_logs():
    problem = PaperScenario(duration=2.0, initial_state="at_rest_at_zero").problem()
    return problem.nominal, {
        "smc": problem.run("smc_sgn"),
        "adaptive": problem.run("adaptive_additive"),
    }


def test_server_listens_on_loopback_only():
    with MeshcatServer() as server:
        listening = subprocess.run(
            ["ss", "-ltnpH"], capture_output=True, text=True, check=True
        ).stdout
        ours = [line for line in listening.splitlines() if f"pid={server.pid}," in line]
        assert len(ours) == 2  # ZeroMQ and web
        for line in ours:
            assert line.split()[3].startswith(f"{LOOPBACK}:"), line
        assert server.web_url.startswith(f"http://{LOOPBACK}:{server.web_port}/")


def test_taken_port_moves_to_the_next_free_one(capsys):
    blocker = socket.socket()
    blocker.bind((LOOPBACK, 0))
    blocker.listen()
    taken = blocker.getsockname()[1]
    try:
        with MeshcatServer(web_port=taken) as server:
            assert server.web_port > taken
            assert (
                f"port {taken} is taken, using {server.web_port}"
                in capsys.readouterr().err
            )
    finally:
        blocker.close()


def test_close_ends_the_server_process():
    server = MeshcatServer()
    pid = server.pid
    assert alive(pid)
    server.close()
    server.close()
    assert wait_gone(pid, 5.0)


def test_server_exits_when_its_owner_is_killed():
    owner = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "from robust_ctrl.visualization.meshcat_server import MeshcatServer\n"
            "import time\nserver = MeshcatServer()\nprint(server.pid, flush=True)\n"
            "time.sleep(600)\n",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    pid = int(owner.stdout.readline())
    assert alive(pid)
    owner.kill()
    owner.wait()
    assert wait_gone(pid, 10.0)


def test_scene_refuses_bad_input(short_logs, scara):
    robot, logs = short_logs
    with MeshcatServer() as server:
        scene = RobotScene(meshcat.Visualizer(zmq_url=server.zmq_url))
        bare = RobotModel(pin.buildSampleModelManipulator())
        with pytest.raises(ValueError, match="no visual geometry"):
            scene.add("bare", bare)
        scene.add("arm", robot)
        with pytest.raises(ValueError, match="already in the scene"):
            scene.add("arm", robot)
        with pytest.raises(ValueError, match="rate must be"):
            scene.animate(logs["smc"].t, {"arm": logs["smc"].q}, rate=0.0)
        with pytest.raises(ValueError, match="no robot named 'ghost'"):
            scene.show({"ghost": np.zeros(4)})
    other = RobotModel.from_example_robot_data("ur5")
    with pytest.raises(ValueError, match="nq = 4; 'ur5' has nq = 6"):
        trajectory_of(other, logs["smc"])
    with pytest.raises(ValueError, match="log is empty"):
        trajectory_of(robot, logs["smc"].truncated(0))


def test_animation_follows_the_log_timing(short_logs):
    robot, logs = short_logs
    with MeshcatServer() as server:
        scene = RobotScene(meshcat.Visualizer(zmq_url=server.zmq_url))
        scene.add("arm", robot)
        animation = scene.animate(
            logs["smc"].t, {"arm": logs["smc"].q}, rate=0.5, fps=20
        )
    # 2 s of log at half speed and 20 fps: 4 s of animation, frames 0..80
    clips = {path.lower(): clip for path, clip in animation.clips.items()}
    frames = clips["/meshcat/arm/visuals/link1_0"].tracks["position"].frames
    assert frames == list(range(81))


@pytest.mark.slow
def test_html_replay_draws_the_robots_in_chromium(short_logs, tmp_path):
    chromium = shutil.which("chromium")
    if chromium is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed (.ci/run installs Debian's package)")
        pytest.skip("Debian's chromium is not installed")
    robot, logs = short_logs
    with MeshcatServer() as server:
        scene = replay_runs(meshcat.Visualizer(zmq_url=server.zmq_url), robot, logs)
        html = scene.save_html(tmp_path / "replay.html")
    assert not server.running
    result = subprocess.run(
        [
            "timeout",
            "150",
            sys.executable,
            str(HERE / "browser_check.py"),
            chromium,
            str(html),
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    # 2 arms + 2 ghosts, 5 visuals each
    assert report["meshes"] >= 20
    assert report["duration"] == pytest.approx(2.0, abs=0.1)
    start, end = (imread(path)[..., :3] for path in report["screenshots"])
    assert start.std() > 0.05  # not a blank page
    changed = np.abs(start - end).max(axis=2) > 0.05
    assert changed.sum() > 200  # the arms moved between the two animation times
