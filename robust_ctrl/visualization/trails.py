"""The tool's paths in a replay: thin tubes, the error magnified on request.

Trails are thin tubes of unlit colour (WebGL draws lines one pixel wide
whatever their width): the desired tool path, dashed and thicker, and the
actual one, solid, drawn at ``desired + m (actual - desired)`` for a
magnification ``m`` the legend states, so that a millimetre error can be
seen; where the two coincide the actual path shows between the dashes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.visualization.framing import translation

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


@dataclass(frozen=True, eq=False)
class Trail:
    """A path waiting to be drawn, once the robots' box is known.

    Attributes:
        points: The path, shape (T, 3), m, in the scene before its shift
            (the robot's base offset added); T <= :data:`TRAIL_POINTS`.
        color: 0xRRGGBB.
        thickness: Tube radius in :data:`TRAIL_RADIUS` times the diagonal of
            the robots' box; > 0.
        dashed: Drawn in dashes of :data:`TRAIL_DASH` times that diagonal.
    """

    points: FloatArray
    color: int
    thickness: float
    dashed: bool

    def draw(self, node: meshcat.Visualizer, diagonal: float) -> None:
        """Set the trail's tube on ``node``, for a box ``diagonal`` m across."""
        shape = tube(
            self.points,
            self.thickness * TRAIL_RADIUS * diagonal,
            TRAIL_DASH * diagonal if self.dashed else None,
        )
        node.set_object(shape, mg.MeshBasicMaterial(color=self.color))
        if isinstance(shape, mg.Sphere):
            node.set_transform(translation(self.points[0]))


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
    factor = as_magnification(factor)
    if desired.shape != actual.shape:
        raise ConfigurationError(
            f"desired and actual paths must have one shape, got {desired.shape} "
            f"and {actual.shape}"
        )
    return desired + factor * (actual - desired)


def as_magnification(factor: Any) -> float:
    """``factor`` as a float, checked to be a finite number >= 1.

    Raises:
        ConfigurationError: If it is not, naming ``magnification``.
    """
    if (
        isinstance(factor, bool)
        or not isinstance(factor, int | float | np.floating | np.integer)
        or not np.isfinite(factor)
        or factor < 1.0
    ):
        raise ConfigurationError(f"magnification must be a number >= 1, got {factor!r}")
    return float(factor)


def tube(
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
