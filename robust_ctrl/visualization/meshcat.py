"""Meshcat playback of simulation logs on any Pinocchio model with geometry.

Several runs share one scene side by side (e.g. SMC and the adaptive law as
two arms, or a translucent ghost following the reference); a scene records a
``meshcat.animation.Animation`` at the log's real timing, shows its first
frame before Play, frames every robot in the camera, labels each arm with the
name the caller gives it, and exports a standalone HTML replay that plays with
no server (:meth:`RobotScene.save_html`, :meth:`RobotScene.embed`).

The viewer's camera always looks at the scene's origin (meshcat 0.3.2's orbit
controls target it whatever the camera node's transform), so
:meth:`RobotScene.frame` moves the scene to put the robots' bounding box
there, and lays a floor under the lowest point they reach (meshcat's own grid,
20 m wide at the base height, is hidden: seen from above the robots it was
drawn through whatever dipped below it).

Meshes are sent as binary triangles (the geometry Pinocchio loaded), not as
the mesh files: a Collada file's own materials override any colour (a ghost
stayed opaque, identical to its arm), and its text is several times the size
of the triangles (a two-arm UR5 replay with ghosts was 38 MB as Collada).
Each robot then has one colour per visual, its URDF's (Collada textures are
not drawn). Each mesh is converted once per scene.
"""

from __future__ import annotations

import html
import io
import re
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation
from PIL import Image, ImageDraw, ImageFont
from pinocchio.visualize import MeshcatVisualizer
from pinocchio.visualize.meshcat_visualizer import loadMesh

from robust_ctrl._validation import FloatArray, as_positive, as_vector
from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.outputs import atomic_write, check_output_file, require

#: Frame rate of recorded animations, in frames per second.
DEFAULT_FPS = 30.0
#: RGBA of a reference ghost.
GHOST_COLOR = (0.2, 0.8, 0.3, 0.35)
#: Vertical field of view of meshcat's default camera, in degrees.
CAMERA_FOV = 75.0
#: Narrowest width / height the framing keeps everything in view for.
DEFAULT_ASPECT = 4.0 / 3.0
#: Direction from the scene towards the camera: front (+x), a little to the
#: left of the row of robots (-y), above (+z); normalised where used.
VIEW_DIRECTION = (1.0, -0.35, 0.75)
#: Distance factor over the tightest framing (room around the robots).
FRAMING_MARGIN = 1.1
#: Configurations sampled per trajectory for the bounding box.
BOUNDS_SAMPLES = 200
#: Label image, in px (powers of two, as WebGL textures like them): one
#: line of text, the same font size on every label of a scene.
LABEL_IMAGE = (1024, 128)
#: Largest label font, in px of the label image (smaller when the longest
#: label would not fit its width).
LABEL_FONT_PX = 80
#: A label board is this share of the distance to the nearest other labelled
#: robot wide (between 0.4 and 1.2 m), so neighbouring labels never touch;
#: every board of a scene has the width of the narrowest.
LABEL_ROOM = 0.8
#: Gap between the top of a robot's reach and the bottom of its label, m.
LABEL_CLEARANCE = 0.05
#: RGB of the floor, and its margin around the robots' footprint, in m.
FLOOR_COLOR = 0xD8D8D8
FLOOR_MARGIN = 0.4
#: Thickness of the floor board, m (its top is the floor).
FLOOR_THICKNESS = 0.01


def trajectory_of(robot: RobotModel, log: SimulationLog, reference: bool = False):
    """(t, q) of a log, checked against the robot.

    Args:
        robot: The robot to show.
        log: A run of that robot.
        reference: Take q_ref instead of q.

    Returns:
        Times (T,) and configurations (T, nq).

    Raises:
        ValueError: If the log is empty or from a model with another nq.
    """
    q = log.q_ref if reference else log.q
    if log.t.shape[0] == 0:
        raise ValueError("log is empty")
    if q.shape[1] != robot.nq:
        raise ValueError(
            f"log is from a model with nq = {q.shape[1]}; "
            f"{robot.name!r} has nq = {robot.nq}"
        )
    return log.t, q


class _NamedMesh(mg.Mesh):
    """A mesh whose three.js object carries a name (a label keeps its text)."""

    def __init__(self, geometry: Any, material: Any, name: str) -> None:
        super().__init__(geometry, material)
        self.name = name

    def lower(self) -> dict[str, Any]:
        data: dict[str, Any] = super().lower()
        data["object"]["name"] = self.name
        return data


