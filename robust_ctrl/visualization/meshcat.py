"""Meshcat playback of simulation logs on any Pinocchio model with geometry.

Several runs share one scene side by side (e.g. SMC and the adaptive law as
two arms), each arm in its own colour with a translucent ghost following its
reference, and the tool's desired and actual paths drawn as trails. A scene
records a ``meshcat.animation.Animation`` at the log's real timing, shows its
first frame before Play, frames every robot in the camera, labels each arm
with the name the caller gives it, carries a legend, and exports a
standalone HTML replay that plays with no server and fetches nothing
(:meth:`RobotScene.save_html <robust_ctrl.visualization.scene.RobotScene.save_html>`,
:meth:`RobotScene.embed <robust_ctrl.visualization.scene.RobotScene.embed>`,
or in one call :func:`~robust_ctrl.visualization.replay.save_replay` and
:func:`~robust_ctrl.visualization.replay.replay_page`).

This module hands on the public names of the modules that make a replay,
one concept each, where each states the choices that make a replay read:

* :mod:`.scene`: the scene of robots, its animation and its page;
* :mod:`.robot_visuals`: meshes sent as triangles, the ghost's depth bias;
* :mod:`.framing`: the camera, the bounding box it frames, the floor;
* :mod:`.labels`: the name boards over the arms;
* :mod:`.trails`: the tool's paths, the error's magnification;
* :mod:`.page`: the standalone page's legend, its notebook embedding;
* :mod:`.colors`: the arms', the ghost's and the paths' colours;
* :mod:`.replay`: several runs side by side, and their page.
"""

from robust_ctrl.visualization.colors import (
    ACTUAL_TRAIL_COLOR,
    DESIRED_TRAIL_COLOR,
    GHOST_COLOR,
    RUN_COLORS,
)
from robust_ctrl.visualization.framing import (
    BOUNDS_SAMPLES,
    CAMERA_CLIP,
    CAMERA_FOV,
    DEFAULT_ASPECT,
    FLOOR_COLOR,
    FLOOR_MARGIN,
    FLOOR_THICKNESS,
    FRAMING_MARGIN,
    VIEW_DIRECTION,
    visual_bounds,
)
from robust_ctrl.visualization.labels import (
    LABEL_CLEARANCE,
    LABEL_FONT_PX,
    LABEL_IMAGE,
    LABEL_ROOM,
)
from robust_ctrl.visualization.page import BACKGROUND, LEGEND_ID, embed_page
from robust_ctrl.visualization.replay import (
    ROW_GAP,
    replay_page,
    replay_runs,
    save_replay,
    trajectory_of,
)
from robust_ctrl.visualization.robot_visuals import GHOST_DEPTH_BIAS
from robust_ctrl.visualization.scene import DEFAULT_FPS, RobotScene
from robust_ctrl.visualization.trails import (
    DESIRED_TRAIL_THICKNESS,
    TRAIL_DASH,
    TRAIL_POINTS,
    TRAIL_RADIUS,
    magnified,
    tool_frame,
)

__all__ = [
    "ACTUAL_TRAIL_COLOR",
    "BACKGROUND",
    "BOUNDS_SAMPLES",
    "CAMERA_CLIP",
    "CAMERA_FOV",
    "DEFAULT_ASPECT",
    "DEFAULT_FPS",
    "DESIRED_TRAIL_COLOR",
    "DESIRED_TRAIL_THICKNESS",
    "FLOOR_COLOR",
    "FLOOR_MARGIN",
    "FLOOR_THICKNESS",
    "FRAMING_MARGIN",
    "GHOST_COLOR",
    "GHOST_DEPTH_BIAS",
    "LABEL_CLEARANCE",
    "LABEL_FONT_PX",
    "LABEL_IMAGE",
    "LABEL_ROOM",
    "LEGEND_ID",
    "ROW_GAP",
    "RUN_COLORS",
    "TRAIL_DASH",
    "TRAIL_POINTS",
    "TRAIL_RADIUS",
    "VIEW_DIRECTION",
    "RobotScene",
    "embed_page",
    "magnified",
    "replay_page",
    "replay_runs",
    "save_replay",
    "tool_frame",
    "trajectory_of",
    "visual_bounds",
]
