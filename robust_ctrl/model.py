"""RobotModel: a Pinocchio model with its geometry and joint friction.

The one place where robust_ctrl meets a robot description. Friction lives in
Pinocchio's own fields: ``model.damping`` holds the viscous coefficients and
``model.friction`` the Coulomb ones (both read from a URDF's
``<dynamics damping friction>``), shape ``(nv,)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from robust_ctrl._validation import FloatArray

#: Joint types a fixed-base arm controller cannot serve: they make the base
#: float, so joint torques alone do not actuate every degree of freedom.
UNSUPPORTED_JOINTS = ("JointModelFreeFlyer", "JointModelPlanar")


class UnsupportedModelError(ValueError):
    """The model has a feature the controllers do not handle (e.g. a free base)."""


def _check_supported(model: pin.Model) -> None:
    for joint_id in range(1, model.njoints):
        kind = model.joints[joint_id].shortname()
        name = model.names[joint_id]
        if kind in UNSUPPORTED_JOINTS:
            raise UnsupportedModelError(
                f"joint {name!r} is a {kind}: floating-base models are not "
                "supported (fixed-base arms only)"
            )
        if "Mimic" in kind:
            raise UnsupportedModelError(
                f"joint {name!r} is a {kind}: mimic joints are not supported"
            )
    for joint_id in range(1, model.njoints):
        if model.inertias[joint_id].mass < 0.0:
            raise ValueError(
                f"body of joint {model.names[joint_id]!r} has negative mass "
                f"{model.inertias[joint_id].mass}"
            )


@dataclass
class RobotModel:
    """A Pinocchio model plus optional geometry, for one fixed-base robot.

    Attributes:
        model: Kinematics and dynamics; friction in ``damping``/``friction``.
        visual_model: Visual geometry, or None.
        collision_model: Collision geometry, or None.
        name: Human-readable name.

    Raises:
        UnsupportedModelError: If the model has a floating base or mimic joints.
    """

    model: pin.Model
    visual_model: pin.GeometryModel | None = None
    collision_model: pin.GeometryModel | None = None
    name: str = ""

    def __post_init__(self) -> None:
        _check_supported(self.model)
        if not self.name:
            self.name = self.model.name

    @classmethod
    def from_urdf(
        cls, path: str | Path, package_dirs: list[str] | None = None
    ) -> RobotModel:
        """Load a URDF file with its visual and collision geometry.

        Args:
            path: URDF file.
            package_dirs: Folders searched for ``package://`` meshes.

        Returns:
            The robot model.

        Raises:
            FileNotFoundError: If ``path`` does not exist.
            ValueError: If the file is not a valid URDF.
        """
        urdf = Path(path)
        if not urdf.is_file():
            raise FileNotFoundError(f"urdf_path {str(urdf)!r} does not exist")
        try:
            model, collision, visual = pin.buildModelsFromUrdf(
                str(urdf), package_dirs or [str(urdf.parent)]
            )
        except (ValueError, RuntimeError) as error:
            raise ValueError(
                f"urdf_path {str(urdf)!r} is not a valid URDF: {error}"
            ) from error
        return cls(model, visual, collision, urdf.stem)

    @classmethod
    def from_urdf_string(cls, xml: str, name: str = "") -> RobotModel:
        """Build from URDF text whose geometry uses primitive shapes only.

        Args:
            xml: The URDF document.
            name: Name of the robot; the URDF's own by default.

        Returns:
            The robot model.

        Raises:
            ValueError: If ``xml`` is not a valid URDF.
        """
        try:
            model = pin.buildModelFromXML(xml)
            visual = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.VISUAL)
            collision = pin.buildGeomFromUrdfString(
                model, xml, pin.GeometryType.COLLISION
            )
        except (ValueError, RuntimeError) as error:
            raise ValueError(f"xml is not a valid URDF: {error}") from error
        return cls(model, visual, collision, name)

    @classmethod
    def from_example_robot_data(cls, name: str) -> RobotModel:
        """Load a robot shipped by ``example-robot-data`` (e.g. "ur5", "panda").

        Args:
            name: The loader's robot name.

        Returns:
            The robot model with its meshes.

        Raises:
            ValueError: If example-robot-data has no such robot.
        """
        import example_robot_data

        try:
            wrapper = example_robot_data.load(name)
        except (ValueError, KeyError, RuntimeError) as error:
            raise ValueError(
                f"example-robot-data has no robot {name!r}: {error}"
            ) from error
        return cls(wrapper.model, wrapper.visual_model, wrapper.collision_model, name)

    @property
    def nq(self) -> int:
        """Size of a configuration vector q."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Size of a velocity or torque vector."""
        return int(self.model.nv)

    @property
    def viscous(self) -> FloatArray:
        """Viscous friction coefficients, shape (nv,), in N m s / rad."""
        return np.array(self.model.damping)

    @property
    def coulomb(self) -> FloatArray:
        """Coulomb friction levels, shape (nv,), in N m."""
        return np.array(self.model.friction)

    @property
    def effort_limit(self) -> FloatArray:
        """Effort limits read from the description, shape (nv,), in N m."""
        return np.array(self.model.effortLimit)

    @property
    def joint_names(self) -> list[str]:
        """Names of the joints that carry degrees of freedom, in q order."""
        return [
            self.model.names[j]
            for j in range(1, self.model.njoints)
            if self.model.joints[j].nv > 0
        ]

    @property
    def dof_names(self) -> list[str]:
        """One name per degree of freedom, shape (nv,) (``joint:k`` for nv > 1)."""
        names = []
        for j in range(1, self.model.njoints):
            nv = self.model.joints[j].nv
            base = self.model.names[j]
            names += [base] if nv == 1 else [f"{base}:{k}" for k in range(nv)]
        return names

    def copy(self) -> RobotModel:
        """Deep copy of the dynamics; geometry is shared (it is not perturbed)."""
        return RobotModel(
            self.model.copy(), self.visual_model, self.collision_model, self.name
        )
