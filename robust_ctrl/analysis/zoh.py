"""Zero-order-hold stability of a sampled loop: the fastest mode a held torque meets.

A law's torque is held over each control period T. Its velocity feedback
K (:meth:`Controller.velocity_gain`), its switching term's gain inside the
boundary layer (:meth:`Controller.layer_gain`) and the plant's viscous
friction make the velocity mode ``dv/dt = -lambda v``, ``lambda`` the largest
eigenvalue of ``M^-1 (K + L + V)``; holding it is stable only when
``T lambda < 2``. :func:`zoh_limit` finds that period along a reference, the
design report (:mod:`robust_ctrl.analysis.report`) sizes gains against it,
and the simulator warns through :func:`check_control_period` before a run.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.controllers.base import Controller, TrackingState
from robust_ctrl.errors import ConfigurationError, ControlPeriodWarning

if TYPE_CHECKING:
    from robust_ctrl.model.plant import Plant
    from robust_ctrl.reference.base import Reference


def held_mode(
    inverse_mass: FloatArray,
    linear: FloatArray,
    layer: FloatArray,
    law: str = "the law",
) -> tuple[float, int, str]:
    """Fastest velocity mode of a held-torque loop, and where it lives.

    Args:
        inverse_mass: M^-1, shape (nv, nv).
        linear: The laws's linear velocity gain K (viscous friction included),
            shape (nv, nv), in N m s / rad.
        layer: The switching term's gain inside its layer, shape (nv,).
        law: How an error names the law.

    Returns:
        The largest eigenvalue lambda of M^-1 (K + diag(layer)) in 1 / s, the
        joint with the largest velocity in its mode, and ``"layer"`` or
        ``"linear"``: the term that stores more of the mode's power.

    Raises:
        ConfigurationError: If M^-1 (K + diag(layer)) is not finite (a gain,
            or a layer gain k / phi, beyond float64) or has no eigenvalues.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        matrix = inverse_mass @ (linear + np.diag(layer))
    if not np.all(np.isfinite(matrix)):
        raise ConfigurationError(
            f"{law}'s velocity gain (layer gain included) is too large: "
            "M^-1 (K + L) is not finite; lower its gains (kd, k / phi, "
            "rho / phi)"
        )
    try:
        modes, vectors = np.linalg.eig(matrix)
    except np.linalg.LinAlgError as error:
        raise ConfigurationError(
            f"{law}'s held loop has no eigenvalues ({error}): check its gains"
        ) from None
    k = int(np.argmax(np.abs(modes)))
    u = np.real(vectors[:, k])
    joint = int(np.argmax(np.abs(u)))
    term = "layer" if u @ (layer * u) > u @ linear @ u else "linear"
    return float(np.abs(modes[k])), joint, term


def zoh_limit(
    plant: Plant, controller: Controller, reference: Reference, times: FloatArray
) -> tuple[float, int, str]:
    """The largest stable zero-order-hold period, and what sets it.

    The fastest closed-loop velocity mode at a state is the largest eigenvalue
    ``lambda`` of ``M^-1 (K + L + V)``: K the controller's velocity gain, L
    its switching term's gain inside the boundary layer
    (:meth:`Controller.layer_gain`: k / phi for sat and tanh, rho_hat / phi
    for the adaptive switching-gain reading), V the viscous friction; holding
    the torque over a period T is stable only when ``T lambda < 2``
    (forward-Euler limit of ``dv/dt = -lambda v``).

    Args:
        plant: The plant.
        controller: The controller.
        reference: The trajectory; the states checked lie on it (e = de = 0).
        times: Where to check, shape (k,), in s.

    Returns:
        ``2 / max lambda`` in s, and the joint and term of that fastest mode
        (:func:`held_mode`).
    """
    fastest, joint, term = 0.0, 0, "linear"
    zero = np.zeros(plant.nv)
    for t in times:
        r = reference.sample(float(t))
        x = TrackingState(float(t), r.q, r.dq, r, zero, zero)
        linear = controller.velocity_gain(x) + np.diag(plant.friction.viscous)
        mode = held_mode(
            plant.inverse_mass_matrix(x.q),
            linear,
            controller.layer_gain(x),
            type(controller).__name__,
        )
        if mode[0] > fastest:
            fastest, joint, term = mode
    return (np.inf if fastest == 0.0 else 2.0 / fastest), joint, term


#: Instants along a run at which the zero-order-hold limit is checked.
PERIOD_CHECKS = 20


def check_times(instants: int, period: float) -> FloatArray:
    """The instants a run of ``instants`` periods checks its ZOH limit at.

    About :data:`PERIOD_CHECKS` of them, from t = 0 on, in s, shape (k,).
    """
    return np.arange(0, instants + 1, max(1, instants // PERIOD_CHECKS)) * period


def largest_stable_period(
    plant: Plant, controller: Controller, reference: Reference, times: FloatArray
) -> float:
    """The largest stable zero-order-hold period, in s (see :func:`zoh_limit`)."""
    return zoh_limit(plant, controller, reference, times)[0]


def check_control_period(
    plants: Sequence[Plant],
    controllers: Sequence[Controller],
    reference: Reference,
    instants: int,
    period: float,
) -> None:
    """Warn for each run whose held loop is likely unstable (see :func:`zoh_limit`).

    Checked at :func:`check_times` along the reference, each law on its run's
    plant; the laws are reset (read, not advanced).

    Args:
        plants: Each run's plant, shape (B,).
        controllers: Each run's law, shape (B,).
        reference: The trajectory.
        instants: Control periods in the run.
        period: The control period, in s.

    Warns:
        ControlPeriodWarning: Naming the law, the term and the joint that
            set the limit, or a layer gain that nothing bounds.
    """
    checks = check_times(instants, period)
    for plant, controller in zip(plants, controllers, strict=True):
        controller.reset()
        limit, joint, term = zoh_limit(plant, controller, reference, checks)
        name = type(controller).__name__
        if period > limit:
            consequence = (
                "its boundary layer chatters (the held layer gain k / phi "
                "overshoots every period)"
                if term == "layer"
                else "the run will likely diverge"
            )
            warnings.warn(
                f"control_period = {period} s exceeds the estimated "
                f"zero-order-hold stability limit {limit:.3g} s for {name}, set "
                f"by its {term} term on {plant.dynamics.dof_names[joint]!r}: "
                f"{consequence}",
                ControlPeriodWarning,
                stacklevel=4,
            )
        elif not controller.layer_bounded:
            warnings.warn(
                f"{name}'s layer gain grows with its estimate, which nothing "
                f"bounds: control_period = {period} s is within the limit at "
                f"its initial state ({limit:.3g} s), but a grown estimate can "
                "exceed it and chatter or diverge; rho_max bounds it",
                ControlPeriodWarning,
                stacklevel=4,
            )
