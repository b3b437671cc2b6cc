import base64
import html
import io
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import meshcat
import numpy as np
import PIL.Image
import pinocchio as pin
import pytest
import umsgpack
from matplotlib.image import imread
from meshcat.animation import Animation

from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.visualization.meshcat import (
    GHOST_COLOR,
    RobotScene,
    replay_runs,
    trajectory_of,
)
from robust_ctrl.visualization.meshcat_server import MeshcatServer

HERE = Path(__file__).resolve().parent
#: meshcat 0.3.2's default camera (viewer/dist index.js: PerspectiveCamera(75, ...)).
FOV = np.radians(75.0)
#: Width / height of the browser check's viewport.
ASPECT = 800 / 600
LABELS = {"smc": "SMC (sgn)", "adaptive": "adaptive PD-SMC"}


@pytest.fixture(scope="module")
def short_logs():
    # on the reference: frame 0 is q_d(0), which is not the zero configuration
    problem = PaperScenario(duration=2.0).problem()
    return problem.nominal, {
        LABELS["smc"]: problem.run("smc_sgn"),
        LABELS["adaptive"]: problem.run("adaptive_additive"),
    }


@pytest.fixture(scope="module")
def replay(short_logs):
    robot, logs = short_logs
    with MeshcatServer() as server:
        scene = replay_runs(meshcat.Visualizer(zmq_url=server.zmq_url), robot, logs)
        page = scene.static_html()
        embedded = scene.embed(height=300)
    return scene, page, embedded


def scene_commands(page):
    """The drawing commands a standalone meshcat page replays, decoded."""
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([^"]+)"\)', page)
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]


def transforms(commands):
    return {
        c["path"]: np.array(c["matrix"]).reshape(4, 4).T
        for c in commands
        if c["type"] == "set_transform"
    }


def project(point, camera):
    """Normalised device coordinates of ``point`` seen from ``camera`` looking
    at the origin, z up, with meshcat's default field of view."""
    forward = -camera / np.linalg.norm(camera)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    relative = point - camera
    depth = relative @ forward
    assert depth > 0.01
    half = np.tan(FOV / 2)
    return np.array(
        [relative @ right / (depth * half * ASPECT), relative @ up / (depth * half)]
    )


def test_scene_refuses_bad_input(short_logs, scara, tmp_path):
    robot, logs = short_logs
    log = logs[LABELS["smc"]]
    with MeshcatServer() as server:
        scene = RobotScene(meshcat.Visualizer(zmq_url=server.zmq_url))
        bare = RobotModel(pin.buildSampleModelManipulator())
        with pytest.raises(ValueError, match="no visual geometry"):
            scene.add("bare", bare)
        with pytest.raises(ConfigurationError, match="name must be a non-empty"):
            scene.add("a/b", robot)
        scene.add("arm", robot)
        with pytest.raises(ValueError, match="already in the scene"):
            scene.add("arm", robot)
        with pytest.raises(ValueError, match="rate must be"):
            scene.animate(log.t, {"arm": log.q}, rate=0.0)
        with pytest.raises(ValueError, match="no robot named 'ghost'"):
            scene.show({"ghost": np.zeros(4)})
        with pytest.raises(ConfigurationError, match=r"must have shape \(T, 4\)"):
            scene.frame({"arm": log.q[:, :3]})
        with pytest.raises(ConfigurationError, match="labels\\['ghost'\\] names no"):
            scene.frame({"arm": log.q}, labels={"ghost": "Ghost"})
        with pytest.raises(ConfigurationError, match="height must be an int > 0"):
            scene.embed(height=0)
        with pytest.raises(ConfigurationError, match="does not exist"):
            scene.save_html(tmp_path / "missing" / "replay.html")
    other = RobotModel.from_example_robot_data("ur5")
    with pytest.raises(ValueError, match="nq = 4; 'ur5' has nq = 6"):
        trajectory_of(other, log)
    with pytest.raises(ValueError, match="log is empty"):
        trajectory_of(robot, log.truncated(0))


