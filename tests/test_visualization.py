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
from matplotlib.colors import rgb_to_hsv
from matplotlib.image import imread

from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.visualization.meshcat import (
    ACTUAL_TRAIL_COLOR,
    DESIRED_TRAIL_COLOR,
    GHOST_COLOR,
    LEGEND_ID,
    RUN_COLORS,
    RobotScene,
    magnified,
    replay_page,
    replay_runs,
    save_replay,
    tool_frame,
    trajectory_of,
)
from robust_ctrl.visualization.meshcat_server import MeshcatServer

HERE = Path(__file__).resolve().parent
#: The replay's camera: 30 degrees vertical (meshcat's own is 75).
FOV = np.radians(30.0)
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
    (fov,) = [
        c["value"]
        for c in commands
        if c["type"] == "set_property"
        and c["path"] == "/Cameras/default/rotated/<object>"
        and c["property"] == "fov"
    ]
    assert fov == pytest.approx(np.degrees(FOV))
    shift = placed["/meshcat"][:3, 3]
    assert camera[0] > 0 and camera[2] > 0  # from the front, above
    data = robot.model.createData()
    tool = robot.model.getFrameId("tool0")
    corners = []
    for log, node in zip(logs.values(), ("smc_sgn", "adaptive_pd_smc"), strict=True):
        base = placed[f"/meshcat/{node}"][:3, 3] + shift
        for q in (*log.q[::50], *log.q_ref[::50]):
            pin.framesForwardKinematics(robot.model, data, q)
            corners.append(project(base + data.oMf[tool].translation, camera))
        corners.append(
            project(placed[f"/meshcat/labels/{node}"][:3, 3] + shift, camera)
        )
    corners = np.array(corners)
    assert np.abs(corners).max() < 1.0
    # and the tools' reach spans at least half the view across or up
    assert max(np.ptp(corners[:, 0]), np.ptp(corners[:, 1])) > 1.0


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
            # drawn behind what it coincides with, and hiding nothing
            assert material["polygonOffset"] is True, path
            assert material["polygonOffsetFactor"] > 0, path
            assert material["polygonOffsetUnits"] > 0, path
            assert material["depthWrite"] is False, path
        else:
            assert not material.get("transparent", False), path
            assert "polygonOffset" not in material, path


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


def lagging_logs(robot, start, amplitude, lag=0.3, name="behind"):
    """One short run of ``robot`` lagging behind a sinusoidal reference."""
    t = np.linspace(0.0, 1.0, 31)
    q_ref = start + np.outer(np.sin(2 * t), amplitude)
    q = q_ref - lag * (q_ref - q_ref[0])
    zeros = np.zeros_like(q)
    log = SimulationLog(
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
        gamma=np.ones(robot.nv),
    )
    return {name: log}


def panda():
    return RobotModel.from_example_robot_data(
        "panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"]
    )


PANDA_START = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.7, 0.8])
PANDA_MOTION = np.array([0.5, 0.3, 0.2, 0.4, 0.3, 0.3, 0.2])


def camera_of(commands):
    """The page's camera position, m, z up (the camera node is Y-up)."""
    (position,) = [
        c["value"]
        for c in commands
        if c["type"] == "set_property"
        and c["path"] == "/Cameras/default/rotated/<object>"
        and c["property"] == "position"
    ]
    x, z, minus_y = position
    return np.array([x, -minus_y, z])


def test_two_ur5_arms_fill_half_the_view(ur5_replay):
    # the old 75 degree camera left the UR5 a quarter of the view
    robot, page = ur5_replay
    commands = scene_commands(page)
    placed = transforms(commands)
    camera = camera_of(commands)
    shift = placed["/meshcat"][:3, 3]
    data = robot.model.createData()
    seen = []
    for node, log in zip(("on", "behind"), ur5_logs(robot).values(), strict=True):
        base = placed[f"/meshcat/{node}"][:3, 3] + shift
        for q in (*log.q, *log.q_ref):
            pin.framesForwardKinematics(robot.model, data, q)
            seen += [project(base + f.translation, camera) for f in data.oMf]
    seen = np.array(seen)
    assert np.abs(seen).max() < 1.0
    assert max(np.ptp(seen[:, 0]), np.ptp(seen[:, 1])) >= 1.0