#: What Pillow's default font is: scalable with FreeType, a bitmap without.
_Font = ImageFont.FreeTypeFont | ImageFont.ImageFont


def _label_font(texts: Sequence[str]) -> _Font:
    """One font for every label: the largest at which the longest fits."""
    width = LABEL_IMAGE[0] * 0.92
    size = LABEL_FONT_PX
    while size > 8:
        font = ImageFont.load_default(size=size)
        if all(font.getlength(text) <= width for text in texts):
            return font
        size -= 4
    return ImageFont.load_default(size=size)


def _label_image(text: str, font: _Font) -> bytes:
    """``text`` in black on a white band just wider than it, centred, PNG.

    The rest of the :data:`LABEL_IMAGE` is transparent, so that a short
    label covers no more of the scene than its text.
    """
    image = Image.new("RGBA", LABEL_IMAGE, (255, 255, 255, 0))
    draw = ImageDraw.Draw(image)
    middle = (LABEL_IMAGE[0] / 2, LABEL_IMAGE[1] / 2)
    left, top, right, bottom = draw.textbbox(middle, text, font=font, anchor="mm")
    pad = (bottom - top) // 4
    draw.rounded_rectangle(
        (left - pad, top - pad, right + pad, bottom + pad),
        radius=pad,
        fill=(255, 255, 255, 200),
    )
    draw.text(middle, text, fill=(0, 0, 0, 255), font=font, anchor="mm")
    buffer = io.BytesIO()
    image.save(buffer, format="PNG")
    return buffer.getvalue()


class _SceneVisualizer(MeshcatVisualizer):
    """Pinocchio's visualizer, drawing meshes from their loaded triangles.

    Args:
        meshes: The scene's cache, mesh file -> triangles, filled on first use.
        *args: As :class:`MeshcatVisualizer`.
    """

    def __init__(self, meshes: dict[tuple[str, bytes], Any], *args: Any) -> None:
        super().__init__(*args)
        self._meshes = meshes

    def loadMeshFromFile(  # noqa: N802 - Pinocchio's method
        self, geometry_object: pin.GeometryObject
    ) -> Any:
        """The mesh as binary triangles, colour and opacity then applying.

        Pinocchio loaded the file's triangles already scaled; the viewer
        scales every placement by ``meshScale`` again, so the triangles are
        sent in the file's own units.
        """
        geometry = geometry_object.geometry
        if not hasattr(geometry, "tri_indices"):  # not a triangle mesh
            return super().loadMeshFromFile(geometry_object)
        scale = np.asarray(geometry_object.meshScale, dtype=float)
        key = (geometry_object.meshPath, scale.tobytes())
        if key not in self._meshes:
            triangles = loadMesh(geometry)
            triangles.vertices = (triangles.vertices / scale).astype(np.float32)
            self._meshes[key] = triangles
        return self._meshes[key]


def _translation(offset: FloatArray) -> FloatArray:
    transform = np.eye(4)
    transform[:3, 3] = offset
    return transform