def test_animation_follows_the_log_timing(short_logs):
    robot, logs = short_logs
    log = logs[LABELS["smc"]]
    with MeshcatServer() as server:
        scene = RobotScene(meshcat.Visualizer(zmq_url=server.zmq_url))
        scene.add("arm", robot)
        animation = scene.animate(log.t, {"arm": log.q}, rate=0.5, fps=20)
    # 2 s of log at half speed and 20 fps: 4 s of animation, frames 0..80
    clips = {path.lower(): clip for path, clip in animation.clips.items()}
    frames = clips["/meshcat/arm/visuals/link1_0"].tracks["position"].frames
    assert frames == list(range(81))


def test_saved_page_shows_frame_0_before_play(short_logs, replay):
    robot, logs = short_logs
    _, page, _ = replay
    placed = transforms(scene_commands(page))
    data, geometry_data = robot.model.createData(), pin.GeometryData(robot.visual_model)
    checked = 0
    for node, log in zip(("smc_sgn", "adaptive_pd_smc"), logs.values(), strict=True):
        for suffix, q in (("", log.q[0]), ("_reference", log.q_ref[0])):
            assert np.linalg.norm(q) > 0.1  # frame 0 is not the zero pose
            pin.forwardKinematics(robot.model, data, q)
            pin.updateGeometryPlacements(
                robot.model, data, robot.visual_model, geometry_data
            )
            for geometry, placement in zip(
                robot.visual_model.geometryObjects, geometry_data.oMg, strict=True
            ):
                path = f"/meshcat/{node}{suffix}/visuals/{geometry.name}"
                np.testing.assert_allclose(
                    placed[path], placement.homogeneous, atol=1e-6, err_msg=path
                )
                checked += 1
    assert checked == 2 * 2 * robot.visual_model.ngeoms


def test_camera_frames_every_end_effector_and_label_over_the_replay(short_logs, replay):
    robot, logs = short_logs
    _, page, _ = replay
    commands = scene_commands(page)
    placed = transforms(commands)
    (position,) = [
        c["value"]
        for c in commands
        if c["type"] == "set_property"
        and c["path"] == "/Cameras/default/rotated/<object>"
        and c["property"] == "position"
    ]
    x, z, minus_y = position  # the camera node is Y-up
    camera = np.array([x, -minus_y, z])
    shift = placed["/meshcat"][:3, 3]
    assert camera[0] > 0 and camera[2] > 0  # from the front, above
    data = robot.model.createData()
    tool = robot.model.getFrameId("tool0")
    corners = []
    for i, log in enumerate(logs.values()):
        base = np.array([0.0, 1.2 * i, 0.0]) + shift
        for q in (*log.q[::50], *log.q_ref[::50]):
            pin.framesForwardKinematics(robot.model, data, q)
            corners.append(project(base + data.oMf[tool].translation, camera))
        node = ("smc_sgn", "adaptive_pd_smc")[i]
        corners.append(
            project(placed[f"/meshcat/labels/{node}"][:3, 3] + shift, camera)
        )
    corners = np.array(corners)
    assert np.abs(corners).max() < 1.0
    assert np.abs(corners).max() > 0.3  # and the robots are not specks


def label_boards(page):
    """Label node -> (its text, its image as an array, its board's size)."""
    boards = {}
    for c in scene_commands(page):
        if c["type"] == "set_object" and c["path"].startswith("/meshcat/labels/"):
            (image,) = c["object"]["images"]
            png = base64.b64decode(image["url"].split(",", 1)[1])
            (geometry,) = c["object"]["geometries"]
            size = (geometry["width"], geometry["height"])
            pixels = np.asarray(PIL.Image.open(io.BytesIO(png)).convert("RGBA"))
            boards[c["path"]] = (c["object"]["object"]["name"], pixels, size)
    return boards


def test_arms_are_labelled_with_the_callers_names(replay):
    _, page, _ = replay
    texts = {path: board[0] for path, board in label_boards(page).items()}
    assert texts == {
        "/meshcat/labels/smc_sgn": "SMC (sgn)",
        "/meshcat/labels/adaptive_pd_smc": "adaptive PD-SMC",
    }


