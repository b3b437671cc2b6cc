"""The declared uncertainty as a box of parameters, scaled by alpha.

An :class:`~robust_ctrl.model.uncertainty.UncertaintyDistribution` declares
independent ranges: per-link mass factors 1 +- m, per-joint viscous and
Coulomb factors 1 +- f, a payload in [0, P], a sinusoidal disturbance of
amplitude in [0, D] per joint (frequency and phase free), an initial error
in [-e0, e0]. :class:`UncertaintyBox` is that set as coordinates a search
can move in, each parameter named as its campaign-table column, and the box
scaled by alpha (alpha = 1 is what the user declared): half-widths alpha m
and alpha f, payload up to alpha P, amplitude up to alpha D, initial error up
to alpha e0. Frequencies and phases are not scaled: they are free within
their range at every alpha.

The declared model data (stiction, Stribeck velocity, motor lag, motor
delay, torque resolution, armature:
:data:`~robust_ctrl.model.model_data.MODEL_DATA`) are dimensions
``stiction_j``, ``stribeck_velocity_j``, ``motor_lag_j``, ``motor_delay_j``,
``torque_resolution_j`` and ``armature_j`` in their units, their bounds
scaled by alpha about the model's value as absolute friction bounds are
(:func:`scaled_bounds`); a member's stiction below its Coulomb level is
raised to it, as in a campaign.

Only the parameters that can change a run are searched: a friction factor
on a joint whose nominal friction is zero, or a range of zero width, is
left out (its value stays nominal), so a search moves in as few dimensions
as the declaration allows. Sensor noise is not searched (a noise sequence
is not a parameter of the plant); its seed is fixed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.campaign.draw import (
    DISTURBANCE_FREQUENCIES,
    Draw,
    draw_parameters,
    drawn_static,
)
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.disturbance import SinusoidalDisturbance
from robust_ctrl.model.model_data import MODEL_DATA, model_values
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import Bounds, UncertaintyDistribution

#: Largest alpha is this fraction of 1 / (the largest relative half-width):
#: at 1 / half-width a factor reaches zero (a massless link).
ALPHA_LIMIT_FRACTION = 0.999


def scaled_bounds(
    bounds: tuple[FloatArray, FloatArray], nominal: FloatArray, alpha: float
) -> tuple[FloatArray, FloatArray]:
    """Absolute friction bounds scaled by ``alpha`` about the model's value.

    ``nominal + alpha (bound - nominal)`` for each end, floored at 0 (a
    friction coefficient is never negative): alpha = 0 is the model's value,
    alpha = 1 the declared bounds.
    """
    lo, hi = bounds
    return (
        np.maximum(nominal + alpha * (lo - nominal), 0.0),
        np.maximum(nominal + alpha * (hi - nominal), 0.0),
    )


def coulomb_at(
    declared: UncertaintyDistribution, robot: RobotModel, alpha: float
) -> tuple[FloatArray, FloatArray]:
    """The range of the Coulomb levels at scale ``alpha``, each shape (nv,), N m."""
    _, bounds = declared.friction_bounds(robot)
    if declared.coulomb is not None:
        return scaled_bounds(bounds, robot.coulomb, alpha)
    half = alpha * declared.friction
    return (1.0 - half) * robot.coulomb, (1.0 + half) * robot.coulomb


def scaled_data(
    declared: UncertaintyDistribution, robot: RobotModel, alpha: float
) -> dict[str, tuple[FloatArray, FloatArray]]:
    """Each declared model datum's bounds at scale ``alpha``, about the model's.

    Stiction's ends are held at least the Coulomb level's ends at the same
    alpha (:func:`coulomb_at`), so every member keeps Fs >= h.

    Returns:
        By name of ``declared.declared_data``, (lo, hi) each shape (nv,).
    """
    out = {}
    for name, bounds in declared.data_bounds(robot).items():
        out[name] = scaled_bounds(bounds, model_values(robot, name), alpha)
    if "stiction" in out:
        floor = coulomb_at(declared, robot, alpha)
        lo, hi = out["stiction"]
        out["stiction"] = (np.maximum(lo, floor[0]), np.maximum(hi, floor[1]))
    return out


def scaled_distribution(
    declared: UncertaintyDistribution, alpha: float, robot: RobotModel | None = None
) -> UncertaintyDistribution:
    """``declared`` with every range scaled by ``alpha`` (frequencies, noise kept).

    Half-widths of the mass and friction factors, the largest payload, the
    disturbance amplitude, the initial error and the model data's relative
    half-widths are multiplied by ``alpha``; absolute friction and model data
    bounds are scaled about ``robot``'s values (:func:`scaled_bounds`).

    Raises:
        ConfigurationError: If absolute bounds are declared and ``robot`` is
            None.
    """
    absolute: dict[str, Bounds | None] = {
        "viscous": declared.viscous,
        "coulomb": declared.coulomb,
    }
    if declared.viscous is not None or declared.coulomb is not None:
        if robot is None:
            raise ConfigurationError(
                "scaling absolute friction bounds needs the robot (their "
                "nominal values): pass robot="
            )
        bounds = declared.friction_bounds(robot)
        for k, (name, nominal) in enumerate(
            (("viscous", robot.viscous), ("coulomb", robot.coulomb))
        ):
            if getattr(declared, name) is not None:
                lo, hi = scaled_bounds(bounds[k], nominal, alpha)
                absolute[name] = (tuple(lo.tolist()), tuple(hi.tolist()))
    data: dict[str, object] = {}
    relative = all(
        isinstance(getattr(declared, n), float) for n in declared.declared_data
    )
    if relative and "stiction" not in declared.declared_data:
        data = {n: alpha * getattr(declared, n) for n in declared.declared_data}
    elif robot is None:
        raise ConfigurationError(
            "scaling absolute model data bounds or stiction needs the robot "
            "(their nominal values): pass robot="
        )
    else:
        data = {
            name: (tuple(lo.tolist()), tuple(hi.tolist()))
            for name, (lo, hi) in scaled_data(declared, robot, alpha).items()
        }
    return dataclasses.replace(
        declared,
        mass=alpha * declared.mass,
        friction=alpha * declared.friction,
        payload_mass=alpha * declared.payload_mass,
        disturbance=alpha * declared.disturbance,
        initial_error=alpha * declared.initial_error,
        viscous=absolute["viscous"],
        coulomb=absolute["coulomb"],
        **data,  # type: ignore[arg-type]
    )


@dataclass(frozen=True)
class UncertaintyBox:
    """The declared set as named coordinates, at a scale alpha.

    Build it with :meth:`of`. Coordinates run over [0, 1] in every searched
    dimension (:meth:`point` maps them to parameters), so a search sees a
    unit cube whatever the units.

    Attributes:
        declared: The distribution as the user declared it (alpha = 1).
        alpha: Scale of the box; in [0, :attr:`largest_alpha`].
        names: The searched parameters, as campaign-table columns.
        lower: Their lowest values at this alpha, shape (d,).
        upper: Their highest values at this alpha, shape (d,).
        n_links: Links of the robot (joints with degrees of freedom).
        nv: Degrees of freedom.
        sensor_seed: The fixed seed of the sensor noise (when noise is
            declared).
        viscous_abs: Lowest absolute viscous coefficients at this alpha,
            shape (nv,) (the value of those not searched), or None when
            declared as factors.
        coulomb_abs: Likewise for the Coulomb levels.
        data_lowest: Per declared model datum (its name in
            :data:`~robust_ctrl.model.model_data.MODEL_DATA`), its lowest
            values at this alpha, shape (nv,) (the value of those not
            searched).
        coulomb_model: The robot's Coulomb levels, shape (nv,), in N m: a
            member's stiction is raised to its Coulomb level.
    """

    declared: UncertaintyDistribution
    alpha: float
    names: tuple[str, ...]
    lower: FloatArray
    upper: FloatArray
    n_links: int
    nv: int
    sensor_seed: int
    viscous_abs: FloatArray | None = None
    coulomb_abs: FloatArray | None = None
    data_lowest: dict[str, FloatArray] = dataclasses.field(default_factory=dict)
    coulomb_model: FloatArray | None = None

    @classmethod
    def of(
        cls,
        declared: UncertaintyDistribution,
        robot: RobotModel,
        alpha: float = 1.0,
        sensor_seed: int = 0,
    ) -> UncertaintyBox:
        """The box of ``declared`` on ``robot`` at scale ``alpha``.

        Raises:
            ConfigurationError: If ``alpha`` is negative, not finite, or
                beyond :meth:`largest_alpha_of` (a factor would reach zero).
        """
        largest = cls.largest_alpha_of(declared)
        if not (math.isfinite(alpha) and 0.0 <= alpha <= largest):
            raise ConfigurationError(
                f"alpha must be in [0, {largest:.6g}] (beyond it a mass or "
                f"friction factor reaches zero), got {alpha!r}"
            )
        d = declared
        names: list[str] = []
        lower: list[float] = []
        upper: list[float] = []

        # what is searched follows the declaration, not alpha: the same
        # coordinates then name the same member direction at every alpha
        def add(name: str, searched: bool, low: float, high: float) -> None:
            if searched:
                names.append(name)
                lower.append(low)
                upper.append(high)

        a = alpha
        for i in range(len(robot.joint_names)):
            add(f"mass_{i + 1}", d.mass > 0.0, 1.0 - a * d.mass, 1.0 + a * d.mass)
        bounds = d.friction_bounds(robot)
        lowest: dict[str, FloatArray | None] = {"viscous": None, "coulomb": None}
        for k, (prefix, nominal) in enumerate(
            (("viscous", robot.viscous), ("coulomb", robot.coulomb))
        ):
            if getattr(d, prefix) is not None:
                lo, hi = scaled_bounds(bounds[k], nominal, a)
                lowest[prefix] = lo
                for j in range(robot.nv):
                    searched = bounds[k][1][j] > bounds[k][0][j]
                    add(f"{prefix}_abs_{j + 1}", searched, lo[j], hi[j])
                continue
            for j in range(robot.nv):
                add(
                    f"{prefix}_{j + 1}",
                    d.friction > 0.0 and nominal[j] != 0.0,
                    1.0 - a * d.friction,
                    1.0 + a * d.friction,
                )
        declared_data = d.data_bounds(robot)
        data_lowest = {}
        for name, (lo, hi) in scaled_data(d, robot, a).items():
            data_lowest[name] = lo
            for j in range(robot.nv):
                searched = declared_data[name][1][j] > declared_data[name][0][j]
                add(f"{name}_{j + 1}", searched, lo[j], hi[j])
        payload = d.payload_frame is not None and d.payload_mass > 0.0
        add("payload", payload, 0.0, a * d.payload_mass)
        disturbed = d.disturbance > 0.0
        for j in range(robot.nv):
            add(f"disturbance_amplitude_{j + 1}", disturbed, 0.0, a * d.disturbance)
        for j in range(robot.nv):
            add(f"disturbance_frequency_{j + 1}", disturbed, *DISTURBANCE_FREQUENCIES)
        for j in range(robot.nv):
            add(f"disturbance_phase_{j + 1}", disturbed, 0.0, 2.0 * math.pi)
        for j in range(robot.nv):
            add(
                f"initial_error_{j + 1}",
                d.initial_error > 0.0,
                -a * d.initial_error,
                a * d.initial_error,
            )
        return cls(
            declared,
            float(alpha),
            tuple(names),
            np.array(lower),
            np.array(upper),
            len(robot.joint_names),
            robot.nv,
            int(sensor_seed),
            lowest["viscous"],
            lowest["coulomb"],
            data_lowest,
            robot.coulomb,
        )

    @staticmethod
    def largest_alpha_of(declared: UncertaintyDistribution) -> float:
        """The largest scale of ``declared``: a factor would reach zero past it.

        :data:`ALPHA_LIMIT_FRACTION` / the widest relative half-width (mass,
        friction, a model datum's), and never below 1 (what was declared:
        every half-width < 1); inf when none is declared.
        """
        halves = [getattr(declared, n) for n in declared.declared_data]
        widest = max(
            declared.mass,
            declared.friction,
            *(h for h in halves if isinstance(h, float)),
        )
        return math.inf if widest == 0.0 else max(1.0, ALPHA_LIMIT_FRACTION / widest)

    @property
    def largest_alpha(self) -> float:
        """:meth:`largest_alpha_of` the declared distribution."""
        return self.largest_alpha_of(self.declared)

    @property
    def dimension(self) -> int:
        """Number of searched parameters, d."""
        return len(self.names)

    def scaled(self, alpha: float, robot: RobotModel) -> UncertaintyBox:
        """The same declaration at another ``alpha``."""
        return self.of(self.declared, robot, alpha, self.sensor_seed)

    def distribution(self) -> UncertaintyDistribution:
        """The declared distribution at this alpha (what a campaign would draw)."""
        d = self.declared
        if (
            self.viscous_abs is None
            and self.coulomb_abs is None
            and not self.data_lowest
        ):
            return scaled_distribution(d, self.alpha)
        absolute: dict[str, Bounds | None] = {"viscous": None, "coulomb": None}
        absolute |= {name: None for name in d.declared_data}
        for name, lowest in (
            ("viscous", self.viscous_abs),
            ("coulomb", self.coulomb_abs),
            *self.data_lowest.items(),
        ):
            if lowest is not None:
                highest = lowest.copy()
                prefix = name if name in MODEL_DATA else f"{name}_abs"
                for j in range(self.nv):
                    column = f"{prefix}_{j + 1}"
                    if column in self.names:
                        highest[j] = self.upper[self.names.index(column)]
                absolute[name] = (tuple(lowest.tolist()), tuple(highest.tolist()))
        cleared: dict[str, Any] = {name: None for name in absolute}
        return dataclasses.replace(
            scaled_distribution(dataclasses.replace(d, **cleared), self.alpha),
            **absolute,  # type: ignore[arg-type]
        )

    def values(self, unit: FloatArray) -> FloatArray:
        """Parameters of unit coordinates ``unit`` (d,) in [0, 1]."""
        unit = np.clip(np.asarray(unit, dtype=float), 0.0, 1.0)
        return self.lower + unit * (self.upper - self.lower)

    def draw(self, unit: FloatArray, index: int) -> Draw:
        """The member at unit coordinates ``unit`` as a campaign draw.

        Parameters the box does not search keep their nominal values (factor
        1, no payload, no disturbance, no initial error).
        """
        chosen = dict(zip(self.names, self.values(unit), strict=True))

        def joints(prefix: str, count: int, default: float) -> FloatArray:
            return np.array(
                [chosen.get(f"{prefix}_{j + 1}", default) for j in range(count)]
            )

        nv = self.nv
        disturbance = None
        if self.declared.disturbance > 0.0:
            middle = 0.5 * sum(DISTURBANCE_FREQUENCIES)
            disturbance = SinusoidalDisturbance(
                joints("disturbance_amplitude", nv, 0.0),
                joints("disturbance_frequency", nv, middle),
                joints("disturbance_phase", nv, 0.0),
            )
        data = {
            name: np.array(
                [chosen.get(f"{name}_{j + 1}", lowest[j]) for j in range(nv)]
            )
            for name, lowest in self.data_lowest.items()
        }
        coulomb = joints("coulomb", nv, 1.0)
        coulomb_abs = self._absolute("coulomb", self.coulomb_abs, chosen)
        if "stiction" in data and self.coulomb_model is not None:
            data["stiction"] = drawn_static(
                self.coulomb_model, data["stiction"], coulomb, coulomb_abs
            )
        return Draw(
            index=index,
            mass=joints("mass", self.n_links, 1.0),
            viscous=joints("viscous", nv, 1.0),
            coulomb=coulomb,
            payload=float(chosen.get("payload", 0.0)),
            disturbance=disturbance,
            initial_error=joints("initial_error", nv, 0.0),
            sensor_seed=self.sensor_seed,
            viscous_abs=self._absolute("viscous", self.viscous_abs, chosen),
            coulomb_abs=coulomb_abs,
            **data,
        )

    def _absolute(
        self, prefix: str, lowest: FloatArray | None, chosen: dict[str, float]
    ) -> FloatArray | None:
        """Absolute coefficients of a member: searched ones chosen, others fixed."""
        if lowest is None:
            return None
        return np.array(
            [chosen.get(f"{prefix}_abs_{j + 1}", lowest[j]) for j in range(self.nv)]
        )

    def parameters(self, unit: FloatArray) -> dict[str, object]:
        """Every drawn parameter of the member at ``unit``, by table column."""
        return draw_parameters(self.draw(unit, 0), self.distribution())

    def vertices(self) -> list[FloatArray]:
        """The box's vertices that matter, in unit coordinates.

        All heavy (every mass factor high, the payload at its largest) and
        all light (low, no payload), each with friction high and low, and the
        heavy and light arms with the payload the other way round;
        disturbance amplitudes at their largest (frequency and phase at the
        middle of their range), initial errors at both corners. Duplicates
        (when a group is not searched) appear once.
        """
        groups = {
            "mass": [n.startswith("mass_") for n in self.names],
            # the model data (stiction, motors, armature) go with friction:
            # the heavy vertex has the most of every loss and lag
            "friction": [
                n.startswith(("viscous_", "coulomb_", *MODEL_DATA)) for n in self.names
            ],
            "payload": [n == "payload" for n in self.names],
            "error": [n.startswith("initial_error_") for n in self.names],
        }
        masks = {k: np.array(v, dtype=bool) for k, v in groups.items()}
        amplitude = np.array(
            [n.startswith("disturbance_amplitude_") for n in self.names], dtype=bool
        )
        base = np.full(self.dimension, 0.5)
        base[amplitude] = 1.0
        found: list[FloatArray] = []
        for mass, friction, payload, error in (
            (1, 1, 1, 1),
            (0, 0, 0, 0),
            (1, 0, 1, 0),
            (0, 1, 0, 1),
            (1, 1, 0, 0),
            (0, 0, 1, 1),
        ):
            x = base.copy()
            for mask, level in (
                (masks["mass"], mass),
                (masks["friction"], friction),
                (masks["payload"], payload),
                (masks["error"], error),
            ):
                x[mask] = float(level)
            if not any(np.array_equal(x, y) for y in found):
                found.append(x)
        return found

    def space_filling(self, count: int, rng: np.random.Generator) -> FloatArray:
        """``count`` points of a Latin hypercube of the unit box, (count, d).

        Every dimension's range is cut into ``count`` strata, each holding
        one point, so even a small design spreads over every parameter.
        """
        d = self.dimension
        strata = np.array([rng.permutation(count) for _ in range(d)]).T
        return (strata + rng.uniform(size=(count, d))) / count

    def describe(self) -> str:
        """What is searched, in one line (for reports)."""
        d = self.declared
        parts = [f"alpha = {self.alpha:.4g}"]
        if d.mass > 0.0:
            parts.append(f"mass x (1 +- {self.alpha * d.mass:.3g})")
        if d.friction > 0.0:
            parts.append(f"friction x (1 +- {self.alpha * d.friction:.3g})")
        for name, unit, lowest in (
            ("viscous", "N m s/rad", self.viscous_abs),
            ("coulomb", "N m", self.coulomb_abs),
        ):
            if lowest is not None:
                lo, hi = getattr(self.distribution(), name)
                low, high = np.round(lo, 4).tolist(), np.round(hi, 4).tolist()
                parts.append(f"{name} {low}-{high} {unit}")
        for name in self.data_lowest:
            lo, hi = getattr(self.distribution(), name)
            low, high = np.round(lo, 6).tolist(), np.round(hi, 6).tolist()
            parts.append(f"{name} {low}-{high} {MODEL_DATA[name]}")
        if d.payload_frame is not None and d.payload_mass > 0.0:
            parts.append(
                f"payload 0-{self.alpha * d.payload_mass:.3g} kg on {d.payload_frame!r}"
            )
        if d.disturbance > 0.0:
            parts.append(f"disturbance <= {self.alpha * d.disturbance:.3g} N m")
        if d.initial_error > 0.0:
            parts.append(f"initial error <= {self.alpha * d.initial_error:.3g}")
        return f"{', '.join(parts)}: {self.dimension} parameters"
