"""What the load paths of a RobotModel share.

A URDF's scan (mimic joints, a root that is not a ``<robot>``), locked
joints, frame names shared by two frames, mesh hints, armature, and the
example-robot-data names.
"""

from __future__ import annotations

import math
import re
import warnings
import xml.etree.ElementTree as ElementTree
from collections.abc import Iterable, Mapping

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from robust_ctrl._validation import as_vector, check_type, floats
from robust_ctrl.caps import MAX_JOINTS
from robust_ctrl.errors import (
    ConfigurationError,
    InconsistentModelError,
    ModelNameWarning,
)
from robust_ctrl.model.checks import (
    dof_names,
)

#: Armature per degree of freedom: a scalar (all), shape (nv,), or a mapping
#: from degree-of-freedom name (``RobotModel.dof_names``) to value.
Armature = ArrayLike | Mapping[str, float]
#: The numbers of a URDF that Pinocchio's parser (urdfdom) reads: per element
#: tag, its numeric attributes and how many numbers each holds. Where one is
#: not a number, urdfdom prints its own lines to stderr; where one is NaN it
#: drops the element (a NaN in an inertial origin loads the link massless)
#: or reports something else (NaN inertia as "principal moments [0 0 0]").
URDF_NUMBERS: dict[str, dict[str, int]] = {
    "origin": {"xyz": 3, "rpy": 3},
    "mass": {"value": 1},
    "inertia": dict.fromkeys(("ixx", "ixy", "ixz", "iyy", "iyz", "izz"), 1),
    "axis": {"xyz": 3},
    "limit": dict.fromkeys(("lower", "upper", "effort", "velocity"), 1),
    "dynamics": {"damping": 1, "friction": 1},
    "calibration": {"rising": 1, "falling": 1},
    "safety_controller": dict.fromkeys(
        ("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity"), 1
    ),
    "mimic": {"multiplier": 1, "offset": 1},
    "box": {"size": 3},
    "cylinder": {"radius": 1, "length": 1},
    "capsule": {"radius": 1, "length": 1},
    "sphere": {"radius": 1},
    "mesh": {"scale": 3},
    "color": {"rgba": 4},
}
#: The elements of ``<robot>`` whose numbers urdfdom reads (a ``<gazebo>``
#: or ``<transmission>`` block is another tool's, with its own vocabulary).
URDF_OWNERS = ("link", "joint", "material")
#: Joint types whose ``<limit>`` lower and upper bound the motion.
LIMITED_JOINTS = ("revolute", "prismatic")


