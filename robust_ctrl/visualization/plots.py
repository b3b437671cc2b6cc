"""Matplotlib figures that mirror the paper's (Figures 3-7), plus S, rho_hat, V.

Every function returns the ``matplotlib.figure.Figure`` it drew, so a caller
(or a test) can inspect the lines, labels and data, or save it.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure

from robust_ctrl._validation import FloatArray
from robust_ctrl.simulation import SimulationLog


def _check_logs(logs: Mapping[str, SimulationLog], joint: int) -> int:
    if not logs:
        raise ValueError("logs must hold at least one run")
    nv = next(iter(logs.values())).e.shape[1]
    if not 0 <= joint < nv:
        raise ValueError(f"joint must be in [0, {nv}), got {joint}")
    for label, log in logs.items():
        if log.t.shape[0] == 0:
            raise ValueError(f"log {label!r} is empty")
        if log.e.shape[1] != nv:
            raise ValueError(f"log {label!r} has nv = {log.e.shape[1]}, expected {nv}")
    return nv


def link_figure(
    logs: Mapping[str, SimulationLog], joint: int, unit: str = "rad"
) -> Figure:
    """Figures 3-6: (a) position vs reference, (b) tracking error, (c) torque.

    Args:
        logs: Label -> run, e.g. ``{"SMC": ..., "Proposed": ...}``.
        joint: 0-based joint index (the paper's link ``joint + 1``).
        unit: Position unit for the labels ("rad" or "m").

    Returns:
        A figure with three stacked axes sharing time.

    Raises:
        ValueError: If ``logs`` is empty, a log is empty, or ``joint`` is out
            of range.
    """
    _check_logs(logs, joint)
    figure = Figure(figsize=(7.0, 8.0), layout="constrained")
    position, error, torque = figure.subplots(3, 1, sharex=True)
    first = next(iter(logs.values()))
    position.plot(first.t, first.q_ref[:, joint], "k--", label="ideal position")
    for label, log in logs.items():
        position.plot(log.t, log.q[:, joint], label=label)
        error.plot(log.t, log.e[:, joint], label=label)
        torque.plot(log.t, log.tau[:, joint], label=label)
    torque_unit = "N" if unit == "m" else "N m"
    for axis, name, letter in (
        (position, f"position ({unit})", "a"),
        (error, f"error ({unit})", "b"),
        (torque, f"torque ({torque_unit})", "c"),
    ):
        axis.set_ylabel(name)
        axis.set_title(f"{letter}) link {joint + 1}", loc="left")
        axis.legend(loc="best")
        axis.grid(True, alpha=0.3)
    torque.set_xlabel("time (s)")
    return figure


def iae_bars(iae: Mapping[str, FloatArray]) -> Figure:
    """Figure 7: IAE per link, grouped by method.

    Args:
        iae: Method label -> IAE per link, shape (nv,).

    Returns:
        The bar chart (one bar container per link).
    """
    if not iae:
        raise ValueError("iae must hold at least one method")
    rows = [np.asarray(v, dtype=float) for v in iae.values()]
    if any(row.ndim != 1 or row.shape != rows[0].shape for row in rows):
        raise ValueError("every IAE entry must have the same shape (nv,)")
    values = np.array(rows)
    figure = Figure(figsize=(7.0, 4.0), layout="constrained")
    axis = figure.subplots()
    methods, links = values.shape
    width = 0.8 / links
    positions = np.arange(methods)
    for link in range(links):
        axis.bar(
            positions + (link - (links - 1) / 2) * width,
            values[:, link],
            width,
            label=f"Link{link + 1}",
        )
    axis.set_xticks(positions, list(iae), rotation=30, ha="right")
    axis.set_ylabel("IAE")
    axis.legend()
    return figure


def _per_joint(t: FloatArray, series: FloatArray, ylabel: str, title: str) -> Figure:
    if series.ndim != 2 or series.shape[0] != t.shape[0] or series.shape[0] == 0:
        raise ValueError(
            f"{title} must have shape ({t.shape[0]}, n), got {series.shape}"
        )
    figure = Figure(figsize=(7.0, 3.5), layout="constrained")
    axis = figure.subplots()
    for j in range(series.shape[1]):
        axis.plot(t, series[:, j], label=f"joint {j + 1}")
    axis.set_xlabel("time (s)")
    axis.set_ylabel(ylabel)
    axis.set_title(title)
    axis.legend()
    return figure


def sliding_variable_figure(log: SimulationLog) -> Figure:
    """S(t) = gamma e + de per joint (eq. 13)."""
    return _per_joint(log.t, log.S, "S (rad/s)", "sliding variable")


def adaptive_state_figure(log: SimulationLog) -> Figure:
    """rho_hat(t) per joint (eq. 44-45)."""
    return _per_joint(log.t, log.controller_state, "rho_hat (N m)", "adaptive estimate")


def lyapunov_figure(t: FloatArray, V: Mapping[str, FloatArray]) -> Figure:
    """V(t) of eq. (28) / (46) for one or more runs, log scale.

    Args:
        t: Times, shape (T,).
        V: Label -> V, shape (T,).
    """
    figure = Figure(figsize=(7.0, 3.5), layout="constrained")
    axis = figure.subplots()
    for label, values in V.items():
        if np.shape(values) != t.shape:
            raise ValueError(f"V[{label!r}] must have shape {t.shape}")
        axis.semilogy(t, np.maximum(values, 1e-300), label=label)
    axis.set_xlabel("time (s)")
    axis.set_ylabel("V (J)")
    axis.legend()
    return figure


def campaign_figure(values: Mapping[str, FloatArray], metric: str = "IAE") -> Figure:
    """Distribution of a metric per controller (box plots), one panel per joint.

    Args:
        values: Controller -> metric over finished runs, shape (runs, nv)
            (``CampaignResult.values``).
        metric: Axis label.

    Returns:
        A figure with nv axes, one box per controller in each.
    """
    if not values:
        raise ValueError("values must hold at least one controller")
    arrays = {name: np.asarray(v, dtype=float) for name, v in values.items()}
    nv = next(iter(arrays.values())).shape[1]
    figure = Figure(figsize=(3.0 * nv, 3.5), layout="constrained")
    axes = figure.subplots(1, nv, squeeze=False)[0]
    for joint, axis in enumerate(axes):
        axis.boxplot([a[:, joint] for a in arrays.values()], tick_labels=list(arrays))
        axis.set_title(f"joint {joint + 1}")
        axis.set_yscale("log")
        axis.tick_params(axis="x", rotation=45)
    axes[0].set_ylabel(metric)
    return figure
