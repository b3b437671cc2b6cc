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

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.controllers.base import TrackingState
from robust_ctrl.controllers.registry import Parameters, registration
from robust_ctrl.design.basis import ZOH_LIMIT, DesignBasis
from robust_ctrl.errors import (
    ConfigurationError,
    DesignWarning,
    InfeasibleReferenceError,
)
from robust_ctrl.nominal import NominalModel
from robust_ctrl.reference import ReferencePoint
from robust_ctrl.simulation import held_mode

#: Fraction of the requested bandwidth below which a joint counts as not
#: held at the rate (a DesignWarning names it).
MIN_BANDWIDTH_FRACTION = 0.5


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
        notes,
    )


@dataclass(frozen=True)
class DesignReport:
    """The gains of every law of a problem, with the checks behind them.

    Attributes:
        source: Where the gains come from (a sentence).
        basis: What the design and the checks were computed from.
        laws: Per controller key, its :class:`LawReport`.
        physics_step: Integration step chosen under the control period, s.
        for_the_rate: Whether the gains were sized for ``basis.control_period``
            (:meth:`design`); given gains (:meth:`given`) hold at any rate,
            and their checks are redone by the simulator.
    """

    source: str
    basis: DesignBasis
    laws: Mapping[str, LawReport]
    physics_step: float
    for_the_rate: bool = False

    @classmethod
    def design(
        cls, basis: DesignBasis, names: Iterable[str] = CONTROLLER_NAMES
    ) -> DesignReport:
        """Design every law in ``names`` from ``basis`` and check it.

        Warns:
            DesignWarning: Naming the joints where the bandwidth cannot be met
                at this rate, with the ways out; and naming every joint whose
                needed torque exceeds its effort limit.
        """
        laws = {}
        for name in names:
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

    def infeasibility_error(self) -> InfeasibleReferenceError | None:
        """The error a run of an infeasible reference raises, or None."""
        bad = self.infeasible()
        if not bad:
            return None
        names = self.joint_names
        need = self.basis.required_torque
        limit = self.effort_limit()
        parts = ", ".join(
            f"{names[j]} needs {need[j]:.3g} N m (limit {limit[j]:.3g} N m)"
            for j in bad
        )
        return InfeasibleReferenceError(
            f"the reference is infeasible over the declared uncertainty: {parts}; "
            "slow or shrink the reference, lighten the payload, or pick an arm "
            "with stronger actuators",
            [names[j] for j in bad],
            [float(need[j]) for j in bad],
            [float(limit[j]) for j in bad],
        )

    def warn(self, stacklevel: int = 2) -> None:
        """Emit the report's DesignWarnings (infeasible joints, unmet bandwidth).

        Args:
            stacklevel: As for :func:`warnings.warn`, counted from the caller.
        """
        error = self.infeasibility_error()
        if error is not None:
            warnings.warn(str(error), DesignWarning, stacklevel=stacklevel)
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
        lines = [
            f"Design of {b.nominal.name!r}: {self.source}",
            f"  control period {b.control_period:g} s, physics step "
            f"{self.physics_step:g} s, bandwidth {b.bandwidth:g} rad/s",
            f"  declared uncertainty: mass and inertia +-{100 * u.mass:g} %, "
            f"friction +-{100 * u.friction:g} %{payload}",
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
