"""RobotModel: a Pinocchio model with its geometry, joint friction and rotors.

The one place where robust_ctrl meets a robot description. Friction lives in
Pinocchio's own fields: ``model.damping`` holds the viscous coefficients and
``model.friction`` the Coulomb ones (both read from a URDF's
``<dynamics damping friction>``), shape ``(nv,)``; ``model.armature`` holds
the reflected rotor inertia (``RobotModel.with_armature``), which Pinocchio's
CRBA and ABA add to the diagonal of M.

Every load path (the constructor, :meth:`RobotModel.from_pinocchio`,
:meth:`~RobotModel.from_urdf`, :meth:`~RobotModel.from_urdf_string`,
:meth:`~RobotModel.from_example_robot_data`) refuses a model that is not what
it says, naming the joint:

* a floating (free-flyer or planar) joint, or a mimic joint, is a feature the
  fixed-base controllers do not serve: :class:`UnsupportedModelError`, with the
  way out (``fixed_base=True``, ``locked_joints=[...]``) in the message;
* numbers no rigid body can have are an :class:`InconsistentModelError`:

  - a negative (or non-finite) mass;
  - a body with mass whose rotational inertia about its centre of mass is not
    positive definite (a point mass or an infinitely thin rod), or whose
    principal moments break the triangle inequality (each at most the sum of
    the other two, up to :data:`TRIANGLE_TOLERANCE`);
  - a body without mass that has rotational inertia (I = integral of r^2 dm
    is zero when the mass is);
  - a joint that moves no inertia: the bodies it carries have no mass (hence,
    by the rule above, no rotational inertia) and its rotor has no armature,
    so M is singular. Positive armature moves the rotor: that joint is fine;
  - a negative or non-finite armature, or a negative (or NaN) effort limit
    (0 stays "unknown": the rest of the package treats it as unlimited).

  With positive definite bodies wherever there is mass and every joint moving
  some mass or rotor, M(q) is positive definite at every configuration (the
  kinetic energy vanishes only when every joint velocity does), except in a
  case the checks do not look for: two joints with the same motion (e.g.
  coaxial revolute joints) separated only by massless bodies.

Pinocchio stores a rotational inertia as a ``Symmetric3``, so symmetry holds
by construction and is not checked again.
"""

from __future__ import annotations

import os
import re
import warnings
import xml.etree.ElementTree as ElementTree
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, as_vector, check_type, floats
from robust_ctrl.errors import (
    ConfigurationError,
    FolderGivenError,
    InconsistentModelError,
    MissingFileError,
    ModelNameWarning,
    UnsupportedModelError,
)

#: Joint types a fixed-base arm controller cannot serve: they make the base
#: float, so joint torques alone do not actuate every degree of freedom.
UNSUPPORTED_JOINTS = ("JointModelFreeFlyer", "JointModelPlanar")

#: A body with mass must have its smallest principal moment above this
#: fraction of its largest: ``eigvalsh`` is accurate to about 1e-16 of the
#: largest moment, and no real link is 1e12 times thinner than it is long.
INERTIA_TOLERANCE = 1e-12

#: Slack of the triangle inequality of principal moments, as a fraction of
#: their sum. A thin disk (I_z = I_x + I_y exactly) written with six
#: significant digits, as ``%g`` prints it, is off by about 1e-6.
TRIANGLE_TOLERANCE = 1e-5

#: Armature per degree of freedom: a scalar (all), shape (nv,), or a mapping
#: from degree-of-freedom name (``RobotModel.dof_names``) to value.
Armature = ArrayLike | Mapping[str, float]


def _dof_names(model: pin.Model) -> list[str]:
    names = []
    for j in range(1, model.njoints):
        nv = model.joints[j].nv
        base = model.names[j]
        names += [base] if nv == 1 else [f"{base}:{k}" for k in range(nv)]
    return names


def _dof_joint(model: pin.Model, dof: int) -> str:
    """Name of the joint that degree of freedom ``dof`` belongs to."""
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.idx_v <= dof < joint.idx_v + joint.nv:
            return str(model.names[j])
    raise IndexError(dof)  # pragma: no cover - dof < nv always has a joint


def _body_of(model: pin.Model, joint_id: int) -> str:
    """'body of joint 'j' (link 'l')': how an error names a body."""
    links = [
        f.name
        for f in model.frames
        if f.type == pin.FrameType.BODY and f.parentJoint == joint_id
    ]
    link = f" (link {links[0]!r})" if links else ""
    return f"body of joint {model.names[joint_id]!r}{link}"


