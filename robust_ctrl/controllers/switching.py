"""Switching functions of sliding-mode control: sgn, sat (eq. 27), tanh."""

from __future__ import annotations

from typing import Literal

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.sign import sgn

Switching = Literal["sign", "sat", "tanh"]
SWITCHINGS = ("sign", "sat", "tanh")

#: Boundary-layer width of Section 6, phi = 0.02 (rad / s, units of S).
PAPER_BOUNDARY_LAYER = 0.02


def check_switching(switching: str) -> None:
    """Raise ValueError unless ``switching`` is one of :data:`SWITCHINGS`."""
    if switching not in SWITCHINGS:
        raise ConfigurationError(
            f"switching must be one of {SWITCHINGS}, got {switching!r}"
        )


def saturation(S: FloatArray, phi: FloatArray) -> FloatArray:
    """sat(S, phi): sgn(S) if |S| > phi else S / phi, elementwise (eq. 27)."""
    # np.clip's Python wrapper costs more than these two ufuncs, same values
    return np.minimum(np.maximum(S / phi, -1.0), 1.0)


def switch(switching: Switching, S: FloatArray, phi: FloatArray) -> FloatArray:
    """Evaluate the chosen switching function on S, shape (nv,), unitless.

    Args:
        switching: ``"sign"`` (eq. 25), ``"sat"`` (eq. 27) or ``"tanh"``
            (``tanh(S / phi)``, a smooth boundary layer).
        S: Sliding variable, shape (nv,).
        phi: Boundary-layer width, shape (nv,); unused by ``"sign"``.
    """
    if switching == "sign":
        return sgn(S)
    if switching == "sat":
        return saturation(S, phi)
    return np.tanh(S / phi)


def layer_slope(switching: Switching, k: FloatArray, phi: FloatArray) -> FloatArray:
    """Gain of ``k switch(S)`` near S = 0 in S: k / phi for sat and tanh, 0 for sgn.

    sgn has no layer (its slope is unbounded at 0 and zero elsewhere): it is
    a relay, whose chattering at the control period is bounded by k.
    """
    if switching == "sign":
        return np.zeros_like(k)
    return k / phi
