"""Side-by-side replays of several runs of one robot, and their pages.

Several runs share one scene side by side (e.g. SMC and the adaptive law as
two arms), each arm in its own colour with a translucent ghost following its
reference, and the tool's desired and actual paths drawn as trails; the
legend names every run, the ghost and the trails. :func:`replay_runs` builds
the scene on a viewer; :func:`replay_page` and :func:`save_replay` make its
standalone page on a private server.
"""

from __future__ import annotations

import contextlib
import io
import re
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import meshcat
import numpy as np

from robust_ctrl._validation import FloatArray, as_positive
from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.outputs import atomic_write, check_output_file
from robust_ctrl.reference.frame_task import frame_positions
from robust_ctrl.visualization.colors import (
    ACTUAL_TRAIL_COLOR,
    DESIRED_TRAIL_COLOR,
    GHOST_COLOR,
    RUN_COLORS,
    css,
)
from robust_ctrl.visualization.framing import visual_bounds
from robust_ctrl.visualization.meshcat_server import MeshcatServer
from robust_ctrl.visualization.scene import DEFAULT_FPS, RobotScene
from robust_ctrl.visualization.trails import (
    DESIRED_TRAIL_THICKNESS,
    as_magnification,
    magnified,
    tool_frame,
)

#: Gap between neighbouring arms' reaches when the spacing is automatic, m.
ROW_GAP = 0.3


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
        tool: Frame whose path the trails draw; None:
            :func:`~robust_ctrl.visualization.trails.tool_frame`.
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
    magnification = as_magnification(magnification)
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
        scene.legend.append(("arm", css(color), label))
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
                css(GHOST_COLOR),
                "reference q_d (ghost: seen where an arm leaves it)",
            )
        )
    if trails:
        scene.legend.append(
            ("dashed", css(DESIRED_TRAIL_COLOR), f"desired path of {tool}")
        )
        error = "" if magnification == 1.0 else f", error ×{magnification:g}"
        scene.legend.append(
            ("path", css(ACTUAL_TRAIL_COLOR), f"actual path of {tool}{error}")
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
