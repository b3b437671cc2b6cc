"""SI units of each degree of freedom, read from the model's joint types.

A revolute joint moves in rad, rad/s and takes N m; a prismatic one moves in
m, m/s and takes N. Labels, tables and figures read the unit of a joint from
here rather than assuming every joint turns (joint 3 of the SCARA slides).

Positions are in the coordinates of the tangent space, the ones of
``e = q_ref ⊖ q``: a continuous (unbounded revolute) joint has two
configuration entries (cos, sin) but one angle, in rad; a spherical joint has
a quaternion but three rotation-vector axes, each in rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import pinocchio as pin

from robust_ctrl.errors import ConfigurationError, UnsupportedModelError


@dataclass(frozen=True)
class DofUnits:
    """Units of one degree of freedom.

    Attributes:
        position: Unit of its position and tracking error, "rad" or "m".
        velocity: Unit of its velocity and sliding variable S, "rad/s" or
            "m/s".
        effort: Unit of its torque or force, "N m" or "N".
        kind: The joint type it belongs to, as a URDF would name it
            ("revolute", "continuous", "prismatic", "helical", "spherical",
            "universal", "ellipsoid", "planar", "translation", "floating").
    """

    position: str
    velocity: str
    effort: str
    kind: str

    @property
    def linear(self) -> bool:
        """Whether the degree of freedom translates (positions in m)."""
        return self.position == "m"

    def metric(self, name: str) -> str:
        """Unit of a tracking metric of this degree of freedom.

        Args:
            name: A field of :class:`~robust_ctrl.engine.metrics.TrackingMetrics`
                (case-insensitive): "iae", "ise", "itae", "rms",
                "max_error", "energy", "peak_torque" or "tv".

        Returns:
            The unit, e.g. "rad s" for the IAE of a revolute joint.

        Raises:
            ConfigurationError: If ``name`` is not a known metric.
        """
        p, f = self.position, self.effort
        squared = f"({f})²" if " " in f else f"{f}²"
        table = {
            "iae": f"{p} s",  # eq. (71)
            "ise": f"{p}² s",
            "itae": f"{p} s²",
            "rms": p,
            "max_error": p,
            "energy": f"{squared} s",
            "peak_torque": f,
            "tv": f,
        }
        try:
            return table[name.lower()]
        except KeyError:
            raise ConfigurationError(
                f"metric must be one of {sorted(table)}, got {name!r}"
            ) from None


def _rotational(kind: str) -> DofUnits:
    return DofUnits("rad", "rad/s", "N m", kind)


def _linear(kind: str) -> DofUnits:
    return DofUnits("m", "m/s", "N", kind)


#: Units of the common single-axis joints.
REVOLUTE = _rotational("revolute")
PRISMATIC = _linear("prismatic")

#: Pinocchio joint type (``shortname()``) -> units of its axes, in v order.
_BY_TYPE: dict[str, tuple[DofUnits, ...]] = {
    **{f"JointModelR{a}": (REVOLUTE,) for a in "XYZ"},
    "JointModelRevoluteUnaligned": (REVOLUTE,),
    **{f"JointModelRUB{a}": (_rotational("continuous"),) for a in "XYZ"},
    "JointModelRevoluteUnboundedUnaligned": (_rotational("continuous"),),
    **{f"JointModelP{a}": (PRISMATIC,) for a in "XYZ"},
    "JointModelPrismaticUnaligned": (PRISMATIC,),
    # one coordinate, the rotation angle; the translation follows at the pitch
    **{f"JointModelH{a}": (_rotational("helical"),) for a in "XYZ"},
    "JointModelHelicalUnaligned": (_rotational("helical"),),
    "JointModelSpherical": (_rotational("spherical"),) * 3,
    "JointModelSphericalZYX": (_rotational("spherical"),) * 3,
    "JointModelUniversal": (_rotational("universal"),) * 2,
    "JointModelEllipsoid": (_rotational("ellipsoid"),) * 3,
    "JointModelTranslation": (_linear("translation"),) * 3,
    # v = (vx, vy, wz) and (linear, angular), as Pinocchio orders them
    "JointModelPlanar": (_linear("planar"),) * 2 + (_rotational("planar"),),
    "JointModelFreeFlyer": (_linear("floating"),) * 3 + (_rotational("floating"),) * 3,
}


def _joint_units(joint: pin.JointModel, name: str) -> tuple[DofUnits, ...]:
    kind = joint.shortname()
    if kind == "JointModelComposite":
        return tuple(
            u
            for part in joint.extract().joints
            for u in _joint_units(pin.JointModel(part), name)
        )
    try:
        return _BY_TYPE[kind]
    except KeyError:
        raise UnsupportedModelError(
            f"joint {name!r} is a {kind}: its units are not known "
            f"(known joint types: {sorted(_BY_TYPE)} and composites of them)"
        ) from None


def dof_units(model: pin.Model) -> list[DofUnits]:
    """Units of every degree of freedom, from the joint types.

    Args:
        model: A Pinocchio model.

    Returns:
        One entry per degree of freedom, length ``model.nv``, in v order.
        A mimic joint has no degree of freedom of its own and adds none.

    Raises:
        UnsupportedModelError: If a joint's type has no known units.
    """
    units: list[DofUnits | None] = [None] * model.nv
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nv == 0 or "Mimic" in joint.shortname():
            continue
        axes = _joint_units(joint, str(model.names[j]))
        if len(axes) != joint.nv:  # pragma: no cover - guards the table above
            raise UnsupportedModelError(
                f"joint {model.names[j]!r} has nv = {joint.nv} but "
                f"{len(axes)} known axes"
            )
        units[joint.idx_v : joint.idx_v + joint.nv] = axes
    missing = [i for i, u in enumerate(units) if u is None]
    if missing:  # pragma: no cover - every dof belongs to a joint
        raise UnsupportedModelError(f"degrees of freedom {missing} have no joint")
    return [u for u in units if u is not None]