def _check_supported(model: pin.Model) -> None:
    for joint_id in range(1, model.njoints):
        kind = model.joints[joint_id].shortname()
        name = model.names[joint_id]
        if kind in UNSUPPORTED_JOINTS:
            raise UnsupportedModelError(
                f"joint {name!r} is a {kind}: floating-base models are not "
                "supported (fixed-base arms only). To control the arm on a "
                "fixed base, load it with fixed_base=True (locks a floating "
                f"root) or locked_joints=[{name!r}] in RobotModel.from_urdf, "
                "from_urdf_string, from_example_robot_data or from_pinocchio; "
                "the joint is frozen at reference_configuration (neutral: the "
                "origin by default)"
            )
        if "Mimic" in kind:
            raise UnsupportedModelError(
                f"joint {name!r} is a {kind}: mimic joints are not supported; "
                "lock it and the joint it mimics (locked_joints=[...])"
            )


def _check_inertias(model: pin.Model) -> None:
    for joint_id in range(1, model.njoints):
        body = model.inertias[joint_id]
        mass = float(body.mass)
        inertia = np.asarray(body.inertia, dtype=float)
        what = _body_of(model, joint_id)
        if not (
            np.isfinite(mass)
            and np.all(np.isfinite(body.lever))
            and np.all(np.isfinite(inertia))
        ):
            raise InconsistentModelError(
                f"{what} has a non-finite mass, centre of mass or inertia"
            )
        if mass < 0.0:
            raise InconsistentModelError(f"{what} has negative mass {mass}")
        moments = np.linalg.eigvalsh(inertia)  # ascending
        if mass == 0.0:
            if np.any(inertia != 0.0):
                raise InconsistentModelError(
                    f"{what} has no mass but rotational inertia with principal "
                    f"moments {moments} kg m^2: a body without mass has none "
                    "(give it its mass, or zero inertia)"
                )
            continue
        if moments[0] <= INERTIA_TOLERANCE * moments[2]:
            raise InconsistentModelError(
                f"{what} has mass {mass} kg but a rotational inertia that is "
                f"not positive definite (principal moments {moments} kg m^2)"
            )
        if moments[2] > moments[0] + moments[1] + TRIANGLE_TOLERANCE * moments.sum():
            raise InconsistentModelError(
                f"{what} has principal moments {moments} kg m^2 that break the "
                "triangle inequality (each must be at most the sum of the "
                "other two)"
            )


def _check_moves_inertia(model: pin.Model) -> None:
    # joints are numbered parents first: accumulate from the leaves
    carried = np.zeros(model.njoints)
    for j in range(model.njoints - 1, 0, -1):
        body = model.inertias[j]
        carried[j] += float(body.mass) + float(np.trace(body.inertia))
        carried[model.parents[j]] += carried[j]
    armature = np.asarray(model.armature, dtype=float)
    for j in range(1, model.njoints):
        joint = model.joints[j]
        rotor = armature[joint.idx_v : joint.idx_v + joint.nv]
        if joint.nv > 0 and carried[j] == 0.0 and np.any(rotor <= 0.0):
            raise InconsistentModelError(
                f"joint {model.names[j]!r} moves no inertia: the bodies it "
                "carries have no mass and its armature is 0, so M is singular "
                "(give the bodies their mass, the rotor its armature with "
                "with_armature or armature=, or lock the joint)"
            )


def _check_actuators(model: pin.Model) -> None:
    names = _dof_names(model)
    armature = np.asarray(model.armature, dtype=float)
    for i in np.flatnonzero(~np.isfinite(armature) | (armature < 0.0)):
        raise InconsistentModelError(
            f"joint {_dof_joint(model, int(i))!r} has armature {armature[i]} "
            f"on {names[i]!r}; it must be finite and >= 0"
        )
    effort = np.asarray(model.effortLimit, dtype=float)
    for i in np.flatnonzero(np.isnan(effort) | (effort < 0.0)):
        raise InconsistentModelError(
            f"joint {_dof_joint(model, int(i))!r} has effort limit {effort[i]} "
            f"on {names[i]!r}; a limit is a magnitude >= 0 (0: unknown)"
        )


