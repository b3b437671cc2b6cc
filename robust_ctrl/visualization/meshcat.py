"""Meshcat playback of simulation logs on any Pinocchio model with geometry.

Several runs share one scene side by side (e.g. SMC and the adaptive law as
two arms), each arm in its own colour with a translucent ghost following its
reference, and the tool's desired and actual paths drawn as trails. A scene
records a ``meshcat.animation.Animation`` at the log's real timing, shows its
first frame before Play, frames every robot in the camera, labels each arm
with the name the caller gives it, carries a legend, and exports a
standalone HTML replay that plays with no server and fetches nothing
(:meth:`RobotScene.save_html`, :meth:`RobotScene.embed`, or in one call
:func:`save_replay` and :func:`replay_page`).

What makes a replay read (each a choice, said here once):

* The camera has a 30 degree vertical field of view (meshcat's own is 75:
  two arms in the same pose at the two sides of the view looked different),
  and is placed from the bounding box of every robot, label and trail over
  the whole replay. Its orbit controls target the scene's origin whatever
  the camera node's transform (meshcat 0.3.2), so :meth:`RobotScene.frame`
  moves the scene to put that box there, and lays a floor under the lowest
  point reached (meshcat's grid, 20 m wide at the base height, is hidden:
  seen from above the robots it was drawn through whatever dipped below it).
* A ghost is translucent and its depth is biased behind the arm's (a
  polygon offset) and never written: where ghost and arm coincide within
  the bias, the arm wins every pixel, so they cannot z-fight (interleaved
  patches of both colours); the ghost shows exactly where the arm leaves its
  reference. Scaling the ghost up instead would move each link's far end off
  its true place, by a different amount per link.
* The legend is HTML added to the standalone page (Meshcat has none), a
  strip under the view rather than over it (an overlay hid what it
  covered): it survives :meth:`RobotScene.static_html` and the notebook
  embed, and its text is in the page, not in a texture. The page is one
  plain colour behind the scene (meshcat's gradient drew black here).
* Trails are thin tubes of unlit colour (WebGL draws lines one pixel wide
  whatever their width): the desired tool path, dashed and thicker, and the
  actual one, solid, drawn at ``desired + m (actual - desired)`` for a
  magnification ``m`` the legend states, so that a millimetre error can be
  seen; where the two coincide the actual path shows between the dashes.

Meshes are sent as binary triangles (the geometry Pinocchio loaded), not as
the mesh files: a Collada file's own materials override any colour (a ghost
stayed opaque, identical to its arm), and its text is several times the size
of the triangles (a two-arm UR5 replay with ghosts was 38 MB as Collada).
Each mesh is converted once per scene.
"""

from __future__ import annotations

import contextlib
import html
import io
import re
import time
import warnings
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
from robust_ctrl.reference.frame_task import frame_positions
from robust_ctrl.visualization.meshcat_server import MeshcatServer