def test_labels_have_one_size_and_float_above_their_arms(short_logs, replay):
    robot, logs = short_logs
    _, page, _ = replay
    boards = label_boards(page)
    placed = transforms(scene_commands(page))
    heights, sizes = [], set()
    for text, pixels, size in boards.values():
        ink = (pixels[..., 3] > 200) & (pixels[..., :3].max(axis=2) < 80)
        columns = np.flatnonzero(ink.any(axis=0))
        glyphs = np.split(columns, np.flatnonzero(np.diff(columns) > 1) + 1)
        # a capital of "SMC", which both labels hold: its height on the
        # board, in m, is the font's size there
        glyph = glyphs[0] if text.startswith("SMC") else glyphs[-1]
        rows = np.flatnonzero(ink[:, glyph].any(axis=1))
        heights.append(np.ptp(rows) / pixels.shape[0] * size[1])
        sizes.add(size)
    assert len(sizes) == 1 and heights[0] == pytest.approx(heights[1], rel=0.05)
    data = robot.model.createData()
    for node, log in zip(("smc_sgn", "adaptive_pd_smc"), logs.values(), strict=True):
        highest = -np.inf
        for q in (*log.q[::20], *log.q_ref[::20]):
            pin.framesForwardKinematics(robot.model, data, q)
            highest = max(highest, max(f.translation[2] for f in data.oMf))
        board = placed[f"/meshcat/labels/{node}"]
        height = next(iter(sizes))[1]
        # the board's lowest edge, tilted back with the camera, above the arm
        lowest = board[2, 3] - abs(board[2, 1]) * height / 2
        assert lowest > highest, (node, lowest, highest)


def test_the_arms_stand_on_a_floor_seen_from_above(short_logs, replay):
    robot, logs = short_logs
    scene, page, _ = replay
    commands = scene_commands(page)
    hidden = {
        c["path"]
        for c in commands
        if c["type"] == "set_property"
        and c["property"] == "visible"
        and c["value"] is False
    }
    assert {"/Grid", "/Axes"} <= hidden  # meshcat's grid drew through the arms
    (floor,) = [
        c
        for c in commands
        if c["type"] == "set_object" and c["path"] == "/meshcat/floor"
    ]
    thickness = floor["object"]["geometries"][0]["depth"]
    placed = transforms(commands)
    shift = placed["/meshcat"][:3, 3]
    top = placed["/meshcat/floor"][2, 3] + thickness / 2 + shift[2]
    assert top == pytest.approx(scene.floor_height)
    data = robot.model.createData()
    lowest = np.inf
    for log in logs.values():
        for q in (*log.q[::20], *log.q_ref[::20]):
            pin.framesForwardKinematics(robot.model, data, q)
            lowest = min(lowest, min(f.translation[2] for f in data.oMf))
    assert top <= lowest + shift[2] + 1e-9  # nothing sinks into the floor
    assert scene.camera_position[2] > top + 0.5  # the camera looks down on it


def ur5_logs(robot):
    """Two short runs of the UR5: one on its reference, one lagging behind it."""
    t = np.linspace(0.0, 1.0, 31)
    start = np.array([0.0, -1.2, 1.0, -0.5, 0.3, 0.0])
    q_ref = start + np.outer(np.sin(2 * t), [0.6, -0.5, 0.8, 0.3, 0.4, 0.2])
    logs = {}
    for name, lag in (("on", 0.0), ("behind", 0.3)):
        q = q_ref - lag * (q_ref - q_ref[0])
        zeros = np.zeros_like(q)
        logs[name] = SimulationLog(
            t=t,
            q=q,
            dq=zeros,
            q_ref=q_ref,
            dq_ref=zeros,
            ddq_ref=zeros,
            e=q_ref - q,
            de=zeros,
            tau=zeros,
            S=zeros,
            controller_state=zeros,
            gamma=np.ones(6),
        )
    return logs


@pytest.fixture(scope="module")
def ur5_replay():
    robot = RobotModel.from_example_robot_data("ur5")
    with MeshcatServer() as server:
        scene = replay_runs(
            meshcat.Visualizer(zmq_url=server.zmq_url), robot, ur5_logs(robot), 1.5
        )
        page = scene.static_html()
    return robot, page


