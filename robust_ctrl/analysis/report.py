"""DesignReport: every law's gains for one problem, and why they are what they are.

:meth:`DesignReport.design` asks each registered law for its design from a
:class:`~robust_ctrl.design.basis.DesignBasis` (nominal model, declared
uncertainty, rate, bandwidth) and checks the outcome: the zero-order-hold
mode of the whole loop, boundary layers included, over the lightest member
of the set; robust gains against their bounds; the torque the reference
needs against the effort limits. :meth:`DesignReport.given` checks gains a
user (or the paper) chose, the same way.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.analysis.motor import motor_findings
from robust_ctrl.analysis.zoh import held_mode
from robust_ctrl.controllers.base import TrackingState
from robust_ctrl.controllers.registry import (
    Parameters,
    controller_names,
    registration,
)
from robust_ctrl.design.basis import ZOH_LIMIT, DesignBasis
from robust_ctrl.engine.spec import TrackingSpec, default_spec
from robust_ctrl.errors import (
    ConfigurationError,
    DesignWarning,
    InfeasibleReferenceError,
)
from robust_ctrl.model.limits import JointLimits
from robust_ctrl.model.model_data import MODEL_DATA
from robust_ctrl.model.nominal import NominalModel
from robust_ctrl.model.units import dof_units
from robust_ctrl.reference.base import ReferencePoint

#: Fraction of the requested bandwidth below which a joint counts as not
#: held at the rate (a DesignWarning names it).
MIN_BANDWIDTH_FRACTION = 0.5
NAN = float("nan")


class _Excess(NamedTuple):
    """One way a reference leaves what a joint allows."""

    joint: int
    kind: str
    value: float
    limit: float
    time: float
    text: str


@dataclass(frozen=True)
class LawReport:
    """One law's gains and checks.

    Attributes:
        name: Controller key.
        label: Human name.
        parameters: Constructor keyword arguments.
        binding: Per joint, what set the gains: ``"bandwidth"`` (met),
            ``"layer"`` (phi from the layer condition), ``"zoh"`` (capped
            by the rate), ``"given"`` (not designed).
        reached: Per joint, the bandwidth the gains reach, in rad / s (NaN
            for given gains).
        zoh: T lambda_max of the held loop, boundary layer included, over
            the reference and the lightest member of the set (stable < 2).
        zoh_joint: Joint that moves most in that mode.
        zoh_term: ``"linear"`` or ``"layer"``: the term that dominates it.
        envelope: Largest |tau| per joint the law may command near the
            reference, N m (N): the torque needed plus what its switching
            gain or adaptive bound adds (``Registration.envelope``).
        notes: Further lines of the report.
    """

    name: str
    label: str
    parameters: Parameters
    binding: tuple[str, ...]
    reached: FloatArray
    zoh: float
    zoh_joint: int
    zoh_term: str
    envelope: FloatArray
    notes: tuple[str, ...] = ()


def _check(
    name: str,
    parameters: Parameters,
    binding: tuple[str, ...],
    reached: FloatArray,
    notes: tuple[str, ...],
    basis: DesignBasis,
) -> LawReport:
    entry = registration(name)
    controller = entry.build(NominalModel(basis.nominal), parameters)
    q_d, dq_d, ddq_d = basis.states
    zero = np.zeros(basis.nv)
    viscous = np.diag(basis.viscous_max)
    fastest, joint, term = 0.0, 0, "linear"
    for k in range(len(basis.times)):
        x = TrackingState(
            float(basis.times[k]),
            q_d[k],
            dq_d[k],
            ReferencePoint(q_d[k], dq_d[k], ddq_d[k]),
            zero,
            zero,
        )
        mode = held_mode(
            basis.light_inverse[k],
            controller.velocity_gain(x) + viscous,
            controller.layer_gain(x),
            name,
        )
        if mode[0] > fastest:
            fastest, joint, term = mode
    return LawReport(
        name,
        entry.label,
        parameters,
        binding,
        reached,
        basis.control_period * fastest,
        joint,
        term,
        entry.torque_envelope(basis, parameters),
        notes,
    )


@dataclass(frozen=True)
class DesignReport:
    """The gains of every law of a problem, with the checks behind them.

    Attributes:
        source: Where the gains come from (a sentence).
        basis: What the design and the checks were computed from.
        laws: Per controller key, its :class:`LawReport`.
        physics_step: Integration step chosen under the control period, s, or
            ``"auto"``: Dormand-Prince 5(4) substeps chosen per period by
            each run (:mod:`robust_ctrl.engine.auto_step`).
        step_tolerance: With ``"auto"``, its error per control period
            (q in rad or m, dq in rad / s or m / s); None otherwise.
        for_the_rate: Whether the gains were sized for ``basis.control_period``
            (:meth:`design`); given gains (:meth:`given`) hold at any rate,
            and their checks are redone by the simulator.
    """

    source: str
    basis: DesignBasis
    laws: Mapping[str, LawReport]
    physics_step: float | Literal["auto"]
    for_the_rate: bool = False
    step_tolerance: tuple[float, float] | None = None

    @classmethod
    def design(
        cls, basis: DesignBasis, names: Iterable[str] | None = None
    ) -> DesignReport:
        """Design every law in ``names`` from ``basis`` and check it.

        Args:
            basis: What the design may know.
            names: Controller keys; every key registered when the call is
                made when None.

        Warns:
            DesignWarning: Naming the joints where the bandwidth cannot be met
                at this rate, with the ways out; and naming every joint whose
                needed torque exceeds its effort limit.
        """
        laws = {}
        for name in controller_names() if names is None else names:
            designed = registration(name).design(basis)
            laws[name] = _check(
                name,
                designed.parameters,
                designed.binding,
                designed.reached,
                designed.notes,
                basis,
            )
        report = cls(
            f"designed from the nominal model, the declared uncertainty and "
            f"{1.0 / basis.control_period:.4g} Hz",
            basis,
            laws,
            basis.physics_step(),
            for_the_rate=True,
        )
        report.warn(stacklevel=4)
        return report

    @classmethod
    def given(
        cls,
        basis: DesignBasis,
        parameters: Mapping[str, Parameters],
        source: str = "given gains",
        physics_step: float | None = None,
    ) -> DesignReport:
        """Check gains chosen elsewhere (e.g. Section 6's) against ``basis``."""
        unknown = np.full(basis.nv, np.nan)
        laws = {
            name: _check(name, p, ("given",) * basis.nv, unknown, (), basis)
            for name, p in parameters.items()
        }
        return cls(
            source,
            basis,
            laws,
            basis.physics_step() if physics_step is None else physics_step,
        )

    def with_step(
        self,
        physics_step: float | Literal["auto"],
        step_tolerance: tuple[float, float] | None = None,
    ) -> DesignReport:
        """This report with the physics step the problem takes.

        Args:
            physics_step: A step in s, or ``"auto"``.
            step_tolerance: The automatic step's (q_tol, dq_tol); ignored for
                a fixed step.
        """
        auto = physics_step == "auto"
        return dataclasses.replace(
            self,
            physics_step=physics_step,
            step_tolerance=step_tolerance if auto else None,
        )

    def _step_text(self) -> str:
        """The physics step as the report states it."""
        if self.physics_step != "auto":
            return f"{self.physics_step:g} s"
        text = "auto (Dormand-Prince 5(4) substeps per control period"
        if self.step_tolerance is not None:
            q_tol, dq_tol = self.step_tolerance
            text += f", error <= {q_tol:g} rad and {dq_tol:g} rad/s per period"
        return text + ")"

    def parameters(self, name: str) -> Parameters:
        """Constructor keyword arguments of ``name``.

        Raises:
            ValueError: If the report has no such law.
        """
        if name not in self.laws:
            raise ConfigurationError(
                f"the design has no controller {name!r}; it has {tuple(self.laws)}"
            )
        return self.laws[name].parameters

    def replace(self, name: str, **parameters: object) -> DesignReport:
        """A report with some of ``name``'s parameters replaced (and rechecked).

        Raises:
            ValueError: If the report has no such law.
        """
        merged = {**self.parameters(name), **parameters}
        laws = dict(self.laws)
        laws[name] = _check(
            name,
            merged,
            ("given",) * self.basis.nv,
            np.full(self.basis.nv, np.nan),
            (),
            self.basis,
        )
        return dataclasses.replace(self, laws=laws)

    @property
    def joint_names(self) -> list[str]:
        """One name per degree of freedom."""
        return self.basis.nominal.dof_names

    def effort_limit(self) -> FloatArray:
        """Effort limits of the nominal model, inf where unknown (0), (nv,)."""
        limit = self.basis.nominal.effort_limit
        return np.where(limit > 0.0, limit, np.inf)

    def infeasible(self) -> list[int]:
        """Joints whose needed torque over the set exceeds their effort limit."""
        need = self.basis.required_torque
        return [int(j) for j in np.flatnonzero(need > self.effort_limit())]

    def overdriven(self) -> dict[str, list[int]]:
        """Per law, the joints its torque envelope takes past the effort limit.

        Joints whose needed torque alone exceeds the limit are left to
        :meth:`infeasible`: no law fits there.
        """
        limit = self.effort_limit()
        need = self.basis.required_torque
        out = {}
        for name, law in self.laws.items():
            joints = np.flatnonzero((law.envelope > limit) & (need <= limit))
            if joints.size:
                out[name] = [int(j) for j in joints]
        return out

    def default_spec(self) -> TrackingSpec:
        """The tracking spec a study of this design is judged by when none is given.

        See :func:`robust_ctrl.engine.spec.default_spec`: settle time half the
        duration, max |e| 5 % of each joint's motion (at least 1e-3 rad or
        m), at most 5 % of the time at an effort limit, limits held.
        """
        return default_spec(self.basis.motion)

    def unmet(self) -> dict[str, list[str]]:
        """Per law, the joints the rate holds below half the bandwidth."""
        names = self.joint_names
        floor = MIN_BANDWIDTH_FRACTION * self.basis.bandwidth
        out = {}
        for name, law in self.laws.items():
            joints = [names[j] for j in np.flatnonzero(law.reached < floor)]
            if joints:
                out[name] = joints
        return out

    def infeasibility_error(
        self, torque: bool = True
    ) -> InfeasibleReferenceError | None:
        """The error a run of an infeasible reference raises, or None.

        A reference is infeasible where it leaves a joint's position or
        velocity limits (always checked, :data:`LIMIT_SAMPLES` samples) or,
        with ``torque``, where the torque it needs over the declared set
        exceeds an effort limit.
        """
        b = self.basis
        names = self.joint_names
        units = dof_units(b.nominal.model)
        limits = JointLimits.from_model(b.nominal.model)
        found: list[_Excess] = []
        for j in map(int, np.flatnonzero(b.position_excess > 0.0)):
            t, q = float(b.position_excess_time[j]), float(b.position_reached[j])
            bound = float(limits.upper[j] if q > limits.upper[j] else limits.lower[j])
            unit = units[j].position
            text = (
                f"{names[j]} reaches {q:.4g} {unit} at t = {t:.4g} s, "
                f"{b.position_excess[j]:.3g} {unit} past its position limit "
                f"{bound:.4g} {unit}"
            )
            found.append(_Excess(j, "position", q, bound, t, text))
        for j in map(int, np.flatnonzero(b.velocity_excess > 0.0)):
            t, bound = float(b.velocity_excess_time[j]), float(limits.velocity[j])
            speed = bound + float(b.velocity_excess[j])
            unit = units[j].velocity
            text = (
                f"{names[j]} moves at {speed:.4g} {unit} at t = {t:.4g} s against "
                f"its velocity limit {bound:.4g} {unit}"
            )
            found.append(_Excess(j, "velocity", speed, bound, t, text))
        if torque:
            need, limit = b.required_torque, self.effort_limit()
            for j in self.infeasible():
                unit = units[j].effort
                text = (
                    f"{names[j]} needs {need[j]:.3g} {unit} (limit {limit[j]:.3g} "
                    f"{unit})"
                )
                found.append(
                    _Excess(j, "torque", float(need[j]), float(limit[j]), NAN, text)
                )
        if not found:
            return None
        kinds = {excess.kind for excess in found}
        ways = []
        if kinds & {"position", "velocity"}:
            ways.append(
                "move the reference's centre or shrink its amplitude into the "
                "joint limits, or slow it"
            )
        if "torque" in kinds:
            ways.append(
                "slow or shrink the reference, lighten the payload, or pick an "
                "arm with stronger actuators"
            )
        scope = " over the declared uncertainty" if "torque" in kinds else ""
        return InfeasibleReferenceError(
            f"the reference is infeasible{scope}: "
            + ", ".join(excess.text for excess in found)
            + "; "
            + "; ".join(ways),
            [names[excess.joint] for excess in found],
            [excess.value for excess in found],
            [excess.limit for excess in found],
            [excess.kind for excess in found],
            [excess.time for excess in found],
        )

    def warn(self, stacklevel: int = 2) -> None:
        """Emit the report's DesignWarnings (infeasible joints, unmet bandwidth).

        And one per law and kind where the declared motor cannot follow its
        switching or bandwidth, or takes much of its phase margin
        (:func:`~robust_ctrl.analysis.motor.motor_findings`).

        Args:
            stacklevel: As for :func:`warnings.warn`, counted from the caller.
        """
        error = self.infeasibility_error()
        if error is not None:
            warnings.warn(str(error), DesignWarning, stacklevel=stacklevel)
        for finding in motor_findings(self.basis, self.laws):
            warnings.warn(finding, DesignWarning, stacklevel=stacklevel)
        overdriven = self.overdriven()
        if overdriven:
            limit, names = self.effort_limit(), self.joint_names
            units = dof_units(self.basis.nominal.model)
            need = self.basis.required_torque
            parts = []
            for j in sorted({j for js in overdriven.values() for j in js}):
                unit = units[j].effort
                laws = ", ".join(
                    f"{name} {self.laws[name].envelope[j]:.3g}"
                    for name, js in overdriven.items()
                    if j in js
                )
                parts.append(
                    f"on {names[j]} (needs {need[j]:.3g} {unit}, limit "
                    f"{limit[j]:.3g} {unit}) {laws}"
                )
            warnings.warn(
                "these laws cannot fit under the effort limits with their "
                "switching gain or adaptive bound on top of the torque the "
                "reference needs, and will saturate: "
                + "; ".join(parts)
                + " (a run reports the time spent at the limit: metrics.saturation)",
                DesignWarning,
                stacklevel=stacklevel,
            )
        unmet = self.unmet()
        if not unmet:
            return
        flagged = {j for js in unmet.values() for j in js}
        joints = [n for n in self.joint_names if n in flagged]
        armature = dict(zip(self.joint_names, self.basis.nominal.armature, strict=True))
        fixes = ["raise the control rate", "lower the bandwidth"]
        if any(armature[j] == 0.0 for j in joints):
            fixes.insert(
                0, "declare the actuators' armature (RobotModel.with_armature)"
            )
        warnings.warn(
            f"at T = {self.basis.control_period:g} s the zero-order-hold limit "
            f"holds {joints} below half the bandwidth "
            f"{self.basis.bandwidth:g} rad/s (for {list(unmet)}): "
            + ", ".join(fixes[:-1])
            + f" or {fixes[-1]}",
            DesignWarning,
            stacklevel=stacklevel,
        )

    def to_json(self) -> dict[str, Any]:
        """The numbers of the design report as plain data (NaN and inf as null).

        Per joint (in ``dof_names`` order, SI units as printed: kg m^2 or kg,
        N m or N): the inertia over the declared set, the armature, the torque
        the reference needs, the effort limit (null where unknown) and the
        model mismatch; per law its gains, the zero-order-hold check, the bound
        its switching gain must exceed, its torque envelope, the bandwidth it
        reaches and what bound each gain. The uncertainty holds the declared
        model data's bounds too (``stiction``, ``motor_lag`` ..., [lo, hi]
        per joint), those declared only.
        """
        b = self.basis
        names = self.joint_names
        u = b.uncertainty
        viscous, coulomb = u.friction_bounds(b.nominal)
        overdriven = self.overdriven()
        laws: dict[str, Any] = {}
        for name, law in self.laws.items():
            bound = registration(name).bound
            laws[name] = {
                "label": law.label,
                "parameters": {k: _plain(v) for k, v in law.parameters.items()},
                "zoh": _plain(law.zoh),
                "zoh_limit": ZOH_LIMIT,
                "zoh_stable": bool(law.zoh < ZOH_LIMIT),
                "zoh_term": law.zoh_term,
                "zoh_joint": names[law.zoh_joint],
                "bound": bound,
                "bound_values": None if bound is None else _plain(getattr(b, bound)),
                "envelope": _plain(law.envelope),
                "exceeds_effort_limit": [names[j] for j in overdriven.get(name, [])],
                "bandwidth": _plain(law.reached),
                "binding": list(law.binding),
                "notes": list(law.notes),
            }
        return {
            "robot": b.nominal.name,
            "source": self.source,
            "dof_names": names,
            "control_period": b.control_period,
            "physics_step": self.physics_step,
            "step_tolerance": (
                None if self.step_tolerance is None else list(self.step_tolerance)
            ),
            "bandwidth": b.bandwidth,
            "uncertainty": {
                "mass": u.mass,
                "friction": u.friction,
                "viscous": [_plain(viscous[0]), _plain(viscous[1])],
                "coulomb": [_plain(coulomb[0]), _plain(coulomb[1])],
                "payload_mass": u.payload_mass,
                "payload_frame": u.payload_frame,
                **{
                    name: [_plain(lo), _plain(hi)]
                    for name, (lo, hi) in u.data_bounds(b.nominal).items()
                },
            },
            "diagonal_coupling": b.diagonal_coupling,
            "full_coupling": b.full_coupling,
            "joints": {
                "inertia_min": _plain(b.inertia_low),
                "inertia_max": _plain(b.inertia),
                "inertia_effective": _plain(b.inertia_effective),
                "armature": _plain(b.nominal.armature),
                "required_torque": _plain(b.required_torque),
                "effort_limit": _plain(self.effort_limit()),
                "mismatch": _plain(b.mismatch),
                "infeasible": [names[j] for j in self.infeasible()],
            },
            "default_spec": self.default_spec().describe(),
            "laws": laws,
        }

    def __str__(self) -> str:
        """The report as a table per joint and per law."""
        b = self.basis
        names = self.joint_names
        width = max(12, *(len(n) for n in names)) + 2
        u = b.uncertainty
        payload = (
            f", payload <= {u.payload_mass:g} kg on {u.payload_frame!r}"
            if u.payload_frame is not None and u.payload_mass > 0.0
            else ""
        )
        relative = [n for n in ("viscous", "coulomb") if getattr(u, n) is None]
        friction = (
            [
                f"{'' if len(relative) == 2 else relative[0] + ' '}friction "
                f"+-{100 * u.friction:g} %"
            ]
            if relative
            else []
        )
        bounds = u.friction_bounds(b.nominal)
        for k, (name, unit) in enumerate(
            (("viscous", "N m s/rad"), ("coulomb", "N m"))
        ):
            if getattr(u, name) is not None:
                lo, hi = bounds[k]
                friction.append(f"{name} in [{_entries(lo)}, {_entries(hi)}] {unit}")
        for name, (lo, hi) in u.data_bounds(b.nominal).items():
            unit = MODEL_DATA[name]
            friction.append(f"{name} in [{_entries(lo)}, {_entries(hi)}] {unit}")
        lines = [
            f"Design of {b.nominal.name!r}: {self.source}",
            f"  control period {b.control_period:g} s, physics step "
            f"{self._step_text()}, bandwidth {b.bandwidth:g} rad/s",
            f"  declared uncertainty: mass and inertia +-{100 * u.mass:g} %, "
            f"{', '.join(friction)}{payload}",
            f"  coupling of M^-1: mu = {b.diagonal_coupling:.3g} (diagonal gains),"
            f" nu = {b.full_coupling:.3g} (gains times M_o)",
            "",
            f"{'joint':<{width}}{'M_ii min':>10}{'M_ii max':>10}{'M_eff':>10}"
            f"{'armature':>10}{'|tau| need':>12}{'limit':>9}{'mismatch':>10}",
        ]
        limit = self.effort_limit()
        armature = np.array(b.nominal.model.armature)
        for j, name in enumerate(names):
            flag = "  INFEASIBLE" if j in self.infeasible() else ""
            lines.append(
                f"{name:<{width}}{b.inertia_low[j]:>10.3g}{b.inertia[j]:>10.3g}"
                f"{b.inertia_effective[j]:>10.3g}{armature[j]:>10.3g}{b.required_torque[j]:>12.3g}"
                f"{limit[j]:>9.3g}{b.mismatch[j]:>10.3g}{flag}"
            )
        lines.append(
            "  (kg m^2 or kg, N m or N; M_eff = 1 / (M^-1)_ii of the lightest arm, "
            "which shapes the gain budget; limit inf = unknown)"
        )
        error = self.infeasibility_error(torque=False)
        if error is not None:
            lines.append(f"  REFERENCE OUTSIDE THE JOINT LIMITS: {error}")
        lines.append(f"  default tracking spec: {self.default_spec().describe()}")
        overdriven = self.overdriven()
        for name, law in self.laws.items():
            status = "ok" if law.zoh < ZOH_LIMIT else "UNSTABLE under zero-order hold"
            lines += [
                "",
                f"{law.label} [{name}]: T lambda_max = {law.zoh:.3g} (limit "
                f"{ZOH_LIMIT:g}, {status}; dominated by the {law.zoh_term} term "
                f"on {names[law.zoh_joint]})",
            ]
            for key, value in law.parameters.items():
                array = np.atleast_1d(np.asarray(value, dtype=float))
                if array.shape != (b.nv,):
                    continue
                lines.append(f"  {key:<16}" + " ".join(f"{v:>10.4g}" for v in array))
            bound = registration(name).bound
            if bound is not None:
                values = getattr(b, bound)
                lines.append(
                    f"  {'bound':<16}" + " ".join(f"{v:>10.4g}" for v in values)
                )
            lines.append(
                f"  {'|tau| envelope':<16}"
                + " ".join(f"{v:>10.4g}" for v in law.envelope)
                + ("  EXCEEDS AN EFFORT LIMIT" if name in overdriven else "")
            )
            if np.all(np.isfinite(law.reached)):
                lines.append(
                    f"  {'bandwidth':<16}"
                    + " ".join(f"{v:>10.4g}" for v in law.reached)
                )
            lines.append(
                f"  {'binding':<16}" + " ".join(f"{v:>10}" for v in law.binding)
            )
            lines += [f"  {note}" for note in law.notes]
        return "\n".join(lines)


def _entries(values: np.ndarray) -> str:
    """One number when every joint has it, else the per-joint list."""
    if np.all(values == values[0]):
        return f"{values[0]:.4g}"
    return "(" + ", ".join(f"{v:.4g}" for v in values) + ")"


def _plain(value: Any) -> Any:
    """A gain or a bound as JSON: arrays as lists, NaN and inf as null."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, str | int):
        return value
    array = np.asarray(value)
    if array.dtype.kind in "fiu":
        plain = [float(v) if np.isfinite(v) else None for v in array.ravel()]
        return plain[0] if array.ndim == 0 else plain
    return str(value)