def test_the_trails_follow_the_tip_of_each_arm():
    # the frame farthest along each arm's last joint: what its URDF calls the tool
    assert tool_frame(RobotModel.from_example_robot_data("ur5")) == "tool0"
    assert tool_frame(panda()) == "panda_hand_tcp"


SIDES = 6  # vertices per ring of a trail's tube


def tube_centres(commands, path):
    """The centre line of a trail's tube: each ring's mean, shape (rings, 3)."""
    (tube,) = [c for c in commands if c["type"] == "set_object" and c["path"] == path]
    attributes = tube["object"]["geometries"][0]["data"]["attributes"]
    vertices = np.frombuffer(attributes["position"]["array"].data, np.float32)
    return vertices.reshape(-1, SIDES, 3).mean(axis=1)


def distance_to_polyline(points, line):
    """Distance of each of ``points`` (N, 3) to the polyline ``line`` (M, 3)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.einsum("nmk,mk->nm", points[:, None] - a[None], ab) / np.maximum(
        np.einsum("mk,mk->m", ab, ab), 1e-30
    )
    nearest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - nearest, axis=2).min(axis=1)


def test_the_actual_trail_is_drawn_at_the_magnified_error():
    robot = RobotModel.from_example_robot_data("ur5")
    logs = ur5_logs(robot)
    with MeshcatServer() as server:
        viewer = meshcat.Visualizer(zmq_url=server.zmq_url)
        page = replay_runs(viewer, robot, logs, magnification=20.0).static_html()
    commands = scene_commands(page)
    placed = transforms(commands)
    data = robot.model.createData()
    tool = robot.model.getFrameId("tool0")

    def tip(q):
        pin.framesForwardKinematics(robot.model, data, q)
        return data.oMf[tool].translation.copy()

    shown = 0
    for node, log in logs.items():
        base = placed[f"/meshcat/{node}"][:3, 3]
        desired = np.array([tip(q) for q in log.q_ref])
        actual = np.array([tip(q) for q in log.q])
        # the desired path is dashed: its rings lie on it (within 0.1 mm: the
        # dashes cut chords across samples closer than the tube is thick),
        # not all along it
        dashes = tube_centres(commands, f"/meshcat/trails/{node}_desired")
        assert distance_to_polyline(dashes, base + desired).max() < 1e-4
        covered = distance_to_polyline(base + desired, dashes) < 1e-5
        assert 0.2 < covered.mean() < 0.8
        drawn = tube_centres(commands, f"/meshcat/trails/{node}_actual")
        expected = base + desired + 20 * (actual - desired)
        # on the magnified path, from its start to its end, all along it
        assert distance_to_polyline(drawn, expected).max() < 1e-5
        np.testing.assert_allclose(drawn[[0, -1]], expected[[0, -1]], atol=1e-5)
        assert distance_to_polyline(expected, drawn).max() < 0.01
        shown = max(shown, distance_to_polyline(drawn, base + desired).max())
    assert shown > 0.05  # the lagging run's error is drawn large
    np.testing.assert_allclose(magnified(np.zeros((2, 3)), np.ones((2, 3)), 3.0), 3.0)


def legend_text(page):
    match = re.search(f'<div id="{LEGEND_ID}">(.*?)</div>', page, re.S)
    assert match is not None
    return html.unescape(re.sub(r"<[^>]+>", " ", match[1]))


def test_the_legend_names_the_runs_the_reference_and_the_trails(replay):
    _, page, _ = replay
    text = " ".join(legend_text(page).split())
    for needed in (
        "SMC (sgn)",
        "adaptive PD-SMC",
        "reference q_d",
        "desired path of tool0",
        "actual path of tool0",
        "Animations",
    ):
        assert needed in text, (needed, text)
    assert "error ×" not in text  # no magnification asked: none claimed
    # each run's swatch is its arm's colour
    for color in RUN_COLORS[:2]:
        css = "#" + "".join(f"{round(255 * c):02x}" for c in color[:3])
        assert f"background:{css}" in page


def test_the_page_fetches_nothing_and_names_no_server(short_logs, capsys):
    robot, logs = short_logs
    page = replay_page(robot, {"SMC (sgn)": logs[LABELS["smc"]]})
    printed = capsys.readouterr()
    # meshcat prints its server's link, which a saved notebook would keep
    assert "127.0.0.1" not in printed.out + printed.err
    # (meshcat's script holds a ws:// template for a live server, never
    # called here: the browser test sees the page request nothing)
    for server in ("127.0.0.1", "localhost"):
        assert server not in page, server
    assert not re.search(r"""(src|href)\s*=\s*["']?https?:""", page)
    assert not re.search(r"""(fetch|import)\s*\(\s*["']https?:""", page)
    assert not re.search(r"""url\(\s*["']?https?:""", page)
    # meshcat's viewer is inlined, not linked
    assert page.count("<script") >= 2 and "MeshCat" in page and len(page) > 800_000


