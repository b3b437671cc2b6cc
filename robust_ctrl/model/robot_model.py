"""RobotModel: a Pinocchio model with its geometry, joint friction and rotors.

The one place where robust_ctrl meets a robot description. Friction lives in
Pinocchio's own fields: ``model.damping`` holds the viscous coefficients and
``model.friction`` the Coulomb ones (both read from a URDF's
``<dynamics damping friction>``), shape ``(nv,)``; ``model.armature`` holds
the reflected rotor inertia (``RobotModel.with_armature``), which Pinocchio's
CRBA and ABA add to the diagonal of M. Every load path refuses a model that
is not what it says (:mod:`robust_ctrl.model.checks`).

What a URDF has no field for rides beside the Pinocchio model and follows it
through every copy: static friction and the Stribeck velocity
(:meth:`RobotModel.with_stiction`) and the joints' motors
(:meth:`RobotModel.with_motor`).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, as_gain, check_type
from robust_ctrl.errors import (
    ConfigurationError,
    FolderGivenError,
    MissingFileError,
)
from robust_ctrl.model.checks import (
    check_model,
    dof_names,
    floating_roots,
    refuse_mimics,
)
from robust_ctrl.model.loading import (
    Armature,
    check_model_name,
    mesh_hint,
    names_list,
    reduced,
    scan_urdf,
    with_armature,
)
from robust_ctrl.model.motor import JointMotor


@dataclass
class RobotModel:
    """A Pinocchio model plus optional geometry, for one fixed-base robot.

    Attributes:
        model: Kinematics and dynamics; friction in ``damping``/``friction``,
            reflected rotor inertia in ``armature``.
        collision_model: Collision geometry, or None.
        visual_model: Visual geometry, or None.
        name: Human-readable name.
        static_friction: Static friction Fs per degree of freedom, shape
            (nv,), in N m; >= 0; the Coulomb level (no stiction) when None.
            :class:`~robust_ctrl.model.friction.JointFriction` checks
            Fs >= h.
        stribeck_velocity: Stribeck velocity vs, shape (nv,), in rad / s;
            >= 0 (0: no Stribeck curve); none when None.
        motor: The joints' motors; the paper's (ideal) when None.

    The order is Pinocchio's, ``(model, collision_model, visual_model)`` as
    returned by ``pin.buildModelsFromUrdf`` and taken by
    ``pin.visualize.MeshcatVisualizer``. A ``pinocchio.RobotWrapper`` (what
    ``example_robot_data.load`` returns) may stand for the three:
    ``RobotModel(wrapper)`` takes its model, collision and visual models.

    Raises:
        ArgumentTypeError: (a TypeError) If ``model`` is neither a
            ``pinocchio.Model`` nor a ``pinocchio.RobotWrapper``.
        ConfigurationError: (a ValueError) If a ``RobotWrapper`` is given
            with a ``collision_model`` or ``visual_model`` of its own.
        UnsupportedModelError: If the model has a floating base or mimic joints.
        InconsistentModelError: If a body, armature or effort limit is not
            physical, or a joint moves no inertia (see :func:`check_model`).
    """

    model: pin.Model
    collision_model: pin.GeometryModel | None = None
    visual_model: pin.GeometryModel | None = None
    name: str = ""
    static_friction: FloatArray | None = None
    stribeck_velocity: FloatArray | None = None
    motor: JointMotor | None = None

    def __post_init__(self) -> None:
        self.model, self.collision_model, self.visual_model = _unwrapped(
            self.model, self.collision_model, self.visual_model
        )
        check_model(self.model)
        if not self.name:
            self.name = self.model.name
        nv = int(self.model.nv)
        for field in ("static_friction", "stribeck_velocity"):
            value = getattr(self, field)
            if value is not None:
                setattr(self, field, as_gain(field, value, nv, allow_zero=True))
        if self.motor is not None:
            check_type("motor", self.motor, JointMotor, "JointMotor or None")
            if self.motor.nv != nv:
                raise ConfigurationError(
                    f"motor must have nv = {nv} entries, got {self.motor.nv}"
                )

    @classmethod
    def from_pinocchio(
        cls,
        model: pin.Model,
        collision_model: pin.GeometryModel | None = None,
        visual_model: pin.GeometryModel | None = None,
        name: str = "",
        *,
        locked_joints: Iterable[str] | None = None,
        fixed_base: bool = False,
        reference_configuration: ArrayLike | None = None,
        armature: Armature | None = None,
    ) -> RobotModel:
        """Build from Pinocchio models, locking joints and setting rotors first.

        What the other loaders do after parsing; the way to a fixed-base arm
        from a floating ``pin.Model``, which the constructor refuses.

        Args:
            model: Kinematics and dynamics, left unchanged; or a
                ``pinocchio.RobotWrapper``, whose collision and visual
                models come with it.
            collision_model: Collision geometry, or None.
            visual_model: Visual geometry, or None.
            name: Human-readable name; the model's own by default.
            locked_joints: Joints to remove (e.g. a gripper's), frozen at
                ``reference_configuration``; see :meth:`locked`.
            fixed_base: Also lock a floating root (free-flyer or planar joint
                attached to the world), so that the base stays where
                ``reference_configuration`` puts it (at the origin, upright,
                by default). Changes nothing on a fixed-base model.
            reference_configuration: Configuration of ``model`` (before
                locking), shape (nq,); the neutral one when None.
            armature: Reflected rotor inertia of the remaining degrees of
                freedom; see :meth:`with_armature`. None keeps the model's.

        Returns:
            The robot model.

        Raises:
            ArgumentTypeError: (a TypeError) If ``model`` is neither a
                ``pinocchio.Model`` nor a ``pinocchio.RobotWrapper``.
            ValueError: On an unknown joint name, a configuration of the wrong
                shape or not normalized, a bad armature, or geometry given
                beside a ``RobotWrapper``'s.
            UnsupportedModelError: See :func:`check_model`.
            InconsistentModelError: See :func:`check_model`.
        """
        model, collision_model, visual_model = _unwrapped(
            model, collision_model, visual_model
        )
        return cls._assemble(
            model,
            visual_model,
            collision_model,
            name,
            {},
            locked_joints,
            fixed_base,
            reference_configuration,
            armature,
        )

    @classmethod
    def _assemble(
        cls,
        model: pin.Model,
        visual_model: pin.GeometryModel | None,
        collision_model: pin.GeometryModel | None,
        name: str,
        mimics: Mapping[str, str],
        locked_joints: Iterable[str] | None,
        fixed_base: bool,
        reference_configuration: ArrayLike | None,
        armature: Armature | None,
    ) -> RobotModel:
        """Lock, then set the armature, then check (once, at the end)."""
        names = names_list("locked_joints", locked_joints or [])
        if fixed_base:
            names += [n for n in floating_roots(model) if n not in names]
        if names or reference_configuration is not None:
            model, visual_model, collision_model = reduced(
                model,
                visual_model,
                collision_model,
                names,
                reference_configuration,
                "locked_joints",
            )
        if armature is not None:
            model = with_armature(model, armature)
        refuse_mimics(model, mimics)
        return cls(model, collision_model, visual_model, name)

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        package_dirs: list[str] | None = None,
        locked_joints: Iterable[str] | None = None,
        fixed_base: bool = False,
        reference_configuration: ArrayLike | None = None,
        *,
        armature: Armature | None = None,
    ) -> RobotModel:
        """Load a URDF file with its visual and collision geometry.

        A joint of type ``floating`` or ``planar`` makes the model float;
        ``fixed_base=True`` locks it when it is the root.

        Args:
            path: URDF file.
            package_dirs: Folders searched for ``package://`` meshes.
            locked_joints: Joints to remove, frozen at
                ``reference_configuration`` (see :meth:`from_pinocchio`).
            fixed_base: Lock a floating root joint.
            reference_configuration: Configuration of the URDF's model, shape
                (nq,); neutral when None.
            armature: Reflected rotor inertia (a URDF has no field for it);
                see :meth:`with_armature`.

        Returns:
            The robot model.

        Raises:
            MissingFileError: (a FileNotFoundError) If ``path`` does not
                exist.
            FolderGivenError: (an IsADirectoryError) If ``path`` is a folder.
            ConfigurationError: (a ValueError) If the file is not a valid
                URDF (a ``package://`` mesh not found: the message names
                ``package_dirs``), or on the errors of :meth:`from_pinocchio`.
            UnsupportedModelError: If a moving joint has a ``<mimic>`` that
                is not locked, or see :func:`check_model`.
            InconsistentModelError: If a moving joint has a negative effort
                limit, or see :func:`check_model`.
        """
        check_type("path", path, (str, os.PathLike), "path (str or pathlib.Path)")
        urdf = Path(path)
        if urdf.is_dir():
            raise FolderGivenError(
                f"URDF path {str(urdf)!r} is a folder; pass the .urdf file in it"
            )
        if not urdf.is_file():
            raise MissingFileError(f"URDF path {str(urdf)!r} does not exist")
        try:
            text = urdf.read_text()
        except UnicodeDecodeError as error:
            raise ConfigurationError(
                f"URDF path {str(urdf)!r} is not a valid URDF: not text ({error})"
            ) from error
        mimics = scan_urdf(text, f"URDF path {str(urdf)!r}")
        try:
            model, collision, visual = pin.buildModelsFromUrdf(
                str(urdf), package_dirs or [str(urdf.parent)]
            )
        except (ValueError, RuntimeError) as error:
            detail = str(error)
            hint = mesh_hint(detail, package_dirs or [str(urdf.parent)])
            raise ConfigurationError(
                f"URDF path {str(urdf)!r} is not a valid URDF: "
                + (detail.rstrip(".") + hint if hint else detail)
            ) from error
        return cls._assemble(
            model,
            visual,
            collision,
            urdf.stem,
            mimics,
            locked_joints,
            fixed_base,
            reference_configuration,
            armature,
        )

    @classmethod
    def from_urdf_string(
        cls,
        xml: str,
        name: str = "",
        locked_joints: Iterable[str] | None = None,
        fixed_base: bool = False,
        reference_configuration: ArrayLike | None = None,
        *,
        armature: Armature | None = None,
    ) -> RobotModel:
        """Build from URDF text whose geometry uses primitive shapes only.

        Args:
            xml: The URDF document.
            name: Name of the robot; the URDF's own by default.
            locked_joints: See :meth:`from_urdf`.
            fixed_base: See :meth:`from_urdf`.
            reference_configuration: See :meth:`from_urdf`.
            armature: See :meth:`from_urdf`.

        Returns:
            The robot model.

        Raises:
            ValueError: If ``xml`` is not a valid URDF, or on the errors of
                :meth:`from_pinocchio`.
            UnsupportedModelError: As :meth:`from_urdf`.
            InconsistentModelError: As :meth:`from_urdf`.
        """
        mimics = scan_urdf(xml)
        try:
            model = pin.buildModelFromXML(xml)
            visual = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.VISUAL)
            collision = pin.buildGeomFromUrdfString(
                model, xml, pin.GeometryType.COLLISION
            )
        except (ValueError, RuntimeError) as error:
            raise ConfigurationError(f"xml is not a valid URDF: {error}") from error
        return cls._assemble(
            model,
            visual,
            collision,
            name,
            mimics,
            locked_joints,
            fixed_base,
            reference_configuration,
            armature,
        )

    @classmethod
    def from_example_robot_data(
        cls,
        name: str,
        locked_joints: Iterable[str] | None = None,
        fixed_base: bool = False,
        reference_configuration: ArrayLike | None = None,
        *,
        armature: Armature | None = None,
    ) -> RobotModel:
        """Load a robot shipped by ``example-robot-data`` (e.g. "ur5", "panda").

        The loader adds a free-flyer root to legged robots, humanoids and
        mobile arms ("solo12", "talos", "so100", ...); ``fixed_base=True``
        locks it at ``reference_configuration`` (the origin by default),
        which leaves the robot as its URDF loaded without a root joint. The
        loader's SRDF armature (Talos: rotor inertia times gear ratio
        squared) is kept. Panda's second finger mimics the first: load it
        with ``locked_joints=["panda_finger_joint1", "panda_finger_joint2"]``.

        Args:
            name: The loader's robot name.
            locked_joints: See :meth:`from_pinocchio`.
            fixed_base: See :meth:`from_pinocchio`.
            reference_configuration: Configuration of the loaded model (with
                its free-flyer, if any), shape (nq,); neutral when None (not
                the SRDF's posture).
            armature: See :meth:`with_armature`; None keeps the loader's.

        Returns:
            The robot model with its meshes.

        Raises:
            ValueError: If example-robot-data has no such robot, or on the
                errors of :meth:`from_pinocchio`.
            UnsupportedModelError: As :meth:`from_urdf`.
            InconsistentModelError: As :meth:`from_urdf`.

        Warns:
            ModelNameWarning: If the loaded model is another robot of the
                loader (its ``"ur3"`` loads the UR5).
        """
        from example_robot_data.robots_loader import load_full

        check_type("name", name, str, "robot name (str)")
        try:
            wrapper, _, description, _ = load_full(name)
        except (ValueError, KeyError, RuntimeError) as error:
            raise ConfigurationError(
                f"example-robot-data has no robot {name!r}: {error}"
            ) from error
        check_model_name(name, wrapper.model.name)
        described = Path(description)
        mimics = scan_urdf(described.read_text()) if described.suffix == ".urdf" else {}
        return cls._assemble(
            wrapper.model,
            wrapper.visual_model,
            wrapper.collision_model,
            name,
            mimics,
            locked_joints,
            fixed_base,
            reference_configuration,
            armature,
        )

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
    def armature(self) -> FloatArray:
        """Reflected rotor inertia, shape (nv,), in kg m^2 (kg for prismatic)."""
        return np.array(self.model.armature)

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
        return dof_names(self.model)

    def copy(self) -> RobotModel:
        """Deep copy of the dynamics; geometry is shared (it is not perturbed)."""
        return self._with_model(self.model.copy())

    def _with_model(
        self,
        model: pin.Model,
        collision_model: pin.GeometryModel | None = None,
        visual_model: pin.GeometryModel | None = None,
        kept: list[int] | None = None,
    ) -> RobotModel:
        """This robot on ``model``: its stiction and motors follow.

        Args:
            model: The new dynamics.
            collision_model: Its collision geometry; this robot's when None.
            visual_model: Its visual geometry; this robot's when None.
            kept: The degrees of freedom of this robot that ``model`` keeps,
                in order; all when None.
        """

        def part(values: FloatArray | None) -> FloatArray | None:
            if values is None:
                return None
            return values.copy() if kept is None else values[kept]

        motor = self.motor
        if motor is not None and kept is not None:
            assert motor.time_constant is not None
            assert motor.delay is not None and motor.resolution is not None
            motor = JointMotor(
                len(kept),
                motor.time_constant[kept],
                motor.delay[kept],
                motor.resolution[kept],
            )
        return RobotModel(
            model,
            self.collision_model if collision_model is None else collision_model,
            self.visual_model if visual_model is None else visual_model,
            self.name,
            part(self.static_friction),
            part(self.stribeck_velocity),
            motor,
        )

    def with_stiction(
        self, static: ArrayLike, stribeck_velocity: ArrayLike | None = None
    ) -> RobotModel:
        """A copy whose joints declare static friction and a Stribeck velocity.

        Args:
            static: Fs, a scalar or shape (nv,), in N m; >= the model's
                Coulomb level entry by entry.
            stribeck_velocity: vs, a scalar or shape (nv,), in rad / s;
                >= 0 (0: no Stribeck curve); the robot's when None.

        Returns:
            The robot with that stiction (a deep copy of the dynamics).

        Raises:
            ConfigurationError: On a wrong shape or a value that is negative,
                not finite, or (static) below the Coulomb level.
        """
        robot = self.copy()
        robot.static_friction = as_gain("static", static, self.nv, allow_zero=True)
        if stribeck_velocity is not None:
            robot.stribeck_velocity = as_gain(
                "stribeck_velocity", stribeck_velocity, self.nv, allow_zero=True
            )
        below = robot.static_friction < self.coulomb
        if np.any(below):
            index = int(np.flatnonzero(below)[0])
            raise ConfigurationError(
                f"static must be >= the Coulomb level in every entry, got "
                f"{robot.static_friction[index]} < {self.coulomb[index]} at "
                f"index {index} ({self.dof_names[index]})"
            )
        return robot

    def with_motor(self, motor: JointMotor | None) -> RobotModel:
        """A copy whose joints have ``motor`` (None: the paper's ideal motor)."""
        robot = self.copy()
        if motor is not None:
            check_type("motor", motor, JointMotor, "JointMotor or None")
            if motor.nv != self.nv:
                raise ConfigurationError(
                    f"motor must have nv = {self.nv} entries, got {motor.nv}"
                )
        robot.motor = motor
        return robot

    def with_armature(self, values: Armature) -> RobotModel:
        """A copy whose rotors have reflected inertia ``values``.

        The armature of a degree of freedom is the rotor inertia times the
        gear ratio squared, I_m N^2; Pinocchio's CRBA adds it to M's diagonal
        and ABA solves (M + diag(armature)) ddq = tau - C dq - G.

        Args:
            values: A scalar (every degree of freedom), shape (nv,), or a
                mapping from degree-of-freedom name (:attr:`dof_names`) to
                value, the others keeping theirs; kg m^2 (kg for prismatic
                joints); finite, >= 0.

        Returns:
            The robot with that armature (a deep copy of the dynamics, the
            geometry shared as by :meth:`copy`).

        Raises:
            ValueError: On a wrong shape, an unknown name (the valid ones are
                listed), or a value that is negative or not finite.
            InconsistentModelError: If a joint still moves no inertia.
        """
        return self._with_model(with_armature(self.model, values))

    def locked(
        self, joint_names: Iterable[str], configuration: ArrayLike | None = None
    ) -> RobotModel:
        """The robot with ``joint_names`` removed (``pin.buildReducedModel``).

        Each locked joint becomes a fixed one at its value in
        ``configuration``; the bodies it moved are carried by its parent
        (the total mass is unchanged), and the visual and collision
        geometry follow them. Limits, friction and armature of the other
        joints are kept.

        Args:
            joint_names: Joints to lock, e.g. a gripper's fingers.
            configuration: Configuration of this robot, shape (nq,); the
                neutral one when None.

        Returns:
            The reduced robot (new dynamics and geometry models).

        Raises:
            ValueError: On an unknown joint name (the valid ones are listed),
                or a configuration of the wrong shape or not normalized.
        """
        names = names_list("joint_names", joint_names)
        model, visual, collision = reduced(
            self.model,
            self.visual_model,
            self.collision_model,
            names,
            configuration,
            "joint_names",
        )
        names_before = self.dof_names
        kept = [names_before.index(n) for n in dof_names(model)]
        return self._with_model(model, collision, visual, kept)


def _unwrapped(
    model: pin.Model | pin.RobotWrapper,
    collision_model: pin.GeometryModel | None,
    visual_model: pin.GeometryModel | None,
) -> tuple[pin.Model, pin.GeometryModel | None, pin.GeometryModel | None]:
    """The three models a ``pin.Model`` or a ``pin.RobotWrapper`` stands for.

    Raises:
        ArgumentTypeError: If ``model`` is neither.
        ConfigurationError: If a wrapper comes with geometry of its own: which
            of the two was meant is not for the toolkit to guess.
    """
    if isinstance(model, pin.RobotWrapper):
        given = [
            name
            for name, value in (
                ("collision_model", collision_model),
                ("visual_model", visual_model),
            )
            if value is not None
        ]
        if given:
            raise ConfigurationError(
                f"{' and '.join(given)} cannot be given with a "
                "pinocchio.RobotWrapper, which carries its own (pass "
                "wrapper.model to use other geometry)"
            )
        return model.model, model.collision_model, model.visual_model
    check_type(
        "model",
        model,
        pin.Model,
        "pinocchio.Model or pinocchio.RobotWrapper",
        hint=" (load a URDF with RobotModel.from_urdf(path))",
    )
    return model, collision_model, visual_model