def check_model(model: pin.Model) -> None:
    """Refuse a model the controllers cannot serve or no robot can have.

    Args:
        model: The Pinocchio model.

    Raises:
        UnsupportedModelError: On a floating or mimic joint (names it).
        InconsistentModelError: On a body, armature or effort limit no robot
            can have, or a joint that moves no inertia (names it; see the
            module docstring for the rules).
    """
    _check_supported(model)
    _check_inertias(model)
    _check_actuators(model)
    _check_moves_inertia(model)


def _scan_urdf(xml: str, source: str = "xml") -> dict[str, str]:
    """What Pinocchio's URDF parser does not say: mimic joints, effort signs.

    Also refuses a document that is not XML or not a ``<robot>`` before
    Pinocchio's parser sees it: urdfdom prints its own lines to stderr for
    those, beside the error it raises.

    Args:
        xml: The URDF document.
        source: What ``xml`` is, for the message (e.g. "URDF path 'a.urdf'").

    Returns:
        The moving joints that mimic another, as ``{joint: mimicked joint}``
        (Pinocchio loads them as independent joints).

    Raises:
        ConfigurationError: If ``xml`` does not parse as XML or its root
            element is not ``<robot>``.
        InconsistentModelError: If a moving joint has a negative effort
            limit (Pinocchio refuses it without naming the joint).
    """
    try:
        root = ElementTree.fromstring(xml)
    except ElementTree.ParseError as error:
        raise ConfigurationError(
            f"{source} is not a valid URDF: not XML ({error})"
        ) from error
    if root.tag.rpartition("}")[2] != "robot":  # a default xmlns prefixes tags
        raise ConfigurationError(
            f"{source} is not a valid URDF: its root element is <{root.tag}>, "
            "not <robot>"
        )
    mimics = {}
    for joint in root.iter("joint"):
        name = joint.get("name", "")
        if joint.get("type") in (None, "fixed"):
            continue  # a fixed joint (or a transmission's reference) moves nothing
        limit = joint.find("limit")
        effort = None if limit is None else limit.get("effort")
        try:
            negative = effort is not None and float(effort) < 0.0
        except ValueError:
            negative = False  # not a number: Pinocchio's parser refuses it
        if negative:
            raise InconsistentModelError(
                f"joint {name!r} has a negative effort limit {effort} in the "
                "URDF; a limit is a magnitude >= 0 (0: unknown)"
            )
        mimic = joint.find("mimic")
        if mimic is not None:
            mimics[name] = mimic.get("joint", "")
    return mimics


def _refuse_mimics(model: pin.Model, mimics: Mapping[str, str]) -> None:
    moving = {
        name: leader
        for name, leader in mimics.items()
        if model.existJointName(name) and model.joints[model.getJointId(name)].nv
    }
    if moving:
        pairs = ", ".join(f"{n!r} mimics {leader!r}" for n, leader in moving.items())
        lock = list(dict.fromkeys(j for pair in moving.items() for j in pair[::-1]))
        raise UnsupportedModelError(
            f"mimic joints in the URDF ({pairs}) are loaded by Pinocchio as "
            "independent joints, so the model would not be what the URDF "
            f"says: mimic joints are not supported; lock them "
            f"(locked_joints={lock})"
        )


def _names_list(argument: str, joint_names: Iterable[str]) -> list[str]:
    if isinstance(joint_names, str):
        raise ConfigurationError(
            f"{argument} must be a list of joint names, got the string {joint_names!r}"
        )
    check_type(argument, joint_names, Iterable, "list of joint names")
    return list(dict.fromkeys(joint_names))


