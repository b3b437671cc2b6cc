"""The camera of a replay: the box of all it shows, the view of it, the floor.

The camera has a 30 degree vertical field of view (meshcat's own is 75: two
arms in the same pose at the two sides of the view looked different), and
is placed from the bounding box of every robot, label and trail over the
whole replay. Its orbit controls target the scene's origin whatever the
camera node's transform (meshcat 0.3.2), so
:meth:`~robust_ctrl.visualization.scene.RobotScene.frame` moves the scene to
put that box there, and lays a floor under the lowest point reached
(meshcat's grid, 20 m wide at the base height, is hidden: seen from above
the robots it was drawn through whatever dipped below it).
"""

from __future__ import annotations

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin

from robust_ctrl._validation import FloatArray
from robust_ctrl.errors import ConfigurationError

#: Vertical field of view of the camera, in degrees.
CAMERA_FOV = 30.0
#: Near and far clipping distances of the camera, m (meshcat's near, 0.01 m,
#: wastes the depth buffer's resolution on the first centimetres).
CAMERA_CLIP = (0.05, 100.0)
#: Narrowest width / height the framing keeps everything in view for.
DEFAULT_ASPECT = 4.0 / 3.0
#: Direction from the scene towards the camera: front (+x), a little to the
#: left of the row of robots (-y), above (+z); normalised where used.
VIEW_DIRECTION = (1.0, -0.35, 0.75)
#: Distance factor over the tightest framing (room around the robots).
FRAMING_MARGIN = 1.08
#: Configurations sampled per trajectory for the bounding box.
BOUNDS_SAMPLES = 200
#: RGB of the floor, and its margin around the robots' footprint, in m.
FLOOR_COLOR = 0xD8D8D8
FLOOR_MARGIN = 0.4
#: Thickness of the floor board, m (its top is the floor).
FLOOR_THICKNESS = 0.01


def translation(offset: FloatArray) -> FloatArray:
    """The homogeneous transform, shape (4, 4), of a translation (3,), m."""
    transform = np.eye(4)
    transform[:3, 3] = offset
    return transform


def camera_axes(direction: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Unit (towards camera, right, up) of a camera looking along -direction."""
    back = direction / np.linalg.norm(direction)
    right = np.cross(-back, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return back, right, np.cross(right, -back)


def box_corners(lo: FloatArray, hi: FloatArray) -> FloatArray:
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
        local.append(box_corners(box.min_, box.max_))
    points = []
    for row in rows:
        pin.forwardKinematics(model, data, q[row])
        pin.updateGeometryPlacements(model, data, visual_model, geometry_data)
        for corners, placement in zip(local, geometry_data.oMg, strict=True):
            points.append(corners @ placement.rotation.T + placement.translation)
    cloud = np.concatenate(points)
    return np.array([cloud.min(axis=0), cloud.max(axis=0)])


def set_lens(viewer: meshcat.Visualizer) -> None:
    """Give the viewer's camera :data:`CAMERA_FOV` and :data:`CAMERA_CLIP`."""
    camera = viewer["/Cameras/default/rotated/<object>"]
    camera.set_property("fov", CAMERA_FOV)
    camera.set_property("near", CAMERA_CLIP[0])
    camera.set_property("far", CAMERA_CLIP[1])


def view_centre(
    points: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    axes: tuple[FloatArray, FloatArray, FloatArray],
) -> FloatArray:
    """The point, shape (3,), m, whose view centres ``points`` (N, 3) on screen.

    Args:
        points: What must be seen, shape (N, 3), m.
        lo: Low corner of their box, shape (3,), m.
        hi: High corner of their box, shape (3,), m.
        axes: The camera's (towards camera, right, up), as :func:`camera_axes`.

    Returns:
        The box's centre moved to the middle of the points' extent across
        the view.
    """
    _, right, up = axes
    centre = (lo + hi) / 2
    across = [(points - centre) @ axis for axis in (right, up)]
    return centre + sum(
        axis * (extent.min() + extent.max()) / 2
        for axis, extent in zip((right, up), across, strict=True)
    )


def camera_distance(
    relative: FloatArray,
    axes: tuple[FloatArray, FloatArray, FloatArray],
    aspect: float,
) -> float:
    """Distance from the origin at which ``relative`` (N, 3) is all in view.

    The smallest at which every point lies inside a view of
    :data:`CAMERA_FOV` vertical and width / height ``aspect``, seen along
    the camera's back axis towards the origin, times :data:`FRAMING_MARGIN`.

    Args:
        relative: What must be seen, shape (N, 3), m, about the origin.
        axes: The camera's (towards camera, right, up), as :func:`camera_axes`.
        aspect: Narrowest width / height of the view; > 0.

    Returns:
        The distance, m.
    """
    back, right, up = axes
    half_v = np.tan(np.radians(CAMERA_FOV) / 2)
    depth = relative @ back
    return float(
        FRAMING_MARGIN
        * max(
            np.max(depth + np.abs(relative @ right) / (aspect * half_v)),
            np.max(depth + np.abs(relative @ up) / half_v),
        )
    )


def place_camera(viewer: meshcat.Visualizer, position: FloatArray) -> None:
    """Put the viewer's camera at ``position`` (3,), m, in the viewer's frame."""
    viewer["/Cameras/default"].set_transform(np.eye(4))
    x, y, z = position
    # the camera node is Y-up inside meshcat's Z-up scene
    viewer["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])


def lay_floor(viewer: meshcat.Visualizer, lo: FloatArray, hi: FloatArray) -> float:
    """A floor board whose top is the lowest point of the box [lo, hi].

    Meshcat's grid and axes, at the scene's origin, are hidden: the floor
    shows the ground, and the axes would stand across the robots.

    Args:
        viewer: The scene's viewer.
        lo: Low corner of the box, shape (3,), m, in the scene.
        hi: High corner of the box, shape (3,), m, in the scene.

    Returns:
        The floor's height, m, in the scene (before any shift of it).
    """
    for helper in ("/Grid", "/Axes"):
        viewer[helper].set_property("visible", False)
    size = hi[:2] - lo[:2] + 2 * FLOOR_MARGIN
    board = mg.Box([size[0], size[1], FLOOR_THICKNESS])
    node = viewer["floor"]
    node.set_object(board, mg.MeshLambertMaterial(color=FLOOR_COLOR))
    centre = np.array([*(lo[:2] + hi[:2]) / 2, lo[2] - FLOOR_THICKNESS / 2])
    node.set_transform(translation(centre))
    return lo[2]