def scan_urdf(xml: str, source: str = "xml") -> dict[str, str]:
    """Check a URDF in Python before Pinocchio's parser sees it.

    One pass of Python's own XML parser (expat, which refuses entity
    expansion bombs) over the text, so that what urdfdom would print to
    stderr, drop silently or crash on is refused first, in one message
    naming the element: a document that is not XML or not a ``<robot>``;
    more joints than :data:`~robust_ctrl.caps.MAX_JOINTS` (urdfdom recurses
    once per link and overflows its stack on a long chain); a number urdfdom
    reads (:data:`URDF_NUMBERS`: origins, mass, inertia, axis, limits,
    dynamics, calibration, safety controller, mimic, geometry, colours)
    that is not a number, has the wrong count, or is not finite (``link
    'forearm' inertial/origin xyz: nan``); a revolute or prismatic joint
    whose lower limit is above its upper one; a negative effort limit. It
    also reads what Pinocchio's parser does not say: the mimic joints.

    Args:
        xml: The URDF document.
        source: What ``xml`` is, for the message (e.g. "URDF path 'a.urdf'").

    Returns:
        The moving joints that mimic another, as ``{joint: mimicked joint}``
        (Pinocchio loads them as independent joints).

    Raises:
        ConfigurationError: If ``xml`` does not parse as XML, its root
            element is not ``<robot>``, it has more than ``MAX_JOINTS``
            joints, or a number urdfdom reads is not a number or not as
            many as it takes.
        InconsistentModelError: If a number is not finite, a joint's limits
            are inverted, or a moving joint has a negative effort limit
            (Pinocchio refuses it without naming the joint).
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
    joints = len(root.findall("joint"))
    if joints > MAX_JOINTS:
        raise ConfigurationError(
            f"{source} has {joints} joints, more than MAX_JOINTS = {MAX_JOINTS} "
            "(robust_ctrl.caps): refused before Pinocchio's parser, which "
            "recurses once per link and overflows its stack on a long chain"
        )
    for owner in root:
        if owner.tag in URDF_OWNERS:
            _check_numbers(owner, source)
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
        if joint.get("type") in LIMITED_JOINTS and limit is not None:
            _check_limit_order(name, limit, source)
        mimic = joint.find("mimic")
        if mimic is not None:
            mimics[name] = mimic.get("joint", "")
    return mimics


#: A number as urdfdom reads one (a C++ stream in the classic locale): ASCII
#: digits only, so Python's "1_5.0" or Arabic-Indic digits, which float()
#: takes and urdfdom drops with the whole element, are refused here.
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
#: NaN and infinity, matched apart so that the refusal says "not finite".
_NOT_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)


def _urdf_number(token: str) -> float:
    """``token`` as urdfdom would read it; ValueError where it would not."""
    if _NUMBER.fullmatch(token) is None and _NOT_FINITE.fullmatch(token) is None:
        raise ValueError(token)
    return float(token)


def _check_numbers(owner: ElementTree.Element, source: str) -> None:
    """Refuse a number of ``owner`` (a link, joint, material) urdfdom cannot take.

    Raises:
        ConfigurationError: On text that is not a number or a count other
            than :data:`URDF_NUMBERS` states.
        InconsistentModelError: On a NaN or infinite number.
    """
    who = f"{owner.tag} {owner.get('name', '')!r}"

    def walk(element: ElementTree.Element, path: str) -> None:
        for attribute, count in URDF_NUMBERS.get(element.tag, {}).items():
            text = element.get(attribute)
            if text is None:
                continue
            where = f"{who} {path} {attribute}"
            try:
                values = [_urdf_number(token) for token in text.split()]
            except ValueError:
                raise ConfigurationError(
                    f"{source} is not a valid URDF: {where}: {text!r} is not "
                    f"{'a number' if count == 1 else f'{count} numbers'}"
                ) from None
            if len(values) != count:
                raise ConfigurationError(
                    f"{source} is not a valid URDF: {where}: {text!r} holds "
                    f"{len(values)} numbers, not {count}"
                )
            if not all(math.isfinite(value) for value in values):
                raise InconsistentModelError(
                    f"{source}: {where}: {text.strip()} (not finite: every "
                    "number of a URDF must be)"
                )
        for child in element:
            walk(child, f"{path}/{child.tag}" if path else child.tag)

    for child in owner:
        walk(child, child.tag)


def _check_limit_order(name: str, limit: ElementTree.Element, source: str) -> None:
    """Refuse a joint whose lower limit is above its upper one, naming both."""
    lower, upper = limit.get("lower"), limit.get("upper")
    if lower is None or upper is None:
        return
    # finite numbers: _check_numbers has read them
    if float(lower) > float(upper):
        raise InconsistentModelError(
            f"{source}: joint {name!r} has inverted limits: lower {lower} > "
            f"upper {upper} (a position limit's lower bound is at most its upper)"
        )


def names_list(argument: str, joint_names: Iterable[str]) -> list[str]:
    """A sequence of joint names as a list (repeats dropped), refusing a bare string."""
    if isinstance(joint_names, str):
        raise ConfigurationError(
            f"{argument} must be a list of joint names, got the string {joint_names!r}"
        )
    check_type(argument, joint_names, Iterable, "list of joint names")
    return list(dict.fromkeys(joint_names))


def reduced(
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
    renamed = unshared_frame_names(model)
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
    restore_frame_names(reduced)
    geoms = list(geoms)
    visual = geoms.pop(0) if visual_model is not None else None
    collision = geoms.pop(0) if collision_model is not None else None
    return reduced, visual, collision


#: Appended to a non-joint frame's name while a model is reduced (see
#: :func:`unshared_frame_names`); no URDF name contains it.
SHARED_NAME_MARK = "#robust_ctrl:shared-name"


def unshared_frame_names(model: pin.Model) -> pin.Model:
    """A copy in which no link or fixed frame has the name of a joint.

    Pinocchio 4.1's ``buildReducedModel`` finds a locked joint's frame by
    name alone and refuses a model in which a link shares it ("Several
    frames match the filter"), as URDFs often do (a joint ``base`` moving
    a link ``base``). The other frames get a mark for the reduction, which
    :func:`restore_frame_names` removes; geometry refers to frames by
    index, so it is unaffected.
    """
    joints = {model.names[j] for j in range(1, model.njoints)}
    copy = model.copy()
    for index, frame in enumerate(copy.frames):
        if frame.type != pin.FrameType.JOINT and frame.name in joints:
            frame.name += SHARED_NAME_MARK
            copy.frames[index] = frame
    return copy


def restore_frame_names(model: pin.Model) -> None:
    """Remove the marks of :func:`unshared_frame_names`, in place."""
    for index, frame in enumerate(model.frames):
        if frame.name.endswith(SHARED_NAME_MARK):
            frame.name = frame.name.removesuffix(SHARED_NAME_MARK)
            model.frames[index] = frame


#: How Pinocchio names a ``package://`` mesh it could not find.
MISSING_PACKAGE_MESH = re.compile(r"package://([^/\s]+)\S*")


def mesh_hint(message: str, searched: list[str]) -> str:
    """What to do about a ``package://`` mesh Pinocchio could not find ('' if none)."""
    found = MISSING_PACKAGE_MESH.search(message)
    if found is None or "could not be found" not in message:
        return ""
    package = found.group(1)
    return (
        f": the mesh {found.group(0)!r} is looked up as <folder>/{package}/... in "
        f"each folder of package_dirs (searched: {searched}); pass the folder "
        f"that holds the package {package!r} as package_dirs=[DIR] "
        "(--package-dir DIR)"
    )


def with_armature(model: pin.Model, values: Armature) -> pin.Model:
    """A copy of ``model`` with ``armature`` set (the result is not checked)."""
    names = dof_names(model)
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


def _name_key(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def check_model_name(asked: str, loaded: str) -> None:
    """Warn when example-robot-data's ``asked`` key loads another of its robots.

    Model names differ from keys in harmless ways (``"z1"`` loads
    ``"z1_description"``, ``"ur5_gripper"`` ``"ur5"``); the loaded name
    counts as another robot when it is itself a different key of the
    loader that ``asked`` does not start with (``"ur3"`` loads ``"ur5"``).

    Warns:
        ModelNameWarning: Naming both.
    """
    from example_robot_data.robots_loader import ROBOTS

    others = [k for k in ROBOTS if _name_key(k) == _name_key(loaded) and k != asked]
    if others and not _name_key(asked).startswith(_name_key(loaded)):
        warnings.warn(
            f"example-robot-data's {asked!r} loaded a model named {loaded!r}, "
            f"which is its {others[0]!r} robot: check its links and masses "
            "before trusting results for the robot asked for",
            ModelNameWarning,
            stacklevel=3,
        )