def _reduced(
    model: pin.Model,
    visual_model: pin.GeometryModel | None,
    collision_model: pin.GeometryModel | None,
    joint_names: list[str],
    configuration: ArrayLike | None,
    argument: str,
) -> tuple[pin.Model, pin.GeometryModel | None, pin.GeometryModel | None]:
    """The model and geometry with ``joint_names`` locked (not checked)."""
    valid = [model.names[j] for j in range(1, model.njoints)]
    for name in joint_names:
        if name not in valid:
            raise ConfigurationError(
                f"{argument}: joint {name!r} does not exist; joints are {valid}"
            )
    if configuration is None:
        q = pin.neutral(model)
    else:
        name = (
            "configuration" if argument == "joint_names" else "reference_configuration"
        )
        q = as_vector(name, configuration, model.nq)
        if not pin.isNormalized(model, q, 1e-9):
            raise ConfigurationError(
                f"{name} is not normalized (a quaternion or a unit complex of a "
                "joint does not have norm 1)"
            )
    ids = sorted(model.getJointId(name) for name in joint_names)
    geometry = [g for g in (visual_model, collision_model) if g is not None]
    renamed = _unshared_frame_names(model)
    try:
        if not geometry:
            reduced, geoms = pin.buildReducedModel(renamed, ids, q), []
        else:
            reduced, geoms = pin.buildReducedModel(renamed, geometry, ids, q)
    except (ValueError, RuntimeError) as error:
        raise ConfigurationError(
            f"Pinocchio's reduced-model builder (pin.buildReducedModel) could "
            f"not lock joints {joint_names} of this model: {error}"
        ) from error
    _restore_frame_names(reduced)
    geoms = list(geoms)
    visual = geoms.pop(0) if visual_model is not None else None
    collision = geoms.pop(0) if collision_model is not None else None
    return reduced, visual, collision


#: Appended to a non-joint frame's name while a model is reduced (see
#: :func:`_unshared_frame_names`); no URDF name contains it.
_SHARED_NAME_MARK = "#robust_ctrl:shared-name"


def _unshared_frame_names(model: pin.Model) -> pin.Model:
    """A copy in which no link or fixed frame has the name of a joint.

    Pinocchio 4.1's ``buildReducedModel`` finds a locked joint's frame by
    name alone and refuses a model in which a link shares it ("Several
    frames match the filter"), as URDFs often do (a joint ``base`` moving
    a link ``base``). The other frames get a mark for the reduction, which
    :func:`_restore_frame_names` removes; geometry refers to frames by
    index, so it is unaffected.
    """
    joints = {model.names[j] for j in range(1, model.njoints)}
    copy = model.copy()
    for index, frame in enumerate(copy.frames):
        if frame.type != pin.FrameType.JOINT and frame.name in joints:
            frame.name += _SHARED_NAME_MARK
            copy.frames[index] = frame
    return copy


def _restore_frame_names(model: pin.Model) -> None:
    """Remove the marks of :func:`_unshared_frame_names`, in place."""
    for index, frame in enumerate(model.frames):
        if frame.name.endswith(_SHARED_NAME_MARK):
            frame.name = frame.name.removesuffix(_SHARED_NAME_MARK)
            model.frames[index] = frame


#: How Pinocchio names a ``package://`` mesh it could not find.
_MISSING_PACKAGE_MESH = re.compile(r"package://([^/\s]+)\S*")


def _mesh_hint(message: str, searched: list[str]) -> str:
    """What to do about a ``package://`` mesh Pinocchio could not find ('' if none)."""
    found = _MISSING_PACKAGE_MESH.search(message)
    if found is None or "could not be found" not in message:
        return ""
    package = found.group(1)
    return (
        f": the mesh {found.group(0)!r} is looked up as <folder>/{package}/... in "
        f"each folder of package_dirs (searched: {searched}); pass the folder "
        f"that holds the package {package!r} as package_dirs=[DIR] "
        "(--package-dir DIR)"
    )


def _with_armature(model: pin.Model, values: Armature) -> pin.Model:
    """A copy of ``model`` with ``armature`` set (the result is not checked)."""
    names = _dof_names(model)
    nv = model.nv
    if isinstance(values, Mapping):
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ConfigurationError(
                f"armature: joint {unknown[0]!r} does not exist; degrees of "
                f"freedom are {names}"
            )
        armature = np.array(model.armature, dtype=float)
        for name, value in values.items():
            armature[names.index(name)] = float(value)
    else:
        armature = floats("armature", values, f"a scalar or shape ({nv},)")
        if armature.shape == ():
            armature = np.full(nv, float(armature))
        if armature.shape != (nv,):
            raise ConfigurationError(
                f"armature must be a scalar, shape ({nv},) or a mapping from "
                f"degree-of-freedom name, got shape {armature.shape}"
            )
    bad = np.flatnonzero(~np.isfinite(armature) | (armature < 0.0))
    if bad.size:
        raise ConfigurationError(
            f"armature must be finite and >= 0, got {armature[bad[0]]} for "
            f"{names[bad[0]]!r}"
        )
    copy = model.copy()
    copy.armature = armature
    return copy


