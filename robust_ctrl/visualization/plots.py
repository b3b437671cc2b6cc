"""Matplotlib figures that mirror the paper's (Figures 3-7), plus S, rho_hat, V.

Every function returns the ``matplotlib.figure.Figure`` it drew, so a caller
(or a test) can inspect the lines, labels and data, or save it. Pass the
robot (``robot=``, a :class:`~robust_ctrl.model.RobotModel` or
``pin.Model``) and each axis carries the joint's name and its unit
(:mod:`robust_ctrl.model.units`: rad or m, rad/s or m/s, N m or N); without it the
joints are numbered and, where a unit cannot be known, none is claimed.
Run labels that are controller keys (``"smc_sgn"``) are shown by their
registry names ("SMC (sgn)").

Readability rules every figure follows: the reference is a wide grey band
under the runs, so that a run tracking it exactly stays visible on it; a
trace that chatters (switches faster than the figure can show, e.g. sgn
SMC's +-k every step) is drawn faint with its moving average on top, the axis
is scaled to the averages and the legend gives the raw band it clips;
errors are signed and linear, with a second, zoomed panel when the runs'
errors differ by more than ``ZOOM_RATIO``; positive values that span decades
(IAE, V) get a log axis; legends sit outside the data.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np
import pinocchio as pin
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from robust_ctrl._validation import FloatArray
from robust_ctrl.controllers.registry import controller_names, label
from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.units import PRISMATIC, REVOLUTE, DofUnits, dof_units

#: Samples of a trace per moving-average window: about this many windows
#: span the time axis, as many as a figure 7 inches wide shows.
WINDOWS = 300

#: A window chatters when the raw trace's band (max - min) in it exceeds
#: this fraction of the panel's range (a visible band) and this many times
#: the change of the moving average across it (a smooth slope's band).
BAND_VISIBLE = 0.02
BAND_OVER_SLOPE = 4.0

#: A trace is drawn as a moving average when this fraction of its windows
#: chatters.
CHATTER_FRACTION = 0.02

#: Positive values spanning more than this factor get a log axis.
DECADE_SPAN = 10.0

#: The error panel gets a zoomed twin when the runs' peak errors differ by
#: more than this factor (the smaller run would be a flat line otherwise).
ZOOM_RATIO = 100.0

#: Margin around the drawn data when an axis is scaled to part of it.
MARGIN = 0.08

#: Style of the reference: a wide grey band under every run (zorder 1; the
#: runs draw at matplotlib's 2), so that a run on it shows on top of it.
REFERENCE_STYLE = {
    "color": "0.55",
    "linewidth": 5.0,
    "alpha": 0.45,
    "solid_capstyle": "butt",
    "zorder": 1,
}

#: What ``robot=`` accepts.
Robot: TypeAlias = "RobotModel | pin.Model"


@dataclass(frozen=True)
class _Dofs:
    """Names, units (None when unknown) and model of the plotted dofs."""

    names: list[str]
    units: list[DofUnits] | None
    model: pin.Model | None

    def title(self, j: int) -> str:
        kind = f" ({self.units[j].kind})" if self.units is not None else ""
        return f"{self.names[j]}{kind}"

    def unit(self, j: int, field: str) -> str:
        """``" (unit)"`` of a field of DofUnits, or "" when unknown."""
        if self.units is None:
            return ""
        return f" ({getattr(self.units[j], field)})"


def _dofs(
    nv: int,
    robot: Robot | None,
    dof_names: Sequence[str] | None,
    units: Sequence[DofUnits] | None,
    logged: Sequence[str] | None = None,
) -> _Dofs:
    """The dofs' names (given, the robot's, the log's, or numbers) and units."""
    model = robot.model if isinstance(robot, RobotModel) else robot
    if model is not None and model.nv != nv:
        raise ConfigurationError(
            f"robot has nv = {model.nv}, the data has {nv} degrees of freedom"
        )
    if dof_names is None:
        if model is not None:
            names = [
                str(model.names[j])
                if model.joints[j].nv == 1
                else f"{model.names[j]}:{k}"
                for j in range(1, model.njoints)
                for k in range(model.joints[j].nv)
            ]
        elif logged is not None:
            names = list(logged)
        else:
            names = [f"joint {j + 1}" for j in range(nv)]
    else:
        names = [str(n) for n in dof_names]
    if len(names) != nv:
        raise ConfigurationError(f"dof_names must have {nv} names, got {len(names)}")
    if units is None and model is not None:
        units = dof_units(model)
    if units is not None and len(units) != nv:
        raise ConfigurationError(f"units must have {nv} entries, got {len(units)}")
    return _Dofs(names, None if units is None else list(units), model)