#: Gap between neighbouring arms' reaches when the spacing is automatic, m.
ROW_GAP = 0.3
#: Frame rate of recorded animations, in frames per second.
DEFAULT_FPS = 30.0
#: RGBA of each run's arm, in turn (matplotlib's C0, C1, C4, C5, C8: none
#: is the ghost's green or the actual trail's magenta).
RUN_COLORS = (
    (0.12, 0.47, 0.71, 1.0),
    (1.0, 0.5, 0.05, 1.0),
    (0.58, 0.4, 0.74, 1.0),
    (0.55, 0.34, 0.29, 1.0),
    (0.74, 0.74, 0.13, 1.0),
)
#: RGBA of a reference ghost.
GHOST_COLOR = (0.17, 0.63, 0.17, 0.35)
#: RGB of the desired tool path, and of the actual one.
DESIRED_TRAIL_COLOR = 0x000000
ACTUAL_TRAIL_COLOR = 0xFF00FF
#: Radius of a trail, as a share of the diagonal of the robots' box.
TRAIL_RADIUS = 0.003
#: The desired path is dashed and this many times thicker than the actual
#: one: where they coincide, the actual path shows between the dashes with
#: their dark edges about it, neither hidden in the other.
DESIRED_TRAIL_THICKNESS = 1.8
#: Length of a dash, and of a gap, of a dashed trail, as a share of the
#: diagonal of the robots' box.
TRAIL_DASH = 0.015
#: Most points kept of a trail (a longer path is subsampled evenly).
TRAIL_POINTS = 1500
#: The ghost's depth bias behind its arm, in OpenGL polygon-offset factor
#: (times the surface's depth slope) and units (times the depth buffer's
#: resolution).
GHOST_DEPTH_BIAS = (2.0, 8.0)
#: Vertical field of view of the camera, in degrees.
CAMERA_FOV = 30.0
#: Near and far clipping distances of the camera, m (meshcat's near, 0.01 m,
#: wastes the depth buffer's resolution on the first centimetres).
CAMERA_CLIP = (0.05, 100.0)
#: CSS colour of the page behind the scene (one colour, so that what is drawn
#: is told from it by comparison).
BACKGROUND = "#f5f5f5"
#: Narrowest width / height the framing keeps everything in view for.
DEFAULT_ASPECT = 4.0 / 3.0
#: Direction from the scene towards the camera: front (+x), a little to the
#: left of the row of robots (-y), above (+z); normalised where used.
VIEW_DIRECTION = (1.0, -0.35, 0.75)
#: Distance factor over the tightest framing (room around the robots).
FRAMING_MARGIN = 1.08
#: Configurations sampled per trajectory for the bounding box.
BOUNDS_SAMPLES = 200
#: Label image, in px (powers of two, as WebGL textures like them): one
#: line of text, the same font size on every label of a scene.
LABEL_IMAGE = (1024, 128)
#: Largest label font, in px of the label image (smaller when the longest
#: label would not fit its width).
LABEL_FONT_PX = 80
#: A label board is this share of the distance to the nearest other labelled
#: robot wide (of its robot's footprint when alone; between 0.2 and 1.2 m),
#: so neighbouring labels never touch; every board of a scene has the width
#: of the narrowest.
LABEL_ROOM = 0.8
#: Gap between the top of a robot's reach and the bottom of its label, m.
LABEL_CLEARANCE = 0.05
#: RGB of the floor, and its margin around the robots' footprint, in m.
FLOOR_COLOR = 0xD8D8D8
FLOOR_MARGIN = 0.4
#: Thickness of the floor board, m (its top is the floor).
FLOOR_THICKNESS = 0.01
#: id of the legend's element in the standalone page.
LEGEND_ID = "robust-ctrl-legend"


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