def test_replay_options_are_checked(short_logs, tmp_path):
    robot, logs = short_logs
    with MeshcatServer() as server:
        viewer = meshcat.Visualizer(zmq_url=server.zmq_url)
        with pytest.raises(
            ConfigurationError, match="magnification must be a number >= 1"
        ):
            replay_runs(viewer, robot, logs, magnification=0.5)
        with pytest.raises(ConfigurationError, match="colors must be RGBA"):
            replay_runs(viewer, robot, logs, colors=[(1.0, 0.0, 0.0)])
        with pytest.raises(ConfigurationError, match="frame 'nope' does not exist"):
            replay_runs(viewer, robot, logs, tool="nope")
    (tmp_path / "file").write_text("")
    with pytest.raises(ConfigurationError, match="--replay"):
        save_replay(tmp_path / "file" / "r.html", robot, logs, option="--replay")


def test_arms_in_a_row_never_overlap():
    robot = panda()
    logs = {
        **lagging_logs(robot, PANDA_START, PANDA_MOTION, 0.0, "on"),
        **lagging_logs(robot, PANDA_START, PANDA_MOTION, 0.3, "behind"),
    }
    with MeshcatServer() as server:
        viewer = meshcat.Visualizer(zmq_url=server.zmq_url)
        page = replay_runs(viewer, robot, logs).static_html()
    placed = transforms(scene_commands(page))
    data = robot.model.createData()
    reach = {}
    for node, log in logs.items():
        ys = []
        for q in (*log.q, *log.q_ref):
            pin.framesForwardKinematics(robot.model, data, q)
            ys += [f.translation[1] for f in data.oMf]
        base = placed[f"/meshcat/{node}"][1, 3]
        reach[node] = (base + min(ys), base + max(ys))
    assert reach["on"][1] < reach["behind"][0]