def _run_label(key: str) -> str:
    """Registry name of a controller key, the key itself otherwise."""
    return label(key) if key in controller_names() else key


def _title(what: str, conditions: str) -> str:
    return f"{what}\n{conditions}" if conditions else what


def _spans_decades(values: FloatArray) -> bool:
    values = np.asarray(values, dtype=float).ravel()
    values = values[np.isfinite(values)]
    if values.size == 0 or np.any(values <= 0.0):
        return False
    return bool(values.max() > DECADE_SPAN * values.min())


def _window(samples: int) -> int:
    return max(1, samples // WINDOWS)


def _moving_average(
    t: FloatArray, y: FloatArray, n: int
) -> tuple[FloatArray, FloatArray]:
    """Centred mean over ``n`` samples, on the times of the window centres."""
    sums = np.cumsum(np.concatenate([[0.0], y]))
    mean = (sums[n:] - sums[:-n]) / n
    return t[n // 2 : n // 2 + mean.size], mean


def _chatters(y: FloatArray, n: int, panel_range: float) -> bool:
    """Whether enough windows of ``y`` show a band no slope explains."""
    windows = y.size // n
    if n < 2 or windows < 2 or panel_range <= 0.0:
        return False
    blocks = y[: windows * n].reshape(windows, n)
    band = blocks.max(axis=1) - blocks.min(axis=1)
    slope = np.abs(np.diff(blocks.mean(axis=1), append=blocks[-1].mean()))
    chattering = (band > BAND_VISIBLE * panel_range) & (band > BAND_OVER_SLOPE * slope)
    return bool(chattering.mean() > CHATTER_FRACTION)


def _traces(
    axis: Axes, traces: Mapping[str, tuple[FloatArray, FloatArray]], unit: str = ""
) -> None:
    """Plot each (t, y); chattering ones faint, with their moving average.

    When a trace chatters, the axis is scaled to the averages and the other
    traces (the raw band would flatten them) and the legend gives the band,
    in ``unit`` (e.g. " N m").
    """
    finite = [y[np.isfinite(y)] for _, y in traces.values()]
    panel_range = max((float(np.ptp(y)) for y in finite if y.size), default=0.0)
    shown: list[FloatArray] = []
    clipped = False
    for index, (name, (t, y)) in enumerate(traces.items()):
        color = f"C{index}"
        n = _window(t.size)
        if _chatters(y, n, panel_range):
            axis.plot(t, y, color=color, linewidth=0.5, alpha=0.15, rasterized=True)
            tm, mean = _moving_average(t, y, n)
            window = 1e3 * (t[-1] - t[0]) * n / max(t.size - 1, 1)
            band = y[np.isfinite(y)]
            axis.plot(
                tm,
                mean,
                color=color,
                linewidth=1.5,
                label=f"{name}: {window:.3g} ms moving average (raw, faint, "
                f"chatters within [{band.min():.3g}, {band.max():.3g}]{unit})",
            )
            shown.append(mean)
            clipped = True
        else:
            axis.plot(t, y, color=color, linewidth=1.5, label=name)
            shown.append(y)
    values = np.concatenate(shown) if shown else np.zeros(0)
    values = values[np.isfinite(values)]
    if clipped and values.size:
        low, high = float(values.min()), float(values.max())
        pad = MARGIN * max(high - low, 1e-12 * max(abs(low), abs(high), 1.0))
        axis.set_ylim(low - pad, high + pad)


def _positions(
    q: FloatArray, nv: int, joint: int, model: pin.Model | None
) -> FloatArray:
    """Position of dof ``joint`` along a run, shape (T,), tangent coordinates."""
    if model is None:
        if q.shape[1] != nv:
            raise ConfigurationError(
                f"the logs have nq = {q.shape[1]} != nv = {nv}: pass robot= so "
                f"that the position of dof {joint} can be read from q"
            )
        return q[:, joint]
    for j in range(1, model.njoints):
        spec = model.joints[j]
        if spec.idx_v <= joint < spec.idx_v + spec.nv:
            break
    if spec.nq == spec.nv == 1:
        return q[:, spec.idx_q]
    if spec.nq == 2 and spec.nv == 1:  # continuous: (cos, sin) -> unwrapped angle
        return np.unwrap(np.arctan2(q[:, spec.idx_q + 1], q[:, spec.idx_q]))
    neutral = pin.neutral(model)
    return np.array([pin.difference(model, neutral, row)[joint] for row in q])


def _check_logs(logs: Mapping[str, SimulationLog], joint: int) -> int:
    if not logs:
        raise ValueError("logs must hold at least one run")
    nv = next(iter(logs.values())).e.shape[1]
    if not 0 <= joint < nv:
        raise ValueError(f"joint must be in [0, {nv}), got {joint}")
    for name, log in logs.items():
        if log.t.shape[0] == 0:
            raise ValueError(f"log {name!r} is empty")
        if log.e.shape[1] != nv:
            raise ValueError(f"log {name!r} has nv = {log.e.shape[1]}, expected {nv}")
    return nv


def link_figure(
    logs: Mapping[str, SimulationLog],
    joint: int,
    unit: str | None = None,
    *,
    robot: Robot | None = None,
    dof_names: Sequence[str] | None = None,
    units: Sequence[DofUnits] | None = None,
    conditions: str = "",
    zoom: bool | None = None,
) -> Figure:
    """Figures 3-6: (a) position vs reference, (b) signed error, (c) torque.

    Args:
        logs: Run label or controller key -> run, e.g.
            ``{"smc_sgn": ..., "adaptive_additive": ...}``.
        joint: 0-based degree of freedom (the paper's link ``joint + 1``).
        unit: Position unit, "rad" or "m", when neither ``robot`` nor
            ``units`` tells it; must agree with them otherwise.
        robot: The model, for the joint's name, units and (continuous or
            multi-dof joints) its position from q.
        dof_names: Names of the dofs, length nv (the robot's by default).
        units: Units of the dofs, length nv (the robot's by default).
        conditions: What the runs are, for the title (e.g. the scenario).
        zoom: Add panel (b, zoomed): the same signed errors scaled to the
            run of smallest peak error; by default when the runs' peak
            errors differ by more than ``ZOOM_RATIO``.

    Returns:
        A figure with three stacked axes (four with the zoomed error)
        sharing time and one legend below.

    Raises:
        ValueError: If ``logs`` is empty, a log is empty, or ``joint`` is out
            of range.
        ConfigurationError: If ``unit`` is not "rad" or "m" or disagrees with
            the robot's, ``zoom`` is not a bool or None, a length does not
            match nv, or the logs have nq != nv and no robot is given.
    """
    nv = _check_logs(logs, joint)
    if unit not in (None, "rad", "m"):
        raise ConfigurationError(f"unit must be 'rad' or 'm', got {unit!r}")
    if zoom is not None and not isinstance(zoom, bool):
        raise ConfigurationError(
            f"zoom must be True, False or None (when the peaks differ by more "
            f"than {ZOOM_RATIO:g} times), got {zoom!r}"
        )
    first = next(iter(logs.values()))
    dofs = _dofs(nv, robot, dof_names, units, getattr(first, "dof_names", None))
    if dofs.units is None:
        chosen = PRISMATIC if unit == "m" else REVOLUTE
        dofs = _Dofs(dofs.names, [chosen] * nv, dofs.model)
    elif unit is not None and dofs.units[joint].position != unit:
        raise ConfigurationError(
            f"unit {unit!r} disagrees with dof {dofs.names[joint]!r}, which "
            f"moves in {dofs.units[joint].position}"
        )
    dof = dofs.units[joint] if dofs.units is not None else REVOLUTE
    runs = {_run_label(k): log for k, log in logs.items()}

    peaks = np.array([np.abs(log.e[:, joint]).max() for log in runs.values()])
    if zoom is None:
        zoom = bool(peaks.min() > 0.0 and peaks.max() > ZOOM_RATIO * peaks.min())
    figure = Figure(figsize=(8.0, 11.0 if zoom else 9.0), layout="constrained")
    axes = list(figure.subplots(4 if zoom else 3, 1, sharex=True))
    position, error, torque = axes[0], axes[1], axes[-1]
    _traces(
        position,
        {
            k: (log.t, _positions(log.q, nv, joint, dofs.model))
            for k, log in runs.items()
        },
    )
    position.plot(
        first.t,
        _positions(first.q_ref, nv, joint, dofs.model),
        label="reference q_d",
        **REFERENCE_STYLE,
    )
    errors = {k: (log.t, log.e[:, joint]) for k, log in runs.items()}
    _traces(error, errors, f" {dof.position}")
    panels = [
        (position, f"position ({dof.position})", "a"),
        (error, f"error ({dof.position})", "b"),
    ]
    if zoom:
        zoomed = axes[2]
        _traces(zoomed, errors, f" {dof.position}")
        smallest = int(np.argmin(peaks))
        reach = 1.3 * peaks[smallest] if peaks[smallest] > 0.0 else 1.0
        zoomed.set_ylim(-reach, reach)
        zoomed.axhline(0.0, color="grey", linewidth=0.6)
        panels.append((zoomed, f"error ({dof.position}), zoomed", "b'"))
    _traces(
        torque,
        {k: (log.t, log.tau[:, joint]) for k, log in runs.items()},
        f" {dof.effort}",
    )
    effort = "force" if dof.linear else "torque"
    panels.append((torque, f"{effort} ({dof.effort})", "c"))
    for axis, name, letter in panels:
        axis.set_ylabel(name)
        axis.set_title(f"{letter}) {dofs.title(joint)}", loc="left")
        axis.grid(True, alpha=0.3)
    if zoom:
        axes[2].set_title(
            f"b') {dofs.title(joint)}: the same errors ×{peaks.max() / reach:,.0f}, "
            f"to show {list(runs)[smallest]}'s (others clipped)",
            loc="left",
        )
    torque.set_xlabel("time (s)")
    figure.suptitle(
        _title(
            f"Tracking of {dofs.title(joint)}: position, error, {effort}", conditions
        )
    )
    handles, labels = torque.get_legend_handles_labels()
    handles += position.lines[-1:]
    labels += ["reference q_d"]
    figure.legend(handles, labels, loc="outside lower center", ncols=1)
    return figure


def _iae_legend(dofs: _Dofs, j: int) -> str:
    if dofs.units is None:
        return dofs.names[j]
    unit = dofs.units[j]
    return f"{dofs.names[j]} ({unit.kind}, {unit.metric('iae')})"


def iae_bars(
    iae: Mapping[str, FloatArray],
    *,
    paper: Mapping[str, FloatArray] | None = None,
    robot: Robot | None = None,
    dof_names: Sequence[str] | None = None,
    units: Sequence[DofUnits] | None = None,
    conditions: str = "",
    log: bool | None = None,
) -> Figure:
    """Figure 7: IAE per joint, grouped by method.

    Args:
        iae: Method label or controller key -> IAE per joint, shape (nv,).
        paper: Label -> the paper's IAE per joint, shape (nv,), drawn after
            ours, hatched.
        robot: The model, for the joints' names and units.
        dof_names: Names of the dofs, length nv (the robot's by default).
        units: Units of the dofs, length nv (the robot's by default).
        conditions: What the runs are, for the title.
        log: Log y-axis; by default when the positive values span more than
            a decade.

    Returns:
        The bar chart (one bar container per joint).

    Raises:
        ValueError: If there is no method or the entries differ in shape.
        ConfigurationError: If a length does not match nv.
    """
    if not iae:
        raise ValueError("iae must hold at least one method")
    methods = {_run_label(k): np.asarray(v, dtype=float) for k, v in iae.items()}
    references = {k: np.asarray(v, dtype=float) for k, v in (paper or {}).items()}
    rows = list(methods.values()) + list(references.values())
    if any(row.ndim != 1 or row.shape != rows[0].shape for row in rows):
        raise ValueError("every IAE entry must have the same shape (nv,)")
    values = np.array(rows)
    count, nv = values.shape
    dofs = _dofs(nv, robot, dof_names, units)
    positive = values[values > 0.0]
    use_log = (_spans_decades(positive) if log is None else log) and positive.size > 0
    figure = Figure(figsize=(9.0, 4.5), layout="constrained")
    axis = figure.subplots()
    width = 0.8 / nv
    positions = np.arange(count)
    ours = len(methods)
    for j in range(nv):
        bars = axis.bar(
            positions + (j - (nv - 1) / 2) * width,
            values[:, j],
            width,
            label=_iae_legend(dofs, j),
            color=f"C{j}",
        )
        for bar in bars.patches[ours:]:
            bar.set_hatch("//")
            bar.set_edgecolor("white")
    axis.set_xticks(
        positions, list(methods) + list(references), rotation=30, ha="right"
    )
    if ours < count:
        axis.axvline(ours - 0.5, color="grey", linewidth=0.8)
    if use_log:
        axis.set_yscale("log")
        axis.set_ylim(10.0 ** np.floor(np.log10(positive.min())), 2.0 * positive.max())
    if dofs.units is None:
        unit = ""
    else:
        found = list(dict.fromkeys(u.metric("iae") for u in dofs.units))
        unit = (
            f" ({' or '.join(found)}, per joint)"
            if len(found) > 1
            else f" ({found[0]})"
        )
    axis.set_ylabel(f"IAE{unit}" + (", log scale" if use_log else ""))
    axis.grid(True, axis="y", alpha=0.3)
    axis.set_axisbelow(True)
    hatched = ", hatched: the paper's" if references else ""
    figure.suptitle(_title(f"IAE per joint (eq. 71){hatched}", conditions))
    figure.legend(loc="outside lower center", ncols=min(nv, 4))
    return figure


def _per_dof(
    t: FloatArray,
    series: FloatArray,
    dofs: _Dofs,
    symbol: str,
    field: str,
    title: str,
) -> Figure:
    """One panel per dof (the units differ), chattering traces smoothed."""
    nv = series.shape[1]
    figure = Figure(figsize=(8.0, 1.7 * nv + 1.2), layout="constrained")
    axes = figure.subplots(nv, 1, sharex=True, squeeze=False)[:, 0]
    for j, axis in enumerate(axes):
        unit = "" if dofs.units is None else f" {getattr(dofs.units[j], field)}"
        _traces(axis, {dofs.title(j): (t, series[:, j])}, unit)
        axis.set_ylabel(f"{symbol}{dofs.unit(j, field)}")
        smoothed = [
            str(line.get_label()).removeprefix(f"{dofs.title(j)}: ")
            for line in axis.lines
            if "moving average" in str(line.get_label())
        ]
        note = f": {smoothed[0]}" if smoothed else ""
        axis.set_title(dofs.title(j) + note, loc="left", fontsize="medium")
        axis.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    figure.suptitle(title)
    return figure


def _check_series(t: FloatArray, series: FloatArray, name: str) -> None:
    if series.ndim != 2 or series.shape[0] != t.shape[0] or series.shape[0] == 0:
        raise ValueError(
            f"{name} must have shape ({t.shape[0]}, n) with T > 0, got {series.shape}"
        )


def sliding_variable_figure(
    log: SimulationLog,
    *,
    robot: Robot | None = None,
    dof_names: Sequence[str] | None = None,
    units: Sequence[DofUnits] | None = None,
    controller: str = "",
    conditions: str = "",
) -> Figure:
    """S(t) = gamma e + de per dof (eq. 13), one panel each, in velocity units.

    Args:
        log: The run.
        robot: The model, for the dofs' names and units.
        dof_names: Names of the dofs, length nv (the robot's by default).
        units: Units of the dofs, length nv (the robot's by default).
        controller: Controller key or label of the run, for the title.
        conditions: What the run is, for the title.

    Returns:
        A figure with nv stacked axes sharing time.

    Raises:
        ValueError: If the log is empty.
        ConfigurationError: If a length does not match nv.
    """
    _check_series(log.t, log.S, "sliding variable")
    dofs = _dofs(
        log.S.shape[1], robot, dof_names, units, getattr(log, "dof_names", None)
    )
    what = "Sliding variable S = γ e + ė (eq. 13)"
    if controller:
        what += f", {_run_label(controller)}"
    return _per_dof(log.t, log.S, dofs, "S", "velocity", _title(what, conditions))


def adaptive_state_figure(
    log: SimulationLog,
    *,
    robot: Robot | None = None,
    dof_names: Sequence[str] | None = None,
    units: Sequence[DofUnits] | None = None,
    controller: str = "",
    conditions: str = "",
) -> Figure:
    """rho_hat(t) per dof (eq. 44-45), one panel each, in effort units.

    Args:
        log: A run of an adaptive controller (``controller_state`` is
            rho_hat, shape (T, nv)).
        robot: The model, for the dofs' names and units.
        dof_names: Names of the dofs, length nv (the robot's by default).
        units: Units of the dofs, length nv (the robot's by default).
        controller: Controller key or label of the run, for the title.
        conditions: What the run is, for the title.

    Returns:
        A figure with nv stacked axes sharing time.

    Raises:
        ValueError: If the log is empty or its controller state is not
            shape (T, nv).
        ConfigurationError: If a length does not match nv.
    """
    _check_series(log.t, log.controller_state, "adaptive estimate")
    nv = log.e.shape[1]
    if log.controller_state.shape[1] != nv:
        raise ValueError(
            f"adaptive estimate must have shape ({log.t.shape[0]}, {nv}), got "
            f"{log.controller_state.shape}: is this a run of an adaptive law?"
        )
    dofs = _dofs(nv, robot, dof_names, units, getattr(log, "dof_names", None))
    what = "Adaptive estimate ρ̂ (eq. 44-45)"
    if controller:
        what += f", {_run_label(controller)}"
    return _per_dof(
        log.t, log.controller_state, dofs, "ρ̂", "effort", _title(what, conditions)
    )


def lyapunov_figure(
    t: FloatArray, V: Mapping[str, FloatArray], *, conditions: str = ""
) -> Figure:
    """V(t) of eq. (28) / (46) for one or more runs, log scale.

    Each curve starts at its first positive value (V_SMC(0) = 0 on the
    reference) and the axis starts just below the smallest positive value
    drawn. A curve that is never positive is listed in the legend, not drawn.

    Args:
        t: Times, shape (T,), in s.
        V: Label or controller key -> V, shape (T,), in J.
        conditions: What the runs are, for the title.

    Returns:
        The figure.

    Raises:
        ValueError: If ``V`` is empty or a curve is not shape (T,).
    """
    if not V:
        raise ValueError("V must hold at least one curve")
    figure = Figure(figsize=(8.0, 4.0), layout="constrained")
    axis = figure.subplots()
    drawn: list[FloatArray] = []
    for index, (name, values) in enumerate(V.items()):
        values = np.asarray(values, dtype=float)
        if values.shape != t.shape:
            raise ValueError(
                f"V[{name!r}] must have shape {t.shape}, got {values.shape}"
            )
        positive = np.flatnonzero(values > 0.0)
        if positive.size == 0:
            axis.plot(
                [],
                [],
                color=f"C{index}",
                label=f"{_run_label(name)}: V ≤ 0 throughout, not drawn",
            )
            continue
        tail = values[positive[0] :]
        shown = np.where(tail > 0.0, tail, np.nan)
        note = (
            ""
            if positive[0] == 0
            else f" (from t = {t[positive[0]]:.3g} s, V = 0 before)"
        )
        axis.plot(
            t[positive[0] :],
            shown,
            color=f"C{index}",
            label=f"{_run_label(name)}{note}",
        )
        drawn.append(shown[np.isfinite(shown)])
    axis.set_yscale("log")
    if drawn:
        every = np.concatenate(drawn)
        axis.set_ylim(0.5 * every.min(), 2.0 * every.max())
    axis.set_xlabel("time (s)")
    axis.set_ylabel("V (J), log scale")
    axis.grid(True, which="both", alpha=0.3)
    figure.suptitle(_title("Lyapunov function V(t), eq. (28) / (46)", conditions))
    figure.legend(loc="outside lower center", ncols=2)
    return figure


def campaign_figure(
    values: Mapping[str, FloatArray],
    metric: str = "IAE",
    *,
    robot: Robot | None = None,
    dof_names: Sequence[str] | None = None,
    units: Sequence[DofUnits] | None = None,
    conditions: str = "",
) -> Figure:
    """Distribution of a metric per controller (box plots), one panel per joint.

    Args:
        values: Controller key or label -> metric over finished runs, shape
            (runs, nv) (``CampaignResult.values``).
        metric: The metric, a field of ``TrackingMetrics`` (any case) for
            its unit, or any other label (then no unit is claimed).
        robot: The model, for the joints' names and units.
        dof_names: Names of the dofs, length nv (the robot's by default).
        units: Units of the dofs, length nv (the robot's by default).
        conditions: What the campaign is, for the title.

    Returns:
        A figure with nv axes, one box per controller in each; a panel whose
        positive values span more than a decade has a log y-axis.

    Raises:
        ValueError: If ``values`` is empty or the arrays are not (runs, nv).
        ConfigurationError: If a length does not match nv.
    """
    if not values:
        raise ValueError("values must hold at least one controller")
    arrays = {_run_label(k): np.asarray(v, dtype=float) for k, v in values.items()}
    shapes = {a.shape[1:] for a in arrays.values()}
    if any(a.ndim != 2 for a in arrays.values()) or len(shapes) != 1:
        raise ValueError(
            f"every entry of values must have shape (runs, nv), got "
            f"{[a.shape for a in arrays.values()]}"
        )
    nv = next(iter(arrays.values())).shape[1]
    dofs = _dofs(nv, robot, dof_names, units)
    figure = Figure(figsize=(2.2 + 2.6 * nv, 4.5), layout="constrained")
    axes = figure.subplots(1, nv, squeeze=False)[0]
    ticks = [
        f"{k}\n(no finished run)" if a.shape[0] == 0 else k for k, a in arrays.items()
    ]
    for joint, axis in enumerate(axes):
        column = [a[:, joint] for a in arrays.values()]
        axis.boxplot(column, tick_labels=ticks)
        for position, runs in enumerate(column, start=1):  # each run, as a dot
            axis.plot(
                np.full(runs.size, position), runs, "o", color="C0", ms=3, alpha=0.5
            )
        axis.set_title(dofs.title(joint), fontsize="medium")
        scale = _spans_decades(np.concatenate(column))
        if scale:
            axis.set_yscale("log")
        unit = ""
        if dofs.units is not None:
            try:
                unit = f" ({dofs.units[joint].metric(metric)})"
            except ConfigurationError:
                unit = ""
        axis.set_ylabel(f"{metric}{unit}" + (", log scale" if scale else ""))
        for tick in axis.get_xticklabels():
            tick.set(rotation=35, ha="right", rotation_mode="anchor")
        axis.grid(True, axis="y", alpha=0.3)
    counts = sorted({a.shape[0] for a in arrays.values()})
    count = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
    figure.suptitle(
        _title(
            f"{metric} per joint over {count} finished runs per controller", conditions
        )
    )
    return figure