def _rgb_int(rgba: Sequence[float]) -> int:
    """0xRRGGBB of an RGB(A) in [0, 1]."""
    r, g, b = (round(255 * float(c)) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


class _SceneVisualizer(MeshcatVisualizer):
    """Pinocchio's visualizer, drawing meshes from their loaded triangles.

    Args:
        meshes: The scene's cache, mesh file -> triangles, filled on first use.
        *args: As :class:`MeshcatVisualizer`.
        ghost: Draw every visual with its depth biased behind (and not
            written over) what is at the same place: see the module's notes.
    """

    def __init__(
        self, meshes: dict[tuple[str, bytes], Any], *args: Any, ghost: bool = False
    ) -> None:
        super().__init__(*args)
        self._meshes = meshes
        self._ghost = ghost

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

    def loadViewerGeometryObject(  # noqa: N802 - Pinocchio's method
        self,
        geometry_object: pin.GeometryObject,
        geometry_type: pin.GeometryType,
        color: Any = None,
    ) -> None:
        """Pinocchio's, but a ghost's material carries the depth bias."""
        shape = geometry_object.geometry
        drawn = None
        if self._ghost:
            if hasattr(shape, "tri_indices"):
                drawn = self.loadMeshFromFile(geometry_object)
            elif hasattr(shape, "getNodeType"):  # a primitive (coal shape)
                drawn = self.loadPrimitive(geometry_object)
        if drawn is None or isinstance(drawn, mg.Object):
            super().loadViewerGeometryObject(geometry_object, geometry_type, color)
            return
        rgba = geometry_object.meshColor if color is None else color
        factor, units = GHOST_DEPTH_BIAS
        material = mg.MeshPhongMaterial(
            color=_rgb_int(rgba),
            opacity=float(rgba[3]),
            transparent=True,
            depthWrite=False,
            polygonOffset=True,
            polygonOffsetFactor=factor,
            polygonOffsetUnits=units,
        )
        node = self.viewer[self.getViewerNodeName(geometry_object, geometry_type)]
        node.set_object(drawn, material)


def tool_frame(robot: RobotModel) -> str:
    """The frame a replay's trails follow unless told: the arm's tip.

    Of the frames on the model's last joint (the end of its last chain), the
    one farthest from that joint, the last such in the model (``tool0`` on
    the SCARA and the UR5, ``panda_hand_tcp`` on the Panda).

    Args:
        robot: The robot.

    Returns:
        The frame's name.
    """
    model = robot.model
    last = model.njoints - 1
    best, reach = model.frames[len(model.frames) - 1].name, -1.0
    for frame in model.frames:
        if frame.parentJoint != last:
            continue
        distance = float(np.linalg.norm(frame.placement.translation))
        if distance >= reach - 1e-12:
            best, reach = frame.name, distance
    return best


def magnified(desired: FloatArray, actual: FloatArray, factor: float) -> FloatArray:
    """The actual path with its error magnified: desired + factor (actual - desired).

    Args:
        desired: Desired positions, shape (T, 3), m.
        actual: Actual positions, shape (T, 3), m.
        factor: Magnification of the error; >= 1 (1 draws it as it is).

    Returns:
        The positions to draw, shape (T, 3), m.

    Raises:
        ConfigurationError: If the shapes differ or factor < 1.
    """
    factor = _magnification(factor)
    if desired.shape != actual.shape:
        raise ConfigurationError(
            f"desired and actual paths must have one shape, got {desired.shape} "
            f"and {actual.shape}"
        )
    return desired + factor * (actual - desired)


def _magnification(factor: Any) -> float:
    if (
        isinstance(factor, bool)
        or not isinstance(factor, int | float | np.floating | np.integer)
        or not np.isfinite(factor)
        or factor < 1.0
    ):
        raise ConfigurationError(f"magnification must be a number >= 1, got {factor!r}")
    return float(factor)


def _tube(
    points: FloatArray, radius: float, dash: float | None = None, sides: int = 6
) -> Any:
    """A tube of ``radius`` m along ``points`` (T, 3), as triangles.

    Args:
        points: The path, shape (T, 3), m; kept at most one a radius apart
            along it (and its last).
        radius: Tube radius, m.
        dash: Length of each dash and of each gap, m, along the path; None
            for a solid tube (also when the path is too coarse for dashes).
        sides: Vertices per ring.

    Returns:
        The tube's geometry (a sphere where the path is one point).
    """
    keep = np.concatenate(
        [[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-6]
    )
    points = points[keep]
    if points.shape[0] < 2:
        return mg.Sphere(radius)
    # one point per radius of path at most: finer wiggles do not show on a
    # tube that thick, and each point costs a ring of triangles in the page
    length = np.concatenate(
        [[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    )
    step = np.floor(length / radius)
    kept = np.concatenate([[True], step[1:] != step[:-1]])
    kept[-1] = True
    points = points[kept]
    if points.shape[0] < 2:
        return mg.Sphere(radius)
    pieces = [points]
    if dash is not None:
        length = np.concatenate(
            [[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
        )
        # a few points per dash, so that every dash is drawn and as long
        fine = np.union1d(length, np.arange(0.0, length[-1], dash / 3))
        points = np.column_stack([np.interp(fine, length, x) for x in points.T])
        length = fine
        drawn = np.floor(length / dash) % 2 == 0
        runs = np.split(np.arange(points.shape[0]), np.flatnonzero(np.diff(drawn)) + 1)
        dashes = [points[run] for run in runs if drawn[run[0]] and run.size >= 2]
        pieces = dashes or pieces
    vertices, faces, count = [], [], 0
    for piece in pieces:
        rings = _rings(piece, radius, sides)
        for i in range(piece.shape[0] - 1):
            for k in range(sides):
                a, b = count + i * sides + k, count + i * sides + (k + 1) % sides
                faces += [(a, b, a + sides), (b, b + sides, a + sides)]
        vertices.append(rings)
        count += rings.shape[0]
    return mg.TriangularMeshGeometry(
        np.concatenate(vertices).astype(np.float32), np.array(faces)
    )


def _rings(points: FloatArray, radius: float, sides: int) -> FloatArray:
    """Rings of ``sides`` vertices around each of ``points`` (T, 3): (T sides, 3).

    Each ring is turned as little as possible from the previous one
    (projected onto the new tangent), so the tube never twists flat.
    """
    tangents = np.gradient(points, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    seed = np.eye(3)[int(np.argmin(np.abs(tangents[0])))]
    normal = np.cross(tangents[0], seed)
    normal /= np.linalg.norm(normal)
    angles = 2 * np.pi * np.arange(sides) / sides
    rings = []
    for point, tangent in zip(points, tangents, strict=True):
        projected = normal - (normal @ tangent) * tangent
        if np.linalg.norm(projected) > 1e-9:
            normal = projected / np.linalg.norm(projected)
        binormal = np.cross(tangent, normal)
        rings.append(
            point
            + radius
            * (np.outer(np.cos(angles), normal) + np.outer(np.sin(angles), binormal))
        )
    return np.concatenate(rings)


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


def visual_bounds(
    model: pin.Model,
    visual_model: pin.GeometryModel,
    q: FloatArray,
    name: str = "q",
) -> FloatArray:
    """Axis-aligned box of a robot's visuals over configurations ``q``.

    From the geometry placements (``pin.forwardKinematics`` then
    ``pin.updateGeometryPlacements``) of up to ``BOUNDS_SAMPLES``
    configurations, each visual's local box moved to its placement.

    Args:
        model: The robot's kinematic model.
        visual_model: Its visual geometry.
        q: Configurations, shape (T, nq).
        name: What ``q`` is called in errors.

    Returns:
        [lo, hi], shape (2, 3), m, in the robot's base frame.

    Raises:
        ConfigurationError: If ``q`` is not (T, nq) with T >= 1.
    """
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != model.nq or q.shape[0] == 0:
        raise ConfigurationError(
            f"{name} must have shape (T, {model.nq}) with T >= 1, got {q.shape}"
        )
    rows = np.unique(np.linspace(0, q.shape[0] - 1, BOUNDS_SAMPLES).astype(int))
    data = model.createData()
    geometry_data = pin.GeometryData(visual_model)
    local = []
    for geometry in visual_model.geometryObjects:
        geometry.geometry.computeLocalAABB()
        # Pinocchio loads a mesh already scaled by meshScale
        box = geometry.geometry.aabb_local
        local.append(_box_corners(box.min_, box.max_))
    points = []
    for row in rows:
        pin.forwardKinematics(model, data, q[row])
        pin.updateGeometryPlacements(model, data, visual_model, geometry_data)
        for corners, placement in zip(local, geometry_data.oMg, strict=True):
            points.append(corners @ placement.rotation.T + placement.translation)
    cloud = np.concatenate(points)
    return np.array([cloud.min(axis=0), cloud.max(axis=0)])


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
        legend: The legend's entries, in order: (kind, CSS colour, text),
            kind "arm", "ghost", "path", "dashed" (a dashed path) or "note"
            (text only); drawn by :meth:`static_html`.
        title: The legend's first line ("" for none).
    """

    def __init__(self, viewer: meshcat.Visualizer) -> None:
        self.viewer = viewer
        self.robots: dict[str, MeshcatVisualizer] = {}
        self._offsets: dict[str, FloatArray] = {}
        self.camera_position: FloatArray | None = None
        self.shift: FloatArray = np.zeros(3)
        self.floor_height: float | None = None
        self._meshes: dict[tuple[str, bytes], Any] = {}
        self._trails: dict[str, FloatArray] = {}
        self._trail_style: dict[str, tuple[int, float, bool]] = {}
        self.legend: list[tuple[str, str, str]] = []
        self.title = ""
        camera = self.viewer["/Cameras/default/rotated/<object>"]
        camera.set_property("fov", CAMERA_FOV)
        camera.set_property("near", CAMERA_CLIP[0])
        camera.set_property("far", CAMERA_CLIP[1])
        # meshcat's gradient is a texture format this three.js no longer
        # draws (it came out black): hidden, the page's own colour shows
        self.viewer["/Background"].set_property("visible", False)

    def add(
        self,
        name: str,
        robot: RobotModel,
        color: Sequence[float] | None = None,
        offset: FloatArray | None = None,
        ghost: bool = False,
    ) -> None:
        """Add a robot under node ``name``.

        Args:
            name: Scene node (one per robot), e.g. "smc"; no "/".
            robot: The robot; needs visual geometry.
            color: RGBA override of every visual, e.g. a translucent ghost;
                None keeps the URDF's colours.
            offset: Translation of this robot's base in the scene, shape (3,), m.
            ghost: Draw it as a ghost: its depth biased behind whatever it
                coincides with (see the module's notes), never hiding it.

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
            self._meshes,
            robot.model,
            robot.collision_model,
            robot.visual_model,
            ghost=ghost,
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

    def trail(
        self,
        name: str,
        points: FloatArray,
        color: int,
        offset: FloatArray | None = None,
        thickness: float = 1.0,
        dashed: bool = False,
    ) -> None:
        """Draw a path as a thin tube of unlit ``color`` under ``trails/name``.

        Args:
            name: Trail node, e.g. "smc_desired"; no "/".
            points: The path, shape (T, 3), m, in its robot's base frame.
            color: 0xRRGGBB.
            offset: The robot's base offset, shape (3,), m (as in :meth:`add`).
            thickness: Tube radius in :data:`TRAIL_RADIUS` times the
                diagonal of the robots' box (known at :meth:`frame`); > 0.
            dashed: Draw it in dashes of :data:`TRAIL_DASH` times that
                diagonal (a desired path over which an actual one shows).

        Raises:
            ConfigurationError: If points is not (T, 3) with T >= 1, finite.
        """
        points = np.asarray(points, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
            raise ConfigurationError(
                f"points must have shape (T, 3) with T >= 1, got {points.shape}"
            )
        if not np.all(np.isfinite(points)):
            raise ConfigurationError("points must be finite")
        if not name or "/" in name:
            raise ConfigurationError(
                f"name must be a non-empty node name without '/', got {name!r}"
            )
        rows = np.unique(np.linspace(0, points.shape[0] - 1, TRAIL_POINTS).astype(int))
        base = np.zeros(3) if offset is None else as_vector("offset", offset, 3)
        self._trails[name] = points[rows] + base
        self._trail_style[name] = (
            color,
            as_positive("thickness", thickness),
            dashed,
        )

    def _draw_trails(self, diagonal: float) -> None:
        for name, points in self._trails.items():
            color, thickness, dashed = self._trail_style[name]
            tube = _tube(
                points,
                thickness * TRAIL_RADIUS * diagonal,
                TRAIL_DASH * diagonal if dashed else None,
            )
            node = self.viewer[f"trails/{name}"]
            node.set_object(tube, mg.MeshBasicMaterial(color=color))
            if isinstance(tube, mg.Sphere):
                node.set_transform(_translation(points[0]))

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

        As :func:`visual_bounds`, each robot's offset added.

        Args:
            trajectories: Robot name -> configurations, shape (T, nq).

        Returns:
            Robot name -> [lo, hi], shape (2, 3), m, in the scene before
            :attr:`shift` (robot offsets included).
        """
        boxes: dict[str, FloatArray] = {}
        for name, q in trajectories.items():
            viz = self._robot(name)
            box = visual_bounds(
                viz.model, viz.visual_model, q, f"trajectories[{name!r}]"
            )
            boxes[name] = box + self._offsets[name]
        return boxes

    def frame(
        self,
        trajectories: Mapping[str, FloatArray],
        labels: Mapping[str, str] | None = None,
        aspect: float = DEFAULT_ASPECT,
    ) -> None:
        """Label the robots, draw the trails, lay a floor, point the camera.

        A floor is laid just under the lowest point any robot or trail
        reaches (meshcat's grid is hidden); each label floats above its
        robot's reach, every label of the scene at one size; the trails
        (:meth:`trail`) are drawn. The scene is shifted to put at the origin
        the camera looks at the point whose view centres the joint bounding
        box of the robots, their labels and the trails (seen along
        ``VIEW_DIRECTION``, front-above); the camera is at the smallest
        distance at which every corner of that box and every label lies
        inside its view (``CAMERA_FOV`` vertical, width / height >=
        ``aspect``), times ``FRAMING_MARGIN``.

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
        reach = [
            *boxes.values(),
            *(np.array([p.min(0), p.max(0)]) for p in self._trails.values()),
        ]
        lo = np.min([box[0] for box in reach], axis=0)
        hi = np.max([box[1] for box in reach], axis=0)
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
        self._draw_trails(float(np.linalg.norm(hi - lo)))
        points = np.concatenate(corners)
        centre = (lo + hi) / 2
        # centred on screen: the middle of the points' extent across the view
        across = [(points - centre) @ axis for axis in (right, up)]
        centre = centre + sum(
            axis * (extent.min() + extent.max()) / 2
            for axis, extent in zip((right, up), across, strict=True)
        )
        self.shift = as_vector("shift", -centre, 3)
        self.viewer.set_transform(_translation(self.shift))
        self._lay_floor(lo, hi)
        relative = points + self.shift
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
        # alone, a label is as wide as its robot's footprint, not wider
        alone = max(float(np.ptp(boxes[n][:, :2], axis=0).max()) for n in labelled)
        return float(np.clip(LABEL_ROOM * min(gaps, default=alone), 0.2, 1.2))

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
        """A standalone HTML page of the scene, its animation and its legend.

        meshcat's page inlines its viewer's script and every drawing
        command: it plays with no server and fetches nothing. The legend is
        a strip under the view (never over the robots); the view is sized to
        the room left (meshcat sizes it to the whole window).
        """
        page = str(self.viewer.static_html())
        head, tail = page.rsplit("</body>", 1)
        return f"{head}{_page_additions(self.title, self.legend)}</body>{tail}"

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

        As :func:`embed_page` of :meth:`static_html`.
        """
        return embed_page(self.static_html(), height)


#: Swatch of a legend entry, by kind: a block (arm), a translucent block
#: with an outline (ghost), a line (path).
_SWATCH = {
    "arm": "width:14px;height:14px;background:{color}",
    "ghost": "width:14px;height:14px;background:{color};opacity:0.5;"
    "outline:1px solid {color}",
    "path": "width:18px;height:4px;background:{color}",
    "dashed": "width:18px;height:4px;background:repeating-linear-gradient("
    "90deg,{color} 0 4px,transparent 4px 7px)",
    "note": "display:none",
}


def _page_additions(title: str, entries: Sequence[tuple[str, str, str]]) -> str:
    """The page's background, the legend strip and the view sized above it."""
    rows = "".join(
        '<span style="display:inline-flex;align-items:center;gap:5px;'
        'margin-right:14px">'
        '<span style="display:inline-block;flex:none;'
        f'{_SWATCH[kind].format(color=color)}"></span>'
        f"<span>{html.escape(text)}</span></span>"
        for kind, color, text in entries
    )
    heading = f'<b style="margin-right:14px">{html.escape(title)}</b>' if title else ""
    return f"""<style>
body {{background: {BACKGROUND}; display: flex; flex-direction: column;
    height: 100vh; margin: 0; overflow: hidden}}
#meshcat-pane {{flex: 1 1 auto; min-height: 0; height: auto !important}}
#{LEGEND_ID} {{flex: none; padding: 4px 8px; border-top: 1px solid #bbb;
    background: #fff; color: #000; font: 13px/1.5 sans-serif}}
</style>
<div id="{LEGEND_ID}">{heading}{rows}</div>
<script>
(() => {{
    // meshcat sizes its view to the window's height: here, to its pane's
    const size = viewer.set_3d_pane_size.bind(viewer);
    viewer.set_3d_pane_size = (w, h) =>
        size(w, h === undefined ? viewer.dom_element.offsetHeight : h);
    viewer.set_3d_pane_size();
}})();
</script>
"""


def _css(color: Sequence[float] | int) -> str:
    """CSS ``#rrggbb`` of an RGB(A) in [0, 1] or of a 0xRRGGBB."""
    value = color if isinstance(color, int) else _rgb_int(color)
    return f"#{value:06x}"


def embed_page(page: str, height: int = 400) -> Any:
    """A standalone replay page as notebook output that outlives its server.

    The page is inlined in an ``<iframe srcdoc=...>``, so it plays after
    the server has ended and after a reload of the saved notebook, and the
    notebook holds no link to the server.

    Args:
        page: The page (:meth:`RobotScene.static_html`, :func:`replay_page`).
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

    escaped = html.escape(page, quote=True)
    # IPython warns on a bare <iframe> (it suggests its IFrame, which
    # needs a URL): a wrapping <div> keeps the page inline
    return HTML(
        f'<div><iframe srcdoc="{escaped}" style="width: 100%; height: {height}px; '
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
    logs: Mapping[str, SimulationLog],
    spacing: float | None = None,
    ghost: bool = True,
    rate: float = 1.0,
    fps: float = DEFAULT_FPS,
    trails: bool = True,
    magnification: float = 1.0,
    tool: str | None = None,
    colors: Sequence[Sequence[float]] = RUN_COLORS,
    title: str | None = None,
) -> RobotScene:
    """Side-by-side replay of several runs of one robot, with reference ghosts.

    Each arm is drawn in its own colour and labelled with its key in
    ``logs``; the legend names every run, the ghost and the trails; frame 0
    shows before Play and the camera frames every arm over the whole replay.

    Args:
        viewer: Connected Meshcat visualizer.
        robot: The robot of every log.
        logs: Label shown above the arm (e.g. "SMC (sgn)") -> log; one arm per
            label, ``spacing`` m apart along y.
        spacing: Distance between arms, in m; > 0. None: the widest of the
            arms' reaches across the row (their visuals' y extent over the
            run and its reference) plus ``ROW_GAP``.
        ghost: Also show a translucent arm following each run's reference.
        rate: Playback speed; > 0.
        fps: Animation frame rate; > 0.
        trails: Also draw each run's tool path, desired (from q_ref) and
            actual (from q), over the whole run.
        magnification: The actual path is drawn at desired + magnification
            (actual - desired); >= 1 (1: as it is). The arms are never
            magnified.
        tool: Frame whose path the trails draw; None: :func:`tool_frame`.
        colors: RGBA of each run's arm, in turn (cycled).
        title: The legend's first line; None: the robot and the duration.

    Returns:
        The scene, with the animation recorded. Its robot nodes are the
        labels made node-safe (e.g. "smc_sgn"), ghosts "<node>_reference",
        trails "trails/<node>_desired" and "trails/<node>_actual".

    Raises:
        ValueError: If the logs are empty, of another model, or not sampled
            at the same times.
        ConfigurationError: On a bad spacing, magnification, tool or colour.
    """
    if not logs:
        raise ValueError("logs must hold at least one run")
    if robot.visual_model is None or robot.visual_model.ngeoms == 0:
        raise ValueError(f"robot {robot.name!r} has no visual geometry to show")
    if spacing is None:
        widths = [
            np.ptp(
                visual_bounds(
                    robot.model,
                    robot.visual_model,
                    np.concatenate(
                        [
                            trajectory_of(robot, log, reference)[1]
                            for reference in (False, True)
                        ]
                    ),
                    f"logs[{label!r}]",
                )[:, 1]
            )
            for label, log in logs.items()
        ]
        spacing = float(max(widths)) + ROW_GAP
    spacing = as_positive("spacing", spacing)
    magnification = _magnification(magnification)
    if trails and tool is None:
        tool = tool_frame(robot)
    palette = [tuple(float(c) for c in color) for color in colors]
    if not palette or any(
        len(c) != 4 or not all(0 <= x <= 1 for x in c) for c in palette
    ):
        raise ConfigurationError(
            f"colors must be RGBA tuples in [0, 1], got {list(colors)!r}"
        )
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
        color = palette[i % len(palette)]
        scene.add(name, robot, color=color, offset=offset)
        scene.legend.append(("arm", _css(color), label))
        trajectories[name] = q
        labels[name] = label
        q_ref = trajectory_of(robot, log, True)[1]
        if ghost:
            scene.add(
                f"{name}_reference", robot, GHOST_COLOR, offset=offset, ghost=True
            )
            trajectories[f"{name}_reference"] = q_ref
        if trails:
            assert tool is not None
            desired = frame_positions(robot, tool, q_ref)
            actual = frame_positions(robot, tool, q)
            scene.trail(
                f"{name}_desired",
                desired,
                DESIRED_TRAIL_COLOR,
                offset,
                DESIRED_TRAIL_THICKNESS,
                dashed=True,
            )
            scene.trail(
                f"{name}_actual",
                magnified(desired, actual, magnification),
                ACTUAL_TRAIL_COLOR,
                offset,
            )
    assert times is not None
    if ghost:
        scene.legend.append(
            (
                "ghost",
                _css(GHOST_COLOR),
                "reference q_d (ghost: seen where an arm leaves it)",
            )
        )
    if trails:
        scene.legend.append(
            ("dashed", _css(DESIRED_TRAIL_COLOR), f"desired path of {tool}")
        )
        error = "" if magnification == 1.0 else f", error ×{magnification:g}"
        scene.legend.append(
            ("path", _css(ACTUAL_TRAIL_COLOR), f"actual path of {tool}{error}")
        )
    scene.legend.append(("note", "", "Play: Open Controls > Animations > play"))
    duration = float(times[-1] - times[0])
    scene.title = (
        f"{robot.name}: {len(logs)} run{'s' * (len(logs) > 1)}, {duration:.3g} s"
        if title is None
        else title
    )
    scene.frame(trajectories, labels)
    scene.animate(times, trajectories, rate, fps)
    return scene


def replay_page(
    robot: RobotModel, logs: Mapping[str, SimulationLog], **options: Any
) -> str:
    """The standalone page of :func:`replay_runs`, made on a private server.

    A loopback :class:`~robust_ctrl.visualization.meshcat_server.MeshcatServer`
    is started for the scene and closed before this returns; meshcat's
    printed link to it (which a notebook would save) is not printed.

    Args:
        robot: The robot of every log.
        logs: Label -> log, as :func:`replay_runs`.
        **options: :func:`replay_runs`'s other options.

    Returns:
        The page (HTML text).
    """
    with MeshcatServer() as server, warnings.catch_warnings():
        # meshcat's window drops its first ZeroMQ socket unclosed
        warnings.simplefilter("ignore", ResourceWarning)
        with contextlib.redirect_stdout(io.StringIO()):
            viewer = meshcat.Visualizer(zmq_url=server.zmq_url)
        try:
            return replay_runs(viewer, robot, logs, **options).static_html()
        finally:
            viewer.window.zmq_socket.close(linger=0)


def save_replay(
    path: str | Path,
    robot: RobotModel,
    logs: Mapping[str, SimulationLog],
    option: str = "path",
    **options: Any,
) -> Path:
    """Write :func:`replay_page` to ``path`` (checked first) and return it.

    Args:
        path: The .html file to write (replaced atomically if it exists).
        robot: The robot of every log.
        logs: Label -> log, as :func:`replay_runs`.
        option: Name of ``path`` in errors (e.g. ``"--replay"``).
        **options: :func:`replay_runs`'s other options.

    Raises:
        ConfigurationError: If ``path`` cannot be written, naming ``option``.
    """
    destination = check_output_file(path, option)
    page = replay_page(robot, logs, **options)
    with atomic_write(destination) as handle:
        handle.write(page)
    return destination