def run_cli(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "robust_ctrl.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


REPLAY_COMMANDS = {
    "track": (
        ["track", "--robot", "ur5", "--duration", "0.3"],
        ["--controllers", "smc_sat", "computed_torque"],
        ["SMC (sat)", "computed torque"],
    ),
    "robustness": (
        ["robustness", "--duration", "0.3", "--budget", "2", "--steps", "0"],
        ["--controllers", "smc_sat", "--no-progress"],
        ["SMC (sat), nominal arm", "SMC (sat), worst member"],
    ),
    "benchmark": (
        ["benchmark", "--duration", "0.3", "--no-progress"],
        [],
        ["SMC (sgn)", "adaptive PD-SMC"],
    ),
}


@pytest.mark.parametrize("command", REPLAY_COMMANDS)
def test_replay_option_refuses_a_bad_file_before_any_run(command, tmp_path):
    head, tail, _ = REPLAY_COMMANDS[command]
    (tmp_path / "file").write_text("")
    for bad, message in (
        (tmp_path / "file" / "replay.html", "--replay: "),
        (tmp_path / "replay.txt", "--replay: .* must end in .html"),
    ):
        result = run_cli(*head, *tail, "--replay", str(bad), cwd=tmp_path)
        assert result.returncode == 2, result.stderr
        (line,) = result.stderr.strip().splitlines()
        assert re.search(message, line), line
    result = run_cli(*head, "--replay-magnify", "0.5", cwd=tmp_path)
    assert result.returncode == 2
    assert "--replay-magnify" in result.stderr.strip().splitlines()[-1]


@pytest.mark.slow
@pytest.mark.parametrize("command", REPLAY_COMMANDS)
def test_replay_option_writes_a_standalone_page(command, tmp_path):
    head, tail, labels = REPLAY_COMMANDS[command]
    out = tmp_path / "replay.html"
    result = run_cli(
        *head, *tail, "--replay", str(out), "--replay-magnify", "5", cwd=tmp_path
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert f"wrote {out}" in result.stdout
    page = out.read_text()
    text = " ".join(legend_text(page).split())
    for label in labels:
        assert label in text, (label, text)
    assert "error ×5" in text
    assert "127.0.0.1" not in page
    assert sorted(p.name for p in tmp_path.iterdir()) == ["replay.html"]


def chromium_or_skip():
    chromium = shutil.which("chromium")
    if chromium is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed (.ci/run installs Debian's package)")
        pytest.skip("Debian's chromium is not installed: apt-get install chromium")
    return chromium


def browse(chromium, out, pages):
    result = subprocess.run(
        [
            "timeout",
            "240",
            sys.executable,
            str(HERE / "browser_check.py"),
            chromium,
            str(out),
            json.dumps(pages),
        ],
        capture_output=True,
        text=True,
        timeout=270,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


def shot(path, view):
    """A screenshot as floats in [0, 1], cropped to the 3D view."""
    left, top, width, height = (round(v) for v in view)
    return imread(path)[top : top + height, left : left + width, :3]


def differ(a, b):
    return np.abs(a - b).max(axis=2) > 0.1


def hue(pixels):
    """Hue in degrees of RGB pixels (N, 3) in [0, 1]."""
    hsv = rgb_to_hsv(pixels)
    return 360 * hsv[:, 0], hsv[:, 1]


def hue_share(pixels, target, saturation=0.25, within=25.0):
    """Share of ``pixels`` whose hue is within ``within`` degrees of ``target``."""
    h, s = hue(pixels)
    near = np.minimum(np.abs(h - target), 360 - np.abs(h - target)) < within
    return float(np.mean(near & (s > saturation)))


def green_share(pixels):
    """g / (r + g + b) of RGB pixels (N, 3)."""
    return pixels[:, 1] / np.maximum(pixels.sum(axis=1), 1e-6)


def rgb_hue(color):
    return float(hue(np.array([color[:3]], dtype=float))[0][0])


def hex_rgb(value):
    return np.array([(value >> 16) & 255, (value >> 8) & 255, value & 255]) / 255


@pytest.mark.slow
def test_html_replays_read_in_chromium(short_logs, tmp_path):
    chromium = chromium_or_skip()
    robot, logs = short_logs
    arm7 = panda()
    cases = {
        # the paper's SCARA, primitives; a 7-DOF of meshes, one run on its
        # reference (arm and ghost coincide) beside one lagging behind it
        "scara": (robot, logs),
        "panda": (
            arm7,
            {
                **lagging_logs(arm7, PANDA_START, PANDA_MOTION, 0.0, "on"),
                **lagging_logs(arm7, PANDA_START, PANDA_MOTION, 0.3, "behind"),
            },
        ),
    }
    pages, nodes = [], {}
    for name, (arm, shown) in cases.items():
        path = save_replay(tmp_path / f"{name}.html", arm, shown)
        nodes[name] = [re.sub(r"[^a-z0-9]+", "_", n.lower()).strip("_") for n in shown]
        hide = {}
        for i, node in enumerate(nodes[name]):
            hide[f"arm{i}"] = [f"meshcat/{node}"]
            hide[f"ghost{i}"] = [f"meshcat/{node}_reference"]
        hide["desired"] = [f"meshcat/trails/{n}_desired" for n in nodes[name]]
        hide["actual"] = [f"meshcat/trails/{n}_actual" for n in nodes[name]]
        pages.append({"html": str(path), "nodes": [], "hide": hide})
    reports = dict(zip(cases, browse(chromium, tmp_path, pages), strict=True))
    for name, report in reports.items():
        labels = list(cases[name][1])
        assert report["requests"] == [], (name, report["requests"])  # offline
        for label in labels:
            assert label in report["legend"], (name, label)
        for needed in ("reference q_d", "desired path of", "actual path of"):
            assert needed in report["legend"], (name, needed)
        view = report["view"]
        end = shot(report["end"], view)
        without = {key: shot(path, view) for key, path in report["hidden"].items()}
        drawn = {key: differ(end, image) for key, image in without.items()}
        # frame 0 shows before Play, and the arms move
        loaded, start = shot(report["loaded"], view), shot(report["start"], view)
        assert differ(loaded, start).sum() < 100, name
        assert differ(start, end).sum() > 200, name
        # framing: the arms' pixel box is at least half the view across or up,
        # and wholly inside it
        robots = np.any(
            [
                drawn[f"{kind}{i}"]
                for i in range(len(labels))
                for kind in ("arm", "ghost")
            ],
            axis=0,
        )
        rows, cols = np.nonzero(robots)
        height, width = robots.shape
        assert max(np.ptp(cols) / width, np.ptp(rows) / height) >= 0.5, name
        assert rows.min() > 2 and rows.max() < height - 3, name
        assert cols.min() > 2 and cols.max() < width - 3, name
        # each labelled shape is visible, in its own colour
        for i, label in enumerate(labels):
            arm = drawn[f"arm{i}"]
            assert arm.sum() > 1500, (name, label)
            assert hue_share(end[arm], rgb_hue(RUN_COLORS[i])) > 0.6, (name, label)
        ghosts = np.any([drawn[f"ghost{i}"] for i in range(len(labels))], axis=0)
        assert ghosts.sum() > 150, name
        # translucent green over whatever is behind: the green share of the
        # colour grows where the ghost is (over orange, blue or the page)
        greener = np.concatenate(
            [
                green_share(end[ghost]) - green_share(without[key][ghost])
                for key, ghost in drawn.items()
                if key.startswith("ghost")
            ]
        )
        assert np.mean(greener > 0) > 0.7 and np.mean(greener) > 0.03, name
        dark = end[drawn["desired"]].max(axis=1) < 0.25
        assert drawn["desired"].sum() > 40 and np.mean(dark) > 0.3, name
        magenta = np.abs(end[drawn["actual"]] - hex_rgb(ACTUAL_TRAIL_COLOR)).max(axis=1)
        assert drawn["actual"].sum() > 40 and np.mean(magenta < 0.25) > 0.5, name
    # arm and ghost in the same pose: the ghost changes no pixel of its arm
    # (no patches of both colours where they would z-fight)
    on = reports["panda"]
    view = on["view"]
    end = shot(on["end"], view)
    arm = differ(end, shot(on["hidden"]["arm0"], view))
    assert arm.sum() > 3000
    assert differ(end, shot(on["hidden"]["ghost0"], view)).sum() < 0.002 * arm.sum()
    assert DESIRED_TRAIL_COLOR == 0x000000  # the dark pixels above