def _key(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def _check_model_name(asked: str, loaded: str) -> None:
    """Warn when example-robot-data's ``asked`` key loads another of its robots.

    Model names differ from keys in harmless ways (``"z1"`` loads
    ``"z1_description"``, ``"ur5_gripper"`` ``"ur5"``); the loaded name
    counts as another robot when it is itself a different key of the
    loader that ``asked`` does not start with (``"ur3"`` loads ``"ur5"``).

    Warns:
        ModelNameWarning: Naming both.
    """
    from example_robot_data.robots_loader import ROBOTS

    others = [k for k in ROBOTS if _key(k) == _key(loaded) and k != asked]
    if others and not _key(asked).startswith(_key(loaded)):
        warnings.warn(
            f"example-robot-data's {asked!r} loaded a model named {loaded!r}, "
            f"which is its {others[0]!r} robot: check its links and masses "
            "before trusting results for the robot asked for",
            ModelNameWarning,
            stacklevel=3,
        )


def _floating_roots(model: pin.Model) -> list[str]:
    return [
        model.names[j]
        for j in range(1, model.njoints)
        if model.parents[j] == 0 and model.joints[j].shortname() in UNSUPPORTED_JOINTS
    ]


@dataclass
class RobotModel:
    """A Pinocchio model plus optional geometry, for one fixed-base robot.

    Attributes:
        model: Kinematics and dynamics; friction in ``damping``/``friction``,
            reflected rotor inertia in ``armature``.
        collision_model: Collision geometry, or None.
        visual_model: Visual geometry, or None.
        name: Human-readable name.

    The order is Pinocchio's, ``(model, collision_model, visual_model)`` as
    returned by ``pin.buildModelsFromUrdf`` and taken by
    ``pin.visualize.MeshcatVisualizer``.

    Raises:
        UnsupportedModelError: If the model has a floating base or mimic joints.
        InconsistentModelError: If a body, armature or effort limit is not
            physical, or a joint moves no inertia (see :func:`check_model`).
    """

    model: pin.Model
    collision_model: pin.GeometryModel | None = None
    visual_model: pin.GeometryModel | None = None
    name: str = ""

    def __post_init__(self) -> None:
        check_type(
            "model",
            self.model,
            pin.Model,
            "pinocchio.Model",
            hint=" (load a URDF with RobotModel.from_urdf(path))",
        )
        check_model(self.model)
        if not self.name:
            self.name = self.model.name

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
            model: Kinematics and dynamics; left unchanged.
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
            ValueError: On an unknown joint name, a configuration of the wrong
                shape or not normalized, or a bad armature.
            UnsupportedModelError: See :func:`check_model`.
            InconsistentModelError: See :func:`check_model`.
        """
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
        names = _names_list("locked_joints", locked_joints or [])
        if fixed_base:
            names += [n for n in _floating_roots(model) if n not in names]
        if names or reference_configuration is not None:
            model, visual_model, collision_model = _reduced(
                model,
                visual_model,
                collision_model,
                names,
                reference_configuration,
                "locked_joints",
            )
        if armature is not None:
            model = _with_armature(model, armature)
        _refuse_mimics(model, mimics)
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
        mimics = _scan_urdf(text, f"URDF path {str(urdf)!r}")
        try:
            model, collision, visual = pin.buildModelsFromUrdf(
                str(urdf), package_dirs or [str(urdf.parent)]
            )
        except (ValueError, RuntimeError) as error:
            detail = str(error)
            hint = _mesh_hint(detail, package_dirs or [str(urdf.parent)])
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
        mimics = _scan_urdf(xml)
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
        _check_model_name(name, wrapper.model.name)
        described = Path(description)
        mimics = (
            _scan_urdf(described.read_text()) if described.suffix == ".urdf" else {}
        )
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
        return _dof_names(self.model)

    def copy(self) -> RobotModel:
        """Deep copy of the dynamics; geometry is shared (it is not perturbed)."""
        return RobotModel(
            self.model.copy(), self.collision_model, self.visual_model, self.name
        )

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
        return RobotModel(
            _with_armature(self.model, values),
            self.collision_model,
            self.visual_model,
            self.name,
        )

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
        names = _names_list("joint_names", joint_names)
        model, visual, collision = _reduced(
            self.model,
            self.visual_model,
            self.collision_model,
            names,
            configuration,
            "joint_names",
        )
        return RobotModel(model, collision, visual, self.name)
