"""Meshcat playback of simulation logs on any Pinocchio model with geometry.

Several runs share one scene side by side (e.g. SMC and the adaptive law as
two arms, or a translucent ghost following the reference); a scene records a
``meshcat.animation.Animation`` at the log's real timing and exports a
standalone HTML replay that plays with no server.
"""

from __future__ import annotations

import time
from pathlib import Path

import meshcat
import numpy as np
from meshcat.animation import Animation
from pinocchio.visualize import MeshcatVisualizer

from robust_ctrl._validation import FloatArray, as_positive, as_vector
from robust_ctrl.model import RobotModel
from robust_ctrl.simulation import SimulationLog

#: Frame rate of recorded animations, in frames per second.
DEFAULT_FPS = 30.0
#: RGBA of a reference ghost.
GHOST_COLOR = (0.2, 0.8, 0.3, 0.35)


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


class RobotScene:
    """One Meshcat scene holding one or more robots.

    Args:
        viewer: A connected ``meshcat.Visualizer`` (e.g. on a
            :class:`~robust_ctrl.visualization.meshcat_server.MeshcatServer`).
    """

    def __init__(self, viewer: meshcat.Visualizer) -> None:
        self.viewer = viewer
        self.robots: dict[str, MeshcatVisualizer] = {}

    def add(
        self,
        name: str,
        robot: RobotModel,
        color: tuple[float, float, float, float] | None = None,
        offset: FloatArray | None = None,
    ) -> None:
        """Add a robot under node ``name``.

        Args:
            name: Scene node (one per robot), e.g. "smc".
            robot: The robot; needs visual geometry.
            color: RGBA override of every visual, e.g. a translucent ghost.
            offset: Translation of this robot's base in the scene, shape (3,), m.

        Raises:
            ValueError: If the robot has no visual geometry or the name is used.
        """
        if robot.visual_model is None or robot.visual_model.ngeoms == 0:
            raise ValueError(f"robot {robot.name!r} has no visual geometry to show")
        if name in self.robots:
            raise ValueError(f"a robot named {name!r} is already in the scene")
        viz = MeshcatVisualizer(robot.model, robot.collision_model, robot.visual_model)
        viz.initViewer(viewer=self.viewer)
        viz.loadViewerModel(
            rootNodeName=name, visual_color=None if color is None else list(color)
        )
        if offset is not None:
            transform = np.eye(4)
            transform[:3, 3] = as_vector("offset", offset, 3)
            self.viewer[name].set_transform(transform)
        self.robots[name] = viz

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

        Args:
            t: Sample times, shape (T,), in s (shared by the trajectories).
            trajectories: Robot name -> configurations, shape (T, nq).
            rate: Playback speed (1 is real time); > 0.
            fps: Animation frame rate; > 0.

        Returns:
            The animation, also set on the viewer (paused at t = 0).
        """
        rows = self._frames(np.asarray(t, dtype=float), rate, fps)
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

    def look_at(self, target: FloatArray, distance: float = 2.5) -> None:
        """Point the default camera at ``target`` (3,), m, from ``distance`` m."""
        target = as_vector("target", target, 3)
        x, y, z = as_positive("distance", distance) * np.array([0.8, -0.45, 0.4])
        camera = self.viewer["/Cameras/default"]
        transform = np.eye(4)
        transform[:3, 3] = target
        camera.set_transform(transform)
        # the camera node is Y-up inside meshcat's Z-up scene
        camera["rotated/<object>"].set_property("position", [x, z, -y])

    def static_html(self) -> str:
        """A standalone HTML page of the scene and its animation (no server)."""
        return str(self.viewer.static_html())

    def save_html(self, path: str | Path) -> Path:
        """Write :meth:`static_html` to ``path`` and return it."""
        destination = Path(path)
        destination.write_text(self.static_html(), encoding="utf-8")
        return destination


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

    Args:
        viewer: Connected Meshcat visualizer.
        robot: The robot of every log.
        logs: Label -> log; one arm per label, ``spacing`` m apart along y.
        spacing: Distance between arms, in m.
        ghost: Also show a translucent arm following each run's reference.
        rate: Playback speed; > 0.
        fps: Animation frame rate; > 0.

    Returns:
        The scene, with the animation recorded.

    Raises:
        ValueError: If the logs are empty, of another model, or not sampled
            at the same times.
    """
    if not logs:
        raise ValueError("logs must hold at least one run")
    scene = RobotScene(viewer)
    trajectories: dict[str, FloatArray] = {}
    times: FloatArray | None = None
    for i, (label, log) in enumerate(logs.items()):
        t, q = trajectory_of(robot, log)
        if times is None:
            times = t
        elif t.shape != times.shape or not np.allclose(t, times):
            raise ValueError(f"log {label!r} is not sampled at the same times")
        offset = np.array([0.0, spacing * i, 0.0])
        scene.add(label, robot, offset=offset)
        trajectories[label] = q
        if ghost:
            scene.add(f"{label}_reference", robot, color=GHOST_COLOR, offset=offset)
            trajectories[f"{label}_reference"] = trajectory_of(robot, log, True)[1]
    assert times is not None
    scene.look_at(np.array([0.3, spacing * (len(logs) - 1) / 2, 0.4]))
    scene.animate(times, trajectories, rate, fps)
    return scene
