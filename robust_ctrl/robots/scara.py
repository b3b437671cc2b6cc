"""The 4-DOF SCARA of the paper's Section 6: parameters, URDF builder, loader.

Joints 1 and 2 are revolute about the vertical, joint 3 is prismatic along the
vertical (q3 grows upward, against gravity), joint 4 is revolute about the
*downward* vertical, so that it turns the opposite way to joints 1-2: that is
what the ``-P5`` coupling of eq. (61) says.

The URDF is generated from :class:`ScaraParameters` with yourdfpy's object
model; ``urdf/scara.urdf`` in the repository is that output for Table 2, and a
test checks the two stay equal. Regenerate it with
``robust-ctrl urdf urdf/scara.urdf``. :func:`load_scara` reads that file for
Table 2 when it is there and generates the URDF only otherwise: yourdfpy
imports trimesh and most of scipy, a second of start-up that the paper's
benchmark does not need.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from robust_ctrl._validation import as_real, check_type, floats
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.outputs import atomic_write

if TYPE_CHECKING:
    import yourdfpy

#: Gravity used with Table 2, in m / s^2 (the paper does not state its value).
STANDARD_GRAVITY = 9.81

N_JOINTS = 4

#: Root of the source checkout this module lies in, if it does.
_CHECKOUT = Path(__file__).resolve().parents[2]
#: ``urdf/scara.urdf`` of a source checkout; None in an installed wheel.
CHECKED_IN_URDF = (
    _CHECKOUT / "urdf" / "scara.urdf"
    if (_CHECKOUT / "pyproject.toml").is_file()
    else None
)


def _tuple(name: str, values: tuple[float, ...], size: int) -> tuple[float, ...]:
    array = floats(name, values, f"{size} entries")
    if array.shape != (size,):
        raise ConfigurationError(
            f"{name} must have {size} entries, got shape {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        raise ConfigurationError(f"{name} must be finite, got {values}")
    return tuple(float(v) for v in array)


@dataclass(frozen=True)
class ScaraParameters:
    """Physical parameters of the SCARA (paper Table 2, after Voglewede 2009).

    Attributes:
        masses: Link masses m1..m4, in kg; > 0.
        inertias: Link moments of inertia I1..I4 about the vertical axis
            through each link's centre of mass, in kg m^2; > 0.
        link_lengths: a1, a2, in m; > 0.
        com_distances: x1, x2, distance from joint 1 (resp. 2) to the centre of
            mass of link 1 (resp. 2), in m.
        viscous: Viscous friction v1..v4, in N m s / rad (N s / m for joint 3).
        coulomb: Coulomb ("dynamic") friction h1..h4, in N m (N for joint 3).
        gravity: Magnitude of gravity along -z, in m / s^2.
        lower_limits: Joint lower position limits, in rad (m for joint 3).
        upper_limits: Joint upper position limits, in rad (m for joint 3).
        velocity_limits: Joint speed limits, in rad / s (m / s for joint 3).
        effort_limits: Joint effort limits, in N m (N for joint 3).

    The paper gives no limits. The defaults are round numbers of the order of
    industrial SCARAs of 0.9 m reach: ±2.6 rad (±150°) on joints 1-2, a
    0.42 m quill stroke below its top position, ±2π on joint 4. The effort
    limits are what it takes to accelerate the fully extended arm at
    20 rad/s^2 (m/s^2) against gravity and friction at the speed limit,
    rounded up: 300 N m, 100 N m, 200 N, 150 N m.

    Raises:
        ValueError: If a mass, an inertia or a link length is not > 0, a
            friction coefficient is negative, a vector has the wrong length,
            or a lower limit is not below its upper limit.
    """

    masses: tuple[float, ...] = (15.0, 12.0, 3.0, 3.0)
    inertias: tuple[float, ...] = (0.02087, 0.087, 0.05, 0.02)
    link_lengths: tuple[float, ...] = (0.5, 0.4)
    com_distances: tuple[float, ...] = (0.25, 0.2)
    viscous: tuple[float, ...] = (5.0, 5.0, 5.0, 5.0)
    coulomb: tuple[float, ...] = (10.0, 10.0, 10.0, 10.0)
    gravity: float = STANDARD_GRAVITY
    lower_limits: tuple[float, ...] = (-2.6, -2.6, -0.42, -2.0 * np.pi)
    upper_limits: tuple[float, ...] = (2.6, 2.6, 0.0, 2.0 * np.pi)
    velocity_limits: tuple[float, ...] = (6.0, 6.0, 1.0, 20.0)
    effort_limits: tuple[float, ...] = (300.0, 100.0, 200.0, 150.0)

    def __post_init__(self) -> None:
        sizes = {
            "masses": N_JOINTS,
            "inertias": N_JOINTS,
            "link_lengths": 2,
            "com_distances": 2,
            "viscous": N_JOINTS,
            "coulomb": N_JOINTS,
            "lower_limits": N_JOINTS,
            "upper_limits": N_JOINTS,
            "velocity_limits": N_JOINTS,
            "effort_limits": N_JOINTS,
        }
        for name, size in sizes.items():
            object.__setattr__(self, name, _tuple(name, getattr(self, name), size))
        for name in (
            "masses",
            "inertias",
            "link_lengths",
            "velocity_limits",
            "effort_limits",
        ):
            values = getattr(self, name)
            if min(values) <= 0.0:
                raise ConfigurationError(f"{name} must all be > 0, got {values}")
        for name in ("viscous", "coulomb"):
            values = getattr(self, name)
            if min(values) < 0.0:
                raise ConfigurationError(f"{name} must all be >= 0, got {values}")
        gravity = as_real("gravity", self.gravity)
        if not np.isfinite(gravity) or gravity < 0.0:
            raise ConfigurationError(
                f"gravity must be finite and >= 0, got {self.gravity}"
            )
        if any(
            lo >= up
            for lo, up in zip(self.lower_limits, self.upper_limits, strict=True)
        ):
            raise ConfigurationError(
                "lower_limits must be below upper_limits, got "
                f"{self.lower_limits} and {self.upper_limits}"
            )

    def scaled(
        self,
        mass: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0),
        viscous: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0),
        coulomb: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0),
        inertia: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0),
    ) -> ScaraParameters:
        """Return a copy with per-link factors applied.

        Args:
            mass: Factors on m1..m4.
            viscous: Factors on v1..v4.
            coulomb: Factors on h1..h4.
            inertia: Factors on I1..I4.

        Returns:
            The scaled parameters.
        """

        def mul(values: tuple[float, ...], name: str, f: tuple[float, ...]):
            return tuple(np.multiply(values, _tuple(name, f, N_JOINTS)))

        return dataclasses.replace(
            self,
            masses=mul(self.masses, "mass", mass),
            viscous=mul(self.viscous, "viscous", viscous),
            coulomb=mul(self.coulomb, "coulomb", coulomb),
            inertias=mul(self.inertias, "inertia", inertia),
        )


#: Table 2 of the paper.
TABLE_2 = ScaraParameters()

#: Height of joint 1 above the floor, in m; irrelevant to the dynamics.
_BASE_HEIGHT = 0.7
#: Vertical offset of joint 2 above link 1, in m; irrelevant to the dynamics.
_ELBOW_RISE = 0.08
#: Quill half-length: joint 4 sits this far below the prismatic frame, in m.
_QUILL_HALF_LENGTH = 0.3

_COLORS = {
    "base_link": (0.3, 0.3, 0.3, 1.0),
    "link1": (0.9, 0.5, 0.1, 1.0),
    "link2": (0.9, 0.6, 0.2, 1.0),
    "link3": (0.7, 0.7, 0.75, 1.0),
    "link4": (0.2, 0.4, 0.8, 1.0),
}


def _translation(x: float, y: float, z: float) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, 3] = (x, y, z)
    return transform


def _shape_link(
    name: str,
    geometry: yourdfpy.Geometry,
    origin: np.ndarray,
    inertial: yourdfpy.Inertial | None,
) -> yourdfpy.Link:
    import yourdfpy

    material = yourdfpy.Material(
        name=f"{name}_color", color=yourdfpy.Color(rgba=np.array(_COLORS[name]))
    )
    return yourdfpy.Link(
        name=name,
        inertial=inertial,
        visuals=[
            yourdfpy.Visual(
                name=f"{name}_visual",
                origin=origin,
                geometry=geometry,
                material=material,
            )
        ],
        collisions=[
            yourdfpy.Collision(
                name=f"{name}_collision", origin=origin, geometry=geometry
            )
        ],
    )


def _inertial(mass: float, izz: float, com: tuple[float, float, float]):
    # Only the vertical moment enters the dynamics (every joint axis is
    # vertical); equal horizontal moments keep the tensor physically
    # consistent (triangle inequality) without inventing data.
    import yourdfpy

    return yourdfpy.Inertial(
        origin=_translation(*com), mass=mass, inertia=np.diag([izz, izz, izz])
    )


def build_scara_urdf(params: ScaraParameters = TABLE_2) -> yourdfpy.URDF:
    """Build the SCARA as a yourdfpy URDF object.

    Args:
        params: Physical parameters; Table 2 by default.

    Returns:
        The URDF model (primitive shapes only, no mesh files).
    """
    import yourdfpy

    m, inertia = params.masses, params.inertias
    a1, a2 = params.link_lengths
    x1, x2 = params.com_distances
    links = [
        _shape_link(
            "base_link",
            yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(0.12, _BASE_HEIGHT)),
            _translation(0.0, 0.0, _BASE_HEIGHT / 2),
            None,
        ),
        _shape_link(
            "link1",
            yourdfpy.Geometry(box=yourdfpy.Box(np.array([a1, 0.12, 0.08]))),
            _translation(a1 / 2, 0.0, 0.0),
            _inertial(m[0], inertia[0], (x1, 0.0, 0.0)),
        ),
        _shape_link(
            "link2",
            yourdfpy.Geometry(box=yourdfpy.Box(np.array([a2, 0.1, 0.06]))),
            _translation(a2 / 2, 0.0, 0.0),
            _inertial(m[1], inertia[1], (x2, 0.0, 0.0)),
        ),
        _shape_link(
            "link3",
            yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(0.02, 2 * _QUILL_HALF_LENGTH)),
            _translation(0.0, 0.0, 0.0),
            _inertial(m[2], inertia[2], (0.0, 0.0, 0.0)),
        ),
        _shape_link(
            "link4",
            yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(0.04, 0.03)),
            _translation(0.0, 0.0, 0.0),
            _inertial(m[3], inertia[3], (0.0, 0.0, 0.0)),
        ),
        yourdfpy.Link(name="tool0"),
    ]

    def joint(
        i: int,
        kind: str,
        parent: str,
        child: str,
        origin: np.ndarray,
        axis: tuple[float, float, float],
    ) -> yourdfpy.Joint:
        return yourdfpy.Joint(
            name=f"joint{i + 1}",
            type=kind,
            parent=parent,
            child=child,
            origin=origin,
            axis=np.array(axis, dtype=float),
            dynamics=yourdfpy.Dynamics(
                damping=params.viscous[i], friction=params.coulomb[i]
            ),
            limit=yourdfpy.Limit(
                effort=params.effort_limits[i],
                velocity=params.velocity_limits[i],
                lower=params.lower_limits[i],
                upper=params.upper_limits[i],
            ),
        )

    joints = [
        joint(
            0,
            "revolute",
            "base_link",
            "link1",
            _translation(0.0, 0.0, _BASE_HEIGHT),
            (0.0, 0.0, 1.0),
        ),
        joint(
            1,
            "revolute",
            "link1",
            "link2",
            _translation(a1, 0.0, _ELBOW_RISE),
            (0.0, 0.0, 1.0),
        ),
        joint(
            2,
            "prismatic",
            "link2",
            "link3",
            _translation(a2, 0.0, 0.0),
            (0.0, 0.0, 1.0),
        ),
        joint(
            3,
            "revolute",
            "link3",
            "link4",
            _translation(0.0, 0.0, -_QUILL_HALF_LENGTH),
            (0.0, 0.0, -1.0),
        ),
        yourdfpy.Joint(
            name="tool0_joint",
            type="fixed",
            parent="link4",
            child="tool0",
            origin=_translation(0.0, 0.0, -0.015),
        ),
    ]
    robot = yourdfpy.Robot(name="scara", links=links, joints=joints)
    return yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)


def scara_urdf_string(params: ScaraParameters = TABLE_2) -> str:
    """Return the SCARA URDF as XML text (what ``urdf/scara.urdf`` holds).

    Args:
        params: Physical parameters; Table 2 by default.

    Returns:
        The URDF document, UTF-8 XML with a declaration.
    """
    from lxml import etree

    tree = build_scara_urdf(params).write_xml()
    text: bytes = etree.tostring(
        tree, xml_declaration=True, pretty_print=True, encoding="utf-8"
    )
    return text.decode("utf-8")


def write_scara_urdf(path: str | Path, params: ScaraParameters = TABLE_2) -> Path:
    """Write the SCARA URDF to ``path``.

    Args:
        path: Destination file.
        params: Physical parameters; Table 2 by default.

    Returns:
        The path written.
    """
    destination = Path(path)
    with atomic_write(destination, "wb") as handle:
        handle.write(scara_urdf_string(params).encode("utf-8"))
    return destination


def _urdf_text(params: ScaraParameters) -> str:
    """The URDF of ``params``: the checked-in file's text for Table 2, if there."""
    # the file is scara_urdf_string(TABLE_2) to the byte (a test holds it so);
    # gravity is not in a URDF
    if (
        CHECKED_IN_URDF is not None
        and CHECKED_IN_URDF.is_file()
        and dataclasses.replace(params, gravity=TABLE_2.gravity) == TABLE_2
    ):
        return CHECKED_IN_URDF.read_text(encoding="utf-8")
    return scara_urdf_string(params)


def load_scara(
    params: ScaraParameters = TABLE_2, urdf_path: str | Path | None = None
) -> RobotModel:
    """Load the SCARA as a :class:`RobotModel` (dynamics, geometry, friction).

    Args:
        params: Physical parameters; the URDF is ``urdf/scara.urdf`` for
            Table 2 (whatever the gravity) in a source checkout, generated
            from them otherwise. Ignored when ``urdf_path`` is given.
        urdf_path: Read this URDF file instead of generating one.

    Returns:
        The robot model, with Table 2's friction in ``model.damping`` (v) and
        ``model.friction`` (h).

    Raises:
        ArgumentTypeError: If ``params`` is not a :class:`ScaraParameters`.
        MissingFileError: (a FileNotFoundError) If ``urdf_path`` does not
            exist.
        ConfigurationError: (a ValueError) If the URDF cannot be parsed.
    """
    check_type("params", params, ScaraParameters, "robust_ctrl.ScaraParameters")
    if urdf_path is not None:
        return RobotModel.from_urdf(urdf_path)
    robot = RobotModel.from_urdf_string(_urdf_text(params), name="scara")
    robot.model.gravity.linear = np.array([0.0, 0.0, -params.gravity])
    return robot
