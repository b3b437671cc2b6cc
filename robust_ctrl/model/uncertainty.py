"""Model perturbations: build the *true* plant model from the nominal one."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from robust_ctrl._validation import (
    FloatArray,
    as_gain,
    as_positive,
    as_real,
    as_vector,
    check_type,
    floats,
)
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.model_data import MODEL_DATA, model_values, static_following
from robust_ctrl.model.robot_model import RobotModel

InertiaScaling = Literal["none", "with_mass"]

#: Relative size of the paper's model uncertainty (Section 6: "15 %").
PAPER_UNCERTAINTY_LEVEL = 0.15
#: Links the paper perturbs (Section 6: "Link1, Link2 and Link3"), 0-based.
PAPER_UNCERTAIN_LINKS = (0, 1, 2)
#: Direction of the paper's perturbation, which it does not state: +1 makes
#: the true arm heavier and more frictional than the nominal one (the harder
#: case for a controller tuned on the nominal model).
PAPER_UNCERTAINTY_SIGN = +1


def _dof_joints(model: pin.Model) -> list[int]:
    return [j for j in range(1, model.njoints) if model.joints[j].nv > 0]


Factors = ArrayLike | Mapping[str, float]


def _factors(name: str, value: Factors, names: list[str], allow_zero: bool):
    """Factors as an array over ``names``; a mapping gives some by name."""
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(names))
        if unknown:
            raise ConfigurationError(
                f"{name}: joint {unknown[0]!r} does not exist; joints are {names}"
            )
        value = [value.get(n, 1.0) for n in names]
    return as_gain(name, value, len(names), allow_zero=allow_zero)


def scale_links(
    robot: RobotModel,
    mass: Factors | None = None,
    viscous: Factors | None = None,
    coulomb: Factors | None = None,
    *,
    inertia_scaling: InertiaScaling = "none",
) -> RobotModel:
    """Return a copy of ``robot`` with per-link factors applied.

    Link ``i`` is the body moved by the ``i``-th joint that has degrees of
    freedom (for the SCARA, link i of the paper).

    Args:
        robot: Nominal robot; left unchanged.
        mass: Factors on each link's mass, shape (n_links,), or a mapping
            from joint name to factor (others 1); > 0. The centre of mass
            stays where it is.
        viscous: Factors on ``model.damping``, shape (nv,) or a mapping from
            degree-of-freedom name (:attr:`RobotModel.dof_names`); >= 0.
        coulomb: Factors on ``model.friction``, like ``viscous``; >= 0. A
            robot's static friction scales with them
            (:func:`~robust_ctrl.model.model_data.static_following`), so
            Fs >= h holds; its Stribeck velocity and motors are kept.
        inertia_scaling: ``"none"`` keeps each rotational inertia about the
            centre of mass (the paper perturbs masses only); ``"with_mass"``
            scales it by the mass factor (a uniform change of density).

    Returns:
        The perturbed robot (a deep copy of the dynamics).

    Raises:
        ValueError: On a wrong shape, an unknown joint name or a non-positive
            mass factor.
    """
    if inertia_scaling not in ("none", "with_mass"):
        raise ConfigurationError(
            f"inertia_scaling must be 'none' or 'with_mass', got {inertia_scaling!r}"
        )
    perturbed = robot.copy()
    model = perturbed.model
    joints = _dof_joints(model)
    if mass is not None:
        factors = _factors("mass", mass, [model.names[j] for j in joints], False)
        for joint_id, factor in zip(joints, factors, strict=True):
            body = model.inertias[joint_id]
            rotational = body.inertia * (
                factor if inertia_scaling == "with_mass" else 1.0
            )
            model.inertias[joint_id] = pin.Inertia(
                body.mass * factor, body.lever, rotational
            )
    if viscous is not None:
        model.damping = model.damping * _factors(
            "viscous", viscous, robot.dof_names, True
        )
    if coulomb is not None:
        model.friction = model.friction * _factors(
            "coulomb", coulomb, robot.dof_names, True
        )
        perturbed.static_friction = static_following(robot, perturbed.coulomb)
    return perturbed


def paper_uncertainty(
    robot: RobotModel,
    sign: int = PAPER_UNCERTAINTY_SIGN,
    level: float = PAPER_UNCERTAINTY_LEVEL,
    links: tuple[int, ...] = PAPER_UNCERTAIN_LINKS,
    *,
    inertia_scaling: InertiaScaling = "none",
) -> RobotModel:
    """The paper's case: mass, viscous and Coulomb friction times (1 ± level).

    Args:
        robot: Nominal robot.
        sign: +1 or -1, the direction of the change (not stated in the paper).
        level: Relative change, in [0, 1).
        links: 0-based links to perturb; links 1-3 of the paper by default.
        inertia_scaling: See :func:`scale_links`.

    Returns:
        The perturbed robot.

    Raises:
        ValueError: If ``sign`` is not ±1, ``level`` is outside [0, 1), or a
            link index is out of range.
    """
    if isinstance(sign, bool) or sign not in (-1, 1):
        raise ConfigurationError(f"sign must be +1 or -1, got {sign!r}")
    if not 0.0 <= as_real("level", level) < 1.0:
        raise ConfigurationError(f"level must be in [0, 1), got {level!r}")
    n_links = len(_dof_joints(robot.model))
    if robot.nv != n_links:
        raise ConfigurationError(
            "paper_uncertainty needs one degree of freedom per joint; "
            "use scale_links for this model"
        )
    factors = np.ones(n_links)
    for link in links:
        if not 0 <= link < n_links:
            raise ConfigurationError(f"links must be in [0, {n_links}), got {link}")
        factors[link] = 1.0 + sign * level
    return scale_links(
        robot, factors, factors, factors, inertia_scaling=inertia_scaling
    )


def random_link_scaling(
    robot: RobotModel,
    rng: np.random.Generator,
    level: float = PAPER_UNCERTAINTY_LEVEL,
    *,
    inertia_scaling: InertiaScaling = "with_mass",
) -> RobotModel:
    """Draw independent uniform factors in [1 - level, 1 + level] per link.

    Args:
        robot: Nominal robot.
        rng: Source of randomness (seed it for a reproducible draw).
        level: Half-width of the uniform draw, in [0, 1).
        inertia_scaling: See :func:`scale_links`; density-consistent by default.

    Returns:
        The perturbed robot.
    """
    if not 0.0 <= as_real("level", level) < 1.0:
        raise ConfigurationError(f"level must be in [0, 1), got {level!r}")
    n_links = len(_dof_joints(robot.model))
    low, high = 1.0 - level, 1.0 + level
    return scale_links(
        robot,
        rng.uniform(low, high, n_links),
        rng.uniform(low, high, robot.nv),
        rng.uniform(low, high, robot.nv),
        inertia_scaling=inertia_scaling,
    )


def add_payload(
    robot: RobotModel,
    frame: str,
    mass: float,
    com: FloatArray | None = None,
    rotational_inertia: FloatArray | None = None,
) -> RobotModel:
    """Return a copy of ``robot`` carrying a rigid payload at ``frame``.

    Args:
        robot: Robot to load; left unchanged.
        frame: Name of the frame the payload is fixed to.
        mass: Payload mass, in kg; > 0.
        com: Payload centre of mass in the frame, shape (3,), in m; origin
            when None.
        rotational_inertia: Inertia about the payload's centre of mass, shape
            (3, 3), in kg m^2; a point mass when None.

    Returns:
        The loaded robot.

    Raises:
        ConfigurationError: (a ValueError) If ``frame`` does not exist or the
            payload is not physical (mass not > 0, a com or inertia of the
            wrong shape, an inertia not symmetric positive semi-definite).
    """
    check_type("frame", frame, str, "frame name (str)")
    if not robot.model.existFrame(frame):
        names = [f.name for f in robot.model.frames]
        raise ConfigurationError(f"frame {frame!r} does not exist; frames are {names}")
    mass = as_positive("mass", mass)
    lever = np.zeros(3) if com is None else as_vector("com", com, 3)
    expected = "a symmetric (3, 3) matrix"
    inertia = (
        np.zeros((3, 3))
        if rotational_inertia is None
        else floats("rotational_inertia", rotational_inertia, expected)
    )
    if (
        inertia.shape != (3, 3)
        or not np.all(np.isfinite(inertia))
        or not np.allclose(inertia, inertia.T)
    ):
        raise ConfigurationError(
            f"rotational_inertia must be {expected} of finite numbers, got "
            f"shape {inertia.shape}"
        )
    if np.linalg.eigvalsh(inertia).min() < 0.0:
        raise ConfigurationError("rotational_inertia must be positive semi-definite")
    loaded = robot.copy()
    model = loaded.model
    placement = model.frames[model.getFrameId(frame)].placement
    joint_id = model.frames[model.getFrameId(frame)].parentJoint
    model.appendBodyToJoint(joint_id, pin.Inertia(mass, lever, inertia), placement)
    return loaded


#: Half-width of the relative friction factors when neither ``friction``
#: nor absolute bounds are given (the paper's 15 %).
DEFAULT_FRICTION = PAPER_UNCERTAINTY_LEVEL

#: Absolute bounds (lo, hi) of a friction coefficient: each a float (every
#: joint) or a tuple of nv floats.
Bounds = tuple[float | tuple[float, ...], float | tuple[float, ...]]


def _bounds_of(name: str, value: object) -> Bounds:
    """``value`` as (lo, hi) with 0 <= lo <= hi, finite; scalars or vectors."""
    if isinstance(value, np.ndarray) and value.ndim in (1, 2):
        value = list(value)  # shape (2,) or (2, nv): the two ends
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ConfigurationError(
            f"{name} must be a pair (lo, hi) of bounds in SI units (a scalar or "
            f"shape (nv,) each), got {value!r}"
        )
    parts = []
    for end, bound in zip(("lo", "hi"), value, strict=True):
        array = floats(f"{name} {end}", bound, "a scalar or shape (nv,)")
        if array.ndim > 1 or not np.all(np.isfinite(array)) or np.any(array < 0.0):
            raise ConfigurationError(
                f"{name} {end} must be finite and >= 0, a scalar or shape (nv,), "
                f"got {bound!r}"
            )
        parts.append(float(array) if array.ndim == 0 else tuple(map(float, array)))
    lo, hi = np.asarray(parts[0]), np.asarray(parts[1])
    if lo.ndim == hi.ndim == 1 and lo.shape != hi.shape:
        raise ConfigurationError(
            f"{name} lo and hi must have the same shape, got {lo.shape} and {hi.shape}"
        )
    if np.any(lo > hi):
        raise ConfigurationError(f"{name} needs lo <= hi in every entry, got {value!r}")
    return parts[0], parts[1]


#: A declared range of one of :data:`~robust_ctrl.model.model_data.MODEL_DATA`:
#: a relative half-width r in [0, 1) about the model's value (v (1 +- r)) or
#: absolute :data:`Bounds`.
DataRange = float | Bounds


def _per_joint(
    name: str, bounds: Bounds, robot: RobotModel
) -> tuple[FloatArray, FloatArray]:
    """Absolute ``bounds`` on ``robot``: each end shape (nv,)."""
    pair = []
    for end, bound in zip(("lo", "hi"), bounds, strict=True):
        array = np.asarray(bound, dtype=float)
        if array.ndim == 1 and array.shape != (robot.nv,):
            raise ConfigurationError(
                f"{name} {end} must be a scalar or shape ({robot.nv},) for "
                f"{robot.name!r}, got shape {array.shape}"
            )
        pair.append(np.broadcast_to(array, (robot.nv,)).copy())
    return pair[0], pair[1]


@dataclass(frozen=True)
class UncertaintyDistribution:
    """What is drawn for each run (independent uniform draws).

    Friction is declared either relative to the model's (``friction``) or in
    absolute bounds (``viscous``, ``coulomb``): most URDFs ship zero
    friction, which no factor changes. The nominal model keeps its own
    values in both cases; an absolute draw U(lo, hi) replaces the model's
    value in the true plant.

    Attributes:
        mass: Half-width of the mass factors, in [0, 1): m (1 + U(-mass, mass)).
        friction: Half-width of the viscous and Coulomb factors, in [0, 1);
            when not given, :data:`DEFAULT_FRICTION` without absolute bounds
            and 0 with them (a factor and a bound of the same coefficient
            are refused, not combined).
        inertia_scaling: ``"with_mass"`` (density change) or ``"none"``.
        payload_frame: Frame carrying a payload, or None for none.
        payload_mass: Largest payload, in kg: U(0, payload_mass).
        disturbance: Largest amplitude of a sinusoidal tau_d per joint, N m.
        position_noise: Standard deviation of encoder noise, in rad.
        velocity_noise: Standard deviation of velocity noise, in rad / s.
        initial_error: Half-width of a uniform initial position error, rad.
        viscous: Absolute bounds (lo, hi) of the true viscous coefficients,
            in N m s / rad (N s / m), each a scalar or shape (nv,); None:
            relative to the model's.
        coulomb: Absolute bounds (lo, hi) of the true Coulomb levels, in
            N m (N), like ``viscous``.
        stiction: The true static friction Fs, in N m (N): a relative
            half-width r in [0, 1) about the model's Fs (its Coulomb level
            where it declares none), or absolute bounds (lo, hi), each end at
            least the Coulomb level's same end (lo >= h_lo, hi >= h_hi);
            None: not drawn, Fs follows the drawn Coulomb level
            (:func:`~robust_ctrl.model.model_data.static_following`: scaled
            by the same factor). A drawn Fs below its own draw's Coulomb
            level is raised to it (stiction is at least the sliding
            friction).
        stribeck_velocity: The true Stribeck velocity vs, in rad / s (m / s),
            a half-width about the model's or bounds; None: the model's.
        motor_lag: The true motor lag time constant tau_m, in s, likewise
            (:class:`~robust_ctrl.model.motor.JointMotor`; a factor on a
            robot without a motor changes nothing).
        motor_delay: The true sub-period motor delay, in s, likewise.
        torque_resolution: The true torque resolution, in N m (N), likewise.
        armature: The true armature, in kg m^2 (kg), likewise (the nominal
            keeps the model's: a datasheet's value the design knows).

    None of the last six is drawn unless declared: a campaign that declares
    none draws exactly what it drew before they existed.
    """

    mass: float = 0.15
    friction: float = None  # type: ignore[assignment]  # resolved in __post_init__
    inertia_scaling: InertiaScaling = "with_mass"
    payload_frame: str | None = None
    payload_mass: float = 0.0
    disturbance: float = 0.0
    position_noise: float = 0.0
    velocity_noise: float = 0.0
    initial_error: float = 0.0
    viscous: Bounds | None = None
    coulomb: Bounds | None = None
    stiction: DataRange | None = None
    stribeck_velocity: DataRange | None = None
    motor_lag: DataRange | None = None
    motor_delay: DataRange | None = None
    torque_resolution: DataRange | None = None
    armature: DataRange | None = None

    def __post_init__(self) -> None:
        absolute = [n for n in ("viscous", "coulomb") if getattr(self, n) is not None]
        for name in absolute:
            object.__setattr__(self, name, _bounds_of(name, getattr(self, name)))
        if self.friction is None:
            object.__setattr__(self, "friction", 0.0 if absolute else DEFAULT_FRICTION)
        elif absolute and as_real("friction", self.friction) > 0.0:
            raise ConfigurationError(
                f"friction (a relative factor, {self.friction}) and {absolute[0]} "
                f"(absolute bounds) both declare the {absolute[0]} friction: give "
                f"one (friction=0 with absolute bounds for {' and '.join(absolute)})"
            )
        for name in ("mass", "friction"):
            if not 0.0 <= as_real(name, getattr(self, name)) < 1.0:
                raise ConfigurationError(
                    f"{name} must be in [0, 1), got {getattr(self, name)}"
                )
        for name in (
            "payload_mass",
            "disturbance",
            "position_noise",
            "velocity_noise",
            "initial_error",
        ):
            value = as_real(name, getattr(self, name))
            if not math.isfinite(value) or value < 0.0:
                raise ConfigurationError(f"{name} must be finite and >= 0, got {value}")
        if self.payload_mass > 0.0 and self.payload_frame is None:
            raise ConfigurationError("payload_mass > 0 needs a payload_frame")
        for name in MODEL_DATA:
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, (tuple, list, np.ndarray)):
                object.__setattr__(self, name, _bounds_of(name, value))
                continue
            half = as_real(name, value)
            if not 0.0 <= half < 1.0:
                raise ConfigurationError(
                    f"{name} must be a relative half-width in [0, 1) or a pair "
                    f"(lo, hi) of absolute bounds, got {value!r}"
                )
            object.__setattr__(self, name, half)

    @property
    def declared_data(self) -> tuple[str, ...]:
        """The names of :data:`~robust_ctrl.model.model_data.MODEL_DATA` declared."""
        return tuple(n for n in MODEL_DATA if getattr(self, n) is not None)

    def data_bounds(
        self, robot: RobotModel
    ) -> dict[str, tuple[FloatArray, FloatArray]]:
        """The range of each declared model datum on ``robot``.

        A half-width r gives the model's value times (1 +- r), absolute
        bounds themselves.

        Returns:
            By name of :attr:`declared_data`, (lo, hi) each shape (nv,), in
            the datum's unit.

        Raises:
            ConfigurationError: If a bound is a vector of another length than
                nv, or declared stiction lies below the Coulomb level at
                either end (naming the joint).
        """
        out = {}
        for name in self.declared_data:
            value = getattr(self, name)
            if isinstance(value, float):
                nominal = model_values(robot, name)
                out[name] = ((1.0 - value) * nominal, (1.0 + value) * nominal)
            else:
                out[name] = _per_joint(name, value, robot)
        if "stiction" in out:
            _, coulomb = self.friction_bounds(robot)
            for end, static, level in zip(
                ("lo", "hi"), out["stiction"], coulomb, strict=True
            ):
                below = static < level
                if np.any(below):
                    j = int(np.flatnonzero(below)[0])
                    raise ConfigurationError(
                        f"stiction {end} must be at least the Coulomb level's "
                        f"{end} on every joint (static friction is at least the "
                        f"sliding one), got {static[j]:g} < {level[j]:g} N m on "
                        f"{robot.dof_names[j]!r}"
                    )
        return out

    def static_bounds(self, robot: RobotModel) -> tuple[FloatArray, FloatArray]:
        """The range of the true static friction Fs on ``robot``, in N m.

        Declared stiction's bounds, or, when it is not drawn, Fs following
        the Coulomb level's bounds (the Coulomb bounds themselves on a robot
        without stiction).

        Returns:
            (lo, hi), each shape (nv,), with lo >= the Coulomb level's lo and
            hi >= its hi.
        """
        _, (coulomb_lo, coulomb_hi) = self.friction_bounds(robot)
        if self.stiction is not None:
            return self.data_bounds(robot)["stiction"]
        lo = static_following(robot, coulomb_lo)
        hi = static_following(robot, coulomb_hi)
        if lo is None or hi is None:
            return coulomb_lo, coulomb_hi
        return lo, hi

    def friction_bounds(
        self, robot: RobotModel
    ) -> tuple[tuple[FloatArray, FloatArray], tuple[FloatArray, FloatArray]]:
        """The range of the true viscous and Coulomb coefficients on ``robot``.

        Absolute bounds where declared, else the model's values times
        (1 +- ``friction``).

        Returns:
            ((lo, hi) viscous, (lo, hi) Coulomb), each array shape (nv,), in
            N m s / rad and N m.

        Raises:
            ConfigurationError: If a bound is a vector of another length than nv.
        """
        out = []
        for name, nominal in (("viscous", robot.viscous), ("coulomb", robot.coulomb)):
            bounds = getattr(self, name)
            if bounds is None:
                out.append(
                    ((1.0 - self.friction) * nominal, (1.0 + self.friction) * nominal)
                )
                continue
            out.append(_per_joint(name, bounds, robot))
        return out[0], out[1]


def with_friction(
    robot: RobotModel,
    viscous: FloatArray | None = None,
    coulomb: FloatArray | None = None,
) -> RobotModel:
    """A copy of ``robot`` with these friction coefficients (None: kept).

    Args:
        robot: The robot; left unchanged.
        viscous: Viscous coefficients, shape (nv,), in N m s / rad; >= 0.
        coulomb: Coulomb levels, shape (nv,), in N m; >= 0. A robot's
            static friction follows them
            (:func:`~robust_ctrl.model.model_data.static_following`), so
            Fs >= h holds.

    Raises:
        ConfigurationError: On a wrong shape or a negative entry.
    """
    changed = robot.copy()
    if viscous is not None:
        changed.model.damping = as_gain("viscous", viscous, robot.nv, allow_zero=True)
    if coulomb is not None:
        changed.model.friction = as_gain("coulomb", coulomb, robot.nv, allow_zero=True)
        changed.static_friction = static_following(robot, changed.coulomb)
    return changed