def test_the_ghost_of_a_mesh_robot_is_translucent(ur5_replay):
    robot, page = ur5_replay
    visuals = {
        c["path"]: c["object"]
        for c in scene_commands(page)
        if c["type"] == "set_object" and "/visuals/" in c["path"]
    }
    assert all(g.meshPath.endswith(".dae") for g in robot.visual_model.geometryObjects)
    assert len(visuals) == 4 * robot.visual_model.ngeoms
    for path, drawn in visuals.items():
        # a Collada "_meshfile_object" would draw with the file's materials
        assert drawn["object"]["type"] == "Mesh", path
        (material,) = drawn["materials"]
        if "_reference/" in path:
            assert material["transparent"], path
            assert material["opacity"] == pytest.approx(GHOST_COLOR[3]), path
            assert material["opacity"] < 1.0, path
        else:
            assert not material.get("transparent", False), path


def test_a_scaled_mesh_is_scaled_once(tmp_path):
    mesh = RobotModel.from_example_robot_data("ur5").visual_model.geometryObjects[0]
    visual = (
        '<visual><geometry><mesh filename="{}" scale="{s} {s} {s}"/></geometry>'
        "</visual>"
    )
    inertial = (
        '<inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" '
        'ixy="0" ixz="0" iyz="0"/></inertial>'
    )
    urdf = tmp_path / "scaled.urdf"
    urdf.write_text(
        '<robot name="scaled">'
        f'<link name="base">{visual.format(mesh.meshPath, s=1)}</link>'
        f'<link name="twice">{inertial}{visual.format(mesh.meshPath, s=2)}</link>'
        '<joint name="turn" type="revolute"><parent link="base"/><child link="twice"/>'
        '<axis xyz="0 0 1"/><limit effort="1" velocity="1" lower="-1" upper="1"/>'
        "</joint></robot>"
    )
    robot = RobotModel.from_urdf(urdf)
    with MeshcatServer() as server:
        scene = RobotScene(meshcat.Visualizer(zmq_url=server.zmq_url))
        scene.add("arm", robot)
        (box,) = scene.bounds({"arm": np.zeros((1, 1))}).values()
        page = scene.static_html()
    one, two = (mesh.geometry.vertices() for mesh in robot.visual_model.geometryObjects)
    np.testing.assert_allclose(np.ptp(two, axis=0), 2 * np.ptp(one, axis=0), rtol=1e-6)
    # the box holds the twice-as-large copy, not a four-times one
    np.testing.assert_allclose(box[1] - box[0], np.ptp(two, axis=0), rtol=1e-6)
    # both are sent in the file's units; the viewer scales the second by 2
    sent = [
        np.frombuffer(
            c["object"]["geometries"][0]["data"]["attributes"]["position"][
                "array"
            ].data,
            np.float32,
        ).reshape(-1, 3)
        for c in scene_commands(page)
        if c["type"] == "set_object" and "/visuals/" in c["path"]
    ]
    assert len(sent) == 2
    for vertices in sent:
        np.testing.assert_allclose(
            np.ptp(vertices, axis=0), np.ptp(one, axis=0), rtol=1e-6
        )


def test_a_mesh_replay_is_light_enough_to_open_quickly(ur5_replay):
    robot, page = ur5_replay
    meshes = sum(
        os.path.getsize(g.meshPath) for g in robot.visual_model.geometryObjects
    )
    # two arms and their ghosts: the Collada files alone, four times over,
    # were 26.6 MB (38 MB as the page sent them)
    assert len(page) < 12e6
    assert len(page) < 0.45 * 4 * meshes


def test_embedded_replay_is_the_standalone_page_escaped_in_an_iframe(replay):
    _, page, embedded = replay
    match = re.fullmatch(
        r'<div><iframe srcdoc="([^"]*)" style="width: 100%; height: 300px; '
        r'border: none"></iframe></div>',
        embedded.data,
    )
    assert match is not None
    assert html.unescape(match[1]) == page


def record_without_frame_0(scene, t, trajectories, fps=30.0):
    """The replay as recorded before frame 0 was shown (the old behaviour)."""
    animation = Animation(default_framerate=fps)
    rows = np.searchsorted(t, np.arange(0.0, t[-1] + 1e-9, 1 / fps) - 1e-12)
    rows = np.minimum(rows, t.shape[0] - 1)
    for frame, row in enumerate(rows):
        with animation.at_frame(scene.viewer, frame) as frame_viewer:
            for name, q in trajectories.items():
                viz = scene.robots[name]
                viz.viewer = frame_viewer
                viz.display(q[row])
                viz.viewer = scene.viewer
    scene.viewer.set_animation(animation, play=False)