def _camera_axes(direction: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Unit (towards camera, right, up) of a camera looking along -direction."""
    back = direction / np.linalg.norm(direction)
    right = np.cross(-back, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return back, right, np.cross(right, -back)


def _box_corners(lo: FloatArray, hi: FloatArray) -> FloatArray:
    """The 8 corners, shape (8, 3), of the box [lo, hi]."""
    return np.array([[(lo, hi)[(i >> k) & 1][k] for k in range(3)] for i in range(8)])


class RobotScene:
    """One Meshcat scene holding one or more robots.

    Args:
        viewer: A connected ``meshcat.Visualizer`` (e.g. on a
            :class:`~robust_ctrl.visualization.meshcat_server.MeshcatServer`).

    Attributes:
        robots: Scene node name -> its Pinocchio visualizer.
        camera_position: Where :meth:`frame` put the camera, shape (3,), m, in
            the viewer's frame (robots shifted by :attr:`shift`); None before.
        shift: Translation :meth:`frame` applied to the scene, shape (3,), m.
        floor_height: Height of the floor :meth:`frame` laid, m, in the
            viewer's frame; None before.
    """

    def __init__(self, viewer: meshcat.Visualizer) -> None:
        self.viewer = viewer
        self.robots: dict[str, MeshcatVisualizer] = {}
        self._offsets: dict[str, FloatArray] = {}
        self.camera_position: FloatArray | None = None
        self.shift: FloatArray = np.zeros(3)
        self.floor_height: float | None = None
        self._meshes: dict[tuple[str, bytes], Any] = {}

    def add(
        self,
        name: str,
        robot: RobotModel,
        color: tuple[float, float, float, float] | None = None,
        offset: FloatArray | None = None,
    ) -> None:
        """Add a robot under node ``name``.

        Args:
            name: Scene node (one per robot), e.g. "smc"; no "/".
            robot: The robot; needs visual geometry.
            color: RGBA override of every visual, e.g. a translucent ghost.
            offset: Translation of this robot's base in the scene, shape (3,), m.

        Raises:
            ValueError: If the robot has no visual geometry, the name is used
                or holds a "/".
        """
        if robot.visual_model is None or robot.visual_model.ngeoms == 0:
            raise ValueError(f"robot {robot.name!r} has no visual geometry to show")
        if name in self.robots:
            raise ValueError(f"a robot named {name!r} is already in the scene")
        if not name or "/" in name:
            raise ConfigurationError(
                f"name must be a non-empty node name without '/', got {name!r}"
            )
        viz = _SceneVisualizer(
            self._meshes, robot.model, robot.collision_model, robot.visual_model
        )
        viz.initViewer(viewer=self.viewer)
        viz.loadViewerModel(
            rootNodeName=name, visual_color=None if color is None else list(color)
        )
        base = np.zeros(3) if offset is None else as_vector("offset", offset, 3)
        self.viewer[name].set_transform(_translation(base))
        self.robots[name] = viz
        self._offsets[name] = base

    def show(self, configurations: dict[str, FloatArray]) -> None:
        """Place each named robot at a configuration of shape (nq,)."""
        for name, q in configurations.items():
            viz = self._robot(name)
            viz.display(as_vector(f"configurations[{name!r}]", q, viz.model.nq))

    def _robot(self, name: str) -> MeshcatVisualizer:
        if name not in self.robots:
            raise ValueError(
                f"no robot named {name!r}; the scene has {list(self.robots)}"
            )
        return self.robots[name]

    def _frames(self, t: FloatArray, rate: float, fps: float):
        rate = as_positive("rate", rate)
        fps = as_positive("fps", fps)
        count = int(np.floor((t[-1] - t[0]) / rate * fps)) + 1
        wanted = t[0] + rate * np.arange(count) / fps
        return np.clip(np.searchsorted(t, wanted - 1e-12), 0, t.shape[0] - 1)

    def animate(
        self,
        t: FloatArray,
        trajectories: dict[str, FloatArray],
        rate: float = 1.0,
        fps: float = DEFAULT_FPS,
    ) -> Animation:
        """Record an animation of the robots at the log's real timing.

        The robots are first placed at their first configuration, so that the
        scene (and its standalone HTML) shows frame 0 before Play.

        Args:
            t: Sample times, shape (T,), in s (shared by the trajectories).
            trajectories: Robot name -> configurations, shape (T, nq).
            rate: Playback speed (1 is real time); > 0.
            fps: Animation frame rate; > 0.

        Returns:
            The animation, also set on the viewer (paused at t = 0).
        """
        rows = self._frames(np.asarray(t, dtype=float), rate, fps)
        self.show({name: q[rows[0]] for name, q in trajectories.items()})
        animation = Animation(default_framerate=fps)
        for frame, row in enumerate(rows):
            with animation.at_frame(self.viewer, frame) as frame_viewer:
                for name, q in trajectories.items():
                    viz = self._robot(name)
                    viz.viewer = frame_viewer
                    try:
                        viz.display(q[row])
                    finally:
                        viz.viewer = self.viewer
        self.viewer.set_animation(animation, play=False)
        return animation

    def play(
        self,
        t: FloatArray,
        trajectories: dict[str, FloatArray],
        rate: float = 1.0,
        fps: float = DEFAULT_FPS,
    ) -> None:
        """Play the robots live in the viewer (blocks for the replay's length)."""
        rows = self._frames(np.asarray(t, dtype=float), rate, fps)
        start = time.perf_counter()
        for frame, row in enumerate(rows):
            self.show({name: q[row] for name, q in trajectories.items()})
            delay = start + frame / fps - time.perf_counter()
            if delay > 0:
                time.sleep(delay)

    def bounds(self, trajectories: Mapping[str, FloatArray]) -> dict[str, FloatArray]:
        """Axis-aligned box of each robot's visuals over its trajectory.

        From the geometry placements (``pin.forwardKinematics`` then
        ``pin.updateGeometryPlacements``) of up to ``BOUNDS_SAMPLES``
        configurations, each visual's local box moved to its placement.

        Args:
            trajectories: Robot name -> configurations, shape (T, nq).

        Returns:
            Robot name -> [lo, hi], shape (2, 3), m, in the scene before
            :attr:`shift` (robot offsets included).
        """
        boxes = {}
        for name, q in trajectories.items():
            viz = self._robot(name)
            q = np.asarray(q, dtype=float)
            if q.ndim != 2 or q.shape[1] != viz.model.nq or q.shape[0] == 0:
                raise ConfigurationError(
                    f"trajectories[{name!r}] must have shape (T, {viz.model.nq}) "
                    f"with T >= 1, got {q.shape}"
                )
            rows = np.unique(np.linspace(0, q.shape[0] - 1, BOUNDS_SAMPLES).astype(int))
            data = viz.model.createData()
            geometry_data = pin.GeometryData(viz.visual_model)
            local = []
            for geometry in viz.visual_model.geometryObjects:
                geometry.geometry.computeLocalAABB()
                # Pinocchio loads a mesh already scaled by meshScale
                box = geometry.geometry.aabb_local
                local.append(_box_corners(box.min_, box.max_))
            points = []
            for row in rows:
                pin.forwardKinematics(viz.model, data, q[row])
                pin.updateGeometryPlacements(
                    viz.model, data, viz.visual_model, geometry_data
                )
                for corners, placement in zip(local, geometry_data.oMg, strict=True):
                    points.append(
                        corners @ placement.rotation.T + placement.translation
                    )
            cloud = np.concatenate(points) + self._offsets[name]
            boxes[name] = np.array([cloud.min(axis=0), cloud.max(axis=0)])
        return boxes

    def frame(
        self,
        trajectories: Mapping[str, FloatArray],
        labels: Mapping[str, str] | None = None,
        aspect: float = DEFAULT_ASPECT,
    ) -> None:
        """Label the robots, lay a floor and point the camera to see them.

        The scene is shifted to put the centre of the robots' joint bounding
        box at the origin the camera looks at; a floor is laid just under the
        lowest point any robot reaches (meshcat's grid is hidden); each label
        floats above its robot's reach, every label of the scene at one size;
        the camera looks from ``VIEW_DIRECTION`` (front-above), at the
        smallest distance at which every corner of the box and every label
        lies inside meshcat's default view (``CAMERA_FOV`` vertical, width /
        height >= ``aspect``), times ``FRAMING_MARGIN``.

        Args:
            trajectories: Robot name -> configurations, shape (T, nq).
            labels: Robot name -> text shown above it (e.g. "SMC (sgn)").
            aspect: Narrowest width / height of the viewer to frame for; > 0.

        Raises:
            ConfigurationError: If a label names no robot of the scene.
        """
        aspect = as_positive("aspect", aspect)
        labels = dict(labels or {})
        back, right, up = _camera_axes(np.asarray(VIEW_DIRECTION))
        boxes = self.bounds(trajectories)
        lo = np.min([box[0] for box in boxes.values()], axis=0)
        hi = np.max([box[1] for box in boxes.values()], axis=0)
        for name in labels:
            if name not in boxes:
                raise ConfigurationError(
                    f"labels[{name!r}] names no robot of the trajectories {list(boxes)}"
                )
        corners = [_box_corners(lo, hi)]
        if labels:
            font = _label_font(list(labels.values()))
            width = self._label_width(boxes, list(labels))
            for name, text in labels.items():
                corners.append(
                    self._label(name, text, boxes[name], font, width, back, right, up)
                )
        self.shift = as_vector("shift", -(lo + hi) / 2, 3)
        self.viewer.set_transform(_translation(self.shift))
        self._lay_floor(lo, hi)
        relative = np.concatenate(corners) + self.shift
        half_v = np.tan(np.radians(CAMERA_FOV) / 2)
        depth = relative @ back
        distance = FRAMING_MARGIN * max(
            np.max(depth + np.abs(relative @ right) / (aspect * half_v)),
            np.max(depth + np.abs(relative @ up) / half_v),
        )
        self.camera_position = as_vector("camera_position", distance * back, 3)
        self._place_camera(self.camera_position)

    def _lay_floor(self, lo: FloatArray, hi: FloatArray) -> None:
        """A floor board whose top is the lowest point of the box [lo, hi].

        Meshcat's grid and axes, at the scene's origin, are hidden: the
        floor shows the ground, and the axes would stand across the robots.
        """
        for helper in ("/Grid", "/Axes"):
            self.viewer[helper].set_property("visible", False)
        size = hi[:2] - lo[:2] + 2 * FLOOR_MARGIN
        board = mg.Box([size[0], size[1], FLOOR_THICKNESS])
        node = self.viewer["floor"]
        node.set_object(board, mg.MeshLambertMaterial(color=FLOOR_COLOR))
        centre = np.array([*(lo[:2] + hi[:2]) / 2, lo[2] - FLOOR_THICKNESS / 2])
        node.set_transform(_translation(centre))
        self.floor_height = float(lo[2] + self.shift[2])

    @staticmethod
    def _label_width(boxes: Mapping[str, FloatArray], labelled: Sequence[str]) -> float:
        """One board width for every label: room between the closest two."""
        # only the labelled robots are neighbours: a ghost sits on its robot,
        # a few millimetres off, and would shrink the board to nothing
        centres = [(boxes[n][0] + boxes[n][1])[:2] / 2 for n in labelled]
        gaps = [
            float(np.linalg.norm(a - b))
            for i, a in enumerate(centres)
            for b in centres[i + 1 :]
        ]
        return float(np.clip(LABEL_ROOM * min(gaps, default=1.5), 0.4, 1.2))

    def _label(
        self,
        name: str,
        text: str,
        box: FloatArray,
        font: _Font,
        width: float,
        back: FloatArray,
        right: FloatArray,
        up: FloatArray,
    ) -> FloatArray:
        """Put ``text`` above the box of robot ``name``, facing the camera.

        Returns:
            The board's corners, shape (4, 3), m, in the scene before shift.
        """
        height = width * LABEL_IMAGE[1] / LABEL_IMAGE[0]
        # on the far top edge of the robot's reach, seen from the camera: the
        # highest point of the box on screen, so the label is drawn above the
        # whole robot rather than across it; the board tilts back with the
        # camera, and its lowest edge clears the reach
        away = -back[:2] / np.linalg.norm(back[:2])
        half = (box[1][:2] - box[0][:2]) / 2
        middle = (box[0][:2] + box[1][:2]) / 2 + away * float(np.abs(away) @ half)
        centre = np.array(
            [*middle, box[1][2] + LABEL_CLEARANCE + abs(up[2]) * height / 2]
        )
        texture = mg.ImageTexture(mg.PngImage(_label_image(text, font)))
        board = _NamedMesh(
            mg.Box([width, height, 1e-6]),
            # front side only: the back face would show the text mirrored
            mg.MeshBasicMaterial(map=texture, transparent=True, side=0),
            text,
        )
        node = self.viewer[f"labels/{name}"]
        node.set_object(board)
        transform = np.eye(4)
        transform[:3, :3] = np.column_stack([right, up, back])
        transform[:3, 3] = centre
        node.set_transform(transform)
        return np.array(
            [
                centre + sx * width / 2 * right + sy * height / 2 * up
                for sx in (-1, 1)
                for sy in (-1, 1)
            ]
        )

    def _place_camera(self, position: FloatArray) -> None:
        self.viewer["/Cameras/default"].set_transform(np.eye(4))
        x, y, z = position
        # the camera node is Y-up inside meshcat's Z-up scene
        self.viewer["/Cameras/default/rotated/<object>"].set_property(
            "position", [x, z, -y]
        )

    def look_at(self, target: FloatArray, distance: float = 2.5) -> None:
        """Shift the scene to put ``target`` (3,), m, at the origin and view it.

        The camera looks from ``distance`` m along ``VIEW_DIRECTION``.
        """
        target = as_vector("target", target, 3)
        self.shift = as_vector("target", -target, 3)
        for node in (self.viewer, self.viewer["/Grid"], self.viewer["/Axes"]):
            node.set_transform(_translation(self.shift))
        back = np.asarray(VIEW_DIRECTION) / np.linalg.norm(VIEW_DIRECTION)
        self.camera_position = as_vector(
            "camera_position", as_positive("distance", distance) * back, 3
        )
        self._place_camera(self.camera_position)

    def static_html(self) -> str:
        """A standalone HTML page of the scene and its animation (no server)."""
        return str(self.viewer.static_html())

    def save_html(self, path: str | Path) -> Path:
        """Write :meth:`static_html` to ``path`` and return it.

        Raises:
            ConfigurationError: If ``path`` cannot be written.
        """
        destination = check_output_file(path, "path")
        page = self.static_html()
        with atomic_write(destination) as handle:
            handle.write(page)
        return destination

    def embed(self, height: int = 400) -> Any:
        """The standalone replay as notebook output that outlives the server.

        The page is inlined in an ``<iframe srcdoc=...>``, so it plays after
        the server has ended and after a reload of the saved notebook.

        Args:
            height: Height of the frame, in px; > 0 (it is as wide as the cell).

        Returns:
            An ``IPython.display.HTML`` object.

        Raises:
            ConfigurationError: If height is not a positive int, or IPython is
                not installed.
        """
        if isinstance(height, bool) or not isinstance(height, int) or height <= 0:
            raise ConfigurationError(f"height must be an int > 0 (px), got {height!r}")
        require("IPython", "notebooks", "RobotScene.embed")
        from IPython.display import HTML

        page = html.escape(self.static_html(), quote=True)
        # IPython warns on a bare <iframe> (it suggests its IFrame, which
        # needs a URL): a wrapping <div> keeps the page inline
        return HTML(
            f'<div><iframe srcdoc="{page}" style="width: 100%; height: {height}px; '
            'border: none"></iframe></div>'
        )


def _node_names(labels: list[str]) -> list[str]:
    """Distinct scene node names (lowercase, ``[a-z0-9_]``) for labels."""
    names: list[str] = []
    for label in labels:
        base = re.sub(r"[^a-z0-9]+", "_", label.lower()).strip("_") or "robot"
        name, suffix = base, 2
        while name in names:
            name, suffix = f"{base}_{suffix}", suffix + 1
        names.append(name)
    return names


def replay_runs(
    viewer: meshcat.Visualizer,
    robot: RobotModel,
    logs: dict[str, SimulationLog],
    spacing: float = 1.2,
    ghost: bool = True,
    rate: float = 1.0,
    fps: float = DEFAULT_FPS,
) -> RobotScene:
    """Side-by-side replay of several runs of one robot, with reference ghosts.

    Each arm is labelled with its key in ``logs``; frame 0 shows before Play
    and the camera frames every arm over the whole replay.

    Args:
        viewer: Connected Meshcat visualizer.
        robot: The robot of every log.
        logs: Label shown above the arm (e.g. "SMC (sgn)") -> log; one arm per
            label, ``spacing`` m apart along y.
        spacing: Distance between arms, in m; > 0.
        ghost: Also show a translucent arm following each run's reference.
        rate: Playback speed; > 0.
        fps: Animation frame rate; > 0.

    Returns:
        The scene, with the animation recorded. Its robot nodes are the
        labels made node-safe (e.g. "smc_sgn"), ghosts "<node>_reference".

    Raises:
        ValueError: If the logs are empty, of another model, or not sampled
            at the same times.
    """
    if not logs:
        raise ValueError("logs must hold at least one run")
    spacing = as_positive("spacing", spacing)
    scene = RobotScene(viewer)
    trajectories: dict[str, FloatArray] = {}
    labels: dict[str, str] = {}
    times: FloatArray | None = None
    for i, (name, (label, log)) in enumerate(
        zip(_node_names(list(logs)), logs.items(), strict=True)
    ):
        t, q = trajectory_of(robot, log)
        if times is None:
            times = t
        elif t.shape != times.shape or not np.allclose(t, times):
            raise ValueError(f"log {label!r} is not sampled at the same times")
        offset = np.array([0.0, spacing * i, 0.0])
        scene.add(name, robot, offset=offset)
        trajectories[name] = q
        labels[name] = label
        if ghost:
            scene.add(f"{name}_reference", robot, color=GHOST_COLOR, offset=offset)
            trajectories[f"{name}_reference"] = trajectory_of(robot, log, True)[1]
    assert times is not None
    scene.frame(trajectories, labels)
    scene.animate(times, trajectories, rate, fps)
    return scene
