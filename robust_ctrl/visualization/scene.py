"""One Meshcat scene of robots: placed, animated, framed, saved as a page.

A scene records a ``meshcat.animation.Animation`` at the log's real timing,
shows its first frame before Play, frames every robot in the camera
(:mod:`.framing`), labels each with the name the caller gives it
(:mod:`.labels`), draws the tool's paths (:mod:`.trails`), carries a legend
and exports a standalone HTML page that plays with no server and fetches
nothing (:mod:`.page`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import meshcat
import numpy as np
from meshcat.animation import Animation
from pinocchio.visualize import MeshcatVisualizer

from robust_ctrl._validation import FloatArray, as_positive, as_vector
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.outputs import atomic_write, check_output_file
from robust_ctrl.visualization.framing import (
    DEFAULT_ASPECT,
    VIEW_DIRECTION,
    box_corners,
    camera_axes,
    camera_distance,
    lay_floor,
    place_camera,
    set_lens,
    translation,
    view_centre,
    visual_bounds,
)
from robust_ctrl.visualization.labels import place_labels
from robust_ctrl.visualization.page import embed_page, page_additions
from robust_ctrl.visualization.robot_visuals import SceneVisualizer
from robust_ctrl.visualization.trails import TRAIL_POINTS, Trail

#: Frame rate of recorded animations, in frames per second.
DEFAULT_FPS = 30.0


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
        self._trails: dict[str, Trail] = {}
        self.legend: list[tuple[str, str, str]] = []
        self.title = ""
        set_lens(self.viewer)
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
                coincides with (see :mod:`.robot_visuals`), never hiding it.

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
        viz = SceneVisualizer(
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
        self.viewer[name].set_transform(translation(base))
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
            thickness: Tube radius in
                :data:`~robust_ctrl.visualization.trails.TRAIL_RADIUS` times
                the diagonal of the robots' box (known at :meth:`frame`); > 0.
            dashed: Draw it in dashes of
                :data:`~robust_ctrl.visualization.trails.TRAIL_DASH` times
                that diagonal (a desired path over which an actual one shows).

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
        self._trails[name] = Trail(
            points[rows] + base,
            color,
            as_positive("thickness", thickness),
            dashed,
        )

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

        As :func:`~robust_ctrl.visualization.framing.visual_bounds`, each
        robot's offset added.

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
        axes = camera_axes(np.asarray(VIEW_DIRECTION))
        boxes = self.bounds(trajectories)
        reach = [
            *boxes.values(),
            *(
                np.array([trail.points.min(0), trail.points.max(0)])
                for trail in self._trails.values()
            ),
        ]
        lo = np.min([box[0] for box in reach], axis=0)
        hi = np.max([box[1] for box in reach], axis=0)
        for name in labels:
            if name not in boxes:
                raise ConfigurationError(
                    f"labels[{name!r}] names no robot of the trajectories {list(boxes)}"
                )
        corners = [box_corners(lo, hi)]
        if labels:
            corners += place_labels(self.viewer, labels, boxes, axes)
        diagonal = float(np.linalg.norm(hi - lo))
        for name, trail in self._trails.items():
            trail.draw(self.viewer[f"trails/{name}"], diagonal)
        points = np.concatenate(corners)
        self.shift = as_vector("shift", -view_centre(points, lo, hi, axes), 3)
        self.viewer.set_transform(translation(self.shift))
        self.floor_height = float(lay_floor(self.viewer, lo, hi) + self.shift[2])
        distance = camera_distance(points + self.shift, axes, aspect)
        self.camera_position = as_vector("camera_position", distance * axes[0], 3)
        place_camera(self.viewer, self.camera_position)

    def look_at(self, target: FloatArray, distance: float = 2.5) -> None:
        """Shift the scene to put ``target`` (3,), m, at the origin and view it.

        The camera looks from ``distance`` m along ``VIEW_DIRECTION``.
        """
        target = as_vector("target", target, 3)
        self.shift = as_vector("target", -target, 3)
        for node in (self.viewer, self.viewer["/Grid"], self.viewer["/Axes"]):
            node.set_transform(translation(self.shift))
        back = np.asarray(VIEW_DIRECTION) / np.linalg.norm(VIEW_DIRECTION)
        self.camera_position = as_vector(
            "camera_position", as_positive("distance", distance) * back, 3
        )
        place_camera(self.viewer, self.camera_position)

    def static_html(self) -> str:
        """A standalone HTML page of the scene, its animation and its legend.

        meshcat's page inlines its viewer's script and every drawing
        command: it plays with no server and fetches nothing. The legend is
        a strip under the view (never over the robots); the view is sized to
        the room left (meshcat sizes it to the whole window).
        """
        page = str(self.viewer.static_html())
        head, tail = page.rsplit("</body>", 1)
        return f"{head}{page_additions(self.title, self.legend)}</body>{tail}"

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

        As :func:`~robust_ctrl.visualization.page.embed_page` of
        :meth:`static_html`.
        """
        return embed_page(self.static_html(), height)
