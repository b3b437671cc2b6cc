"""How a robot's visuals reach Meshcat: as triangles, a ghost's depth-biased.

Meshes are sent as binary triangles (the geometry Pinocchio loaded), not as
the mesh files: a Collada file's own materials override any colour (a ghost
stayed opaque, identical to its arm), and its text is several times the size
of the triangles (a two-arm UR5 replay with ghosts was 38 MB as Collada).
Each mesh is converted once per scene.

A ghost is translucent and its depth is biased behind the arm's (a polygon
offset) and never written: where ghost and arm coincide within the bias,
the arm wins every pixel, so they cannot z-fight (interleaved patches of
both colours); the ghost shows exactly where the arm leaves its reference.
Scaling the ghost up instead would move each link's far end off its true
place, by a different amount per link.
"""

from __future__ import annotations

from typing import Any

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from pinocchio.visualize import MeshcatVisualizer
from pinocchio.visualize.meshcat_visualizer import loadMesh

from robust_ctrl.visualization.colors import rgb_int

#: The ghost's depth bias behind its arm, in OpenGL polygon-offset factor
#: (times the surface's depth slope) and units (times the depth buffer's
#: resolution).
GHOST_DEPTH_BIAS = (2.0, 8.0)


class SceneVisualizer(MeshcatVisualizer):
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
            color=rgb_int(rgba),
            opacity=float(rgba[3]),
            transparent=True,
            depthWrite=False,
            polygonOffset=True,
            polygonOffsetFactor=factor,
            polygonOffsetUnits=units,
        )
        node = self.viewer[self.getViewerNodeName(geometry_object, geometry_type)]
        node.set_object(drawn, material)
