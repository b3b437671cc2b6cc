"""Argument checks shared by every public entry point.

Each check raises one exception that names the argument and what was expected;
nothing is clipped or broadcast behind the caller's back.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.floating]


def as_vector(name: str, value: Any, size: int) -> FloatArray:
    """Return ``value`` as a finite float vector of shape ``(size,)``.

    Args:
        name: Argument name used in the error message.
        value: Array-like to check.
        size: Required length.

    Returns:
        A float64 array of shape ``(size,)``.

    Raises:
        ValueError: If the shape differs or an entry is NaN or infinite.
    """
    array = np.asarray(value, dtype=float)
    if array.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {array.shape}")
    if not np.all(np.isfinite(array)):
        bad = int(np.flatnonzero(~np.isfinite(array))[0])
        raise ValueError(f"{name} must be finite, got {array[bad]} at index {bad}")
    return array


def as_gain(
    name: str, value: Any, size: int, *, allow_zero: bool = False
) -> FloatArray:
    """Return a diagonal gain as a vector of shape ``(size,)``.

    A scalar stands for ``value * I`` (the paper writes gains as ``300 I4``);
    any other shape than ``()`` or ``(size,)`` is an error.

    Args:
        name: Argument name used in the error message.
        value: Scalar or array-like of shape ``(size,)``.
        size: Number of joints.
        allow_zero: Accept zero entries (e.g. an integral gain that is off).

    Returns:
        A float64 array of shape ``(size,)``.

    Raises:
        ValueError: On a wrong shape, a non-finite entry, or an entry that is
            negative (or zero, unless ``allow_zero``).
    """
    array = np.asarray(value, dtype=float)
    if array.shape == ():
        array = np.full(size, float(array))
    array = as_vector(name, array, size)
    bad = array < 0.0 if allow_zero else array <= 0.0
    if np.any(bad):
        index = int(np.flatnonzero(bad)[0])
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(
            f"{name} must be {bound} in every entry, "
            f"got {array[index]} at index {index}"
        )
    return array


def as_positive(name: str, value: float) -> float:
    """Return ``value`` as a finite float that is strictly positive.

    Raises:
        ValueError: If ``value`` is not finite or not > 0.
    """
    number = float(value)
    if not np.isfinite(number) or number <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return number
