"""What a model must be before robust_ctrl controls it, checked on every load path.

Every load path of :class:`~robust_ctrl.model.robot_model.RobotModel` (the
constructor, ``from_pinocchio``, ``from_urdf``, ``from_urdf_string``,
``from_example_robot_data``) refuses a model that is not what it says,
naming the joint:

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

from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from robust_ctrl.errors import (
    InconsistentModelError,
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


def dof_names(model: pin.Model) -> list[str]:
    """Each degree of freedom's name: its joint's, indexed for a multi-dof joint."""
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
    names = dof_names(model)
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


def refuse_mimics(model: pin.Model, mimics: Mapping[str, str]) -> None:
    """Refuse the mimic joints of a URDF (joint name -> mimicked joint), naming them."""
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


def floating_roots(model: pin.Model) -> list[str]:
    """The names of the joints that make the base float (free-flyer, planar)."""
    return [
        model.names[j]
        for j in range(1, model.njoints)
        if model.parents[j] == 0 and model.joints[j].shortname() in UNSUPPORTED_JOINTS
    ]