@pytest.mark.slow
def test_html_replay_draws_the_robots_in_chromium(short_logs, tmp_path):
    chromium = shutil.which("chromium")
    if chromium is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed (.ci/run installs Debian's package)")
        pytest.skip("Debian's chromium is not installed")
    robot, logs = short_logs
    with MeshcatServer() as server:
        viewer = meshcat.Visualizer(zmq_url=server.zmq_url)
        scene = replay_runs(viewer, robot, logs)
        replay_html = scene.save_html(tmp_path / "replay.html")
        distance = float(np.linalg.norm(scene.camera_position))
        viewer.delete()
        # the same camera, floor and labels, the robots hidden
        empty = RobotScene(viewer)
        framed = {}
        for i, (name, log) in enumerate(
            zip(("smc_sgn", "adaptive_pd_smc"), logs.values())
        ):
            offset = [0.0, 1.2 * i, 0.0]
            empty.add(name, robot, offset=offset)
            empty.add(f"{name}_reference", robot, GHOST_COLOR, offset=offset)
            framed[name], framed[f"{name}_reference"] = log.q, log.q_ref
        empty.frame(
            framed, {"smc_sgn": LABELS["smc"], "adaptive_pd_smc": LABELS["adaptive"]}
        )
        np.testing.assert_allclose(empty.camera_position, scene.camera_position)
        for name in framed:
            viewer[name].set_property("visible", False)
        empty_html = empty.save_html(tmp_path / "empty.html")
        collapsed = RobotScene(viewer)
        trajectories = {}
        for i, log in enumerate(logs.values()):
            collapsed.add(f"arm{i}", robot, offset=[0.0, 1.2 * i, 0.0])
            collapsed.add(f"ghost{i}", robot, GHOST_COLOR, offset=[0.0, 1.2 * i, 0.0])
            trajectories[f"arm{i}"], trajectories[f"ghost{i}"] = log.q, log.q_ref
        collapsed.look_at(-scene.shift, distance)
        record_without_frame_0(collapsed, log.t, trajectories)
        collapsed_html = collapsed.save_html(tmp_path / "collapsed.html")
    assert not server.running
    tips = [f"meshcat/{n}/visuals/link4_0" for n in ("smc_sgn", "adaptive_pd_smc")]
    labels = [f"meshcat/labels/{n}" for n in ("smc_sgn", "adaptive_pd_smc")]
    spec = [
        {"html": str(replay_html), "nodes": tips + labels},
        {"html": str(empty_html), "nodes": []},
        {"html": str(collapsed_html), "nodes": []},
    ]
    result = subprocess.run(
        [
            "timeout",
            "150",
            sys.executable,
            str(HERE / "browser_check.py"),
            chromium,
            str(tmp_path),
            json.dumps(spec),
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    shown, bare, old = json.loads(result.stdout.strip().splitlines()[-1])
    # 2 arms + 2 ghosts, 5 visuals each, and 2 labels
    assert shown["meshes"] >= 22
    assert shown["duration"] == pytest.approx(2.0, abs=0.1)
    # the page's own camera sees every end effector and label
    assert np.abs(np.array(shown["projections"])[:, :2]).max() < 1.0
    loaded, empty_shot, collapsed_shot, start, end = (
        imread(path)[..., :3]
        for path in (
            shown["loaded"],
            bare["loaded"],
            old["loaded"],
            shown["start"],
            shown["end"],
        )
    )

    def differ(a, b):
        return np.abs(a - b).max(axis=2) > 0.1

    robots = differ(loaded, empty_shot)
    assert robots.sum() > 5000  # the arms are drawn before Play
    rows, cols = np.nonzero(robots)
    margin = 2  # and wholly inside the frame
    assert rows.min() > margin and rows.max() < robots.shape[0] - 1 - margin
    assert cols.min() > margin and cols.max() < robots.shape[1] - 1 - margin
    assert differ(loaded, collapsed_shot).sum() > 2000  # not collapsed at the base
    assert differ(loaded, start).sum() < 100  # what shows before Play is frame 0
    assert differ(start, end).sum() > 200  # the arms moved between the two times
