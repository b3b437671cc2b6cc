"""Argument checks shared by every public entry point.

Each check raises one exception that names the argument and what was expected;
nothing is clipped or broadcast behind the caller's back.
"""

from __future__ import annotations

from numbers import Integral
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robust_ctrl.errors import ArgumentTypeError, ConfigurationError

FloatArray = NDArray[np.floating]
IntArray = NDArray[np.integer]

#: Largest gain entry accepted: beyond what any actuator realises in any unit
#: (N m / rad, N m s / rad, N m, 1 / s), and far enough below float64's 1.8e308
#: that products with masses, inverse masses and errors stay finite (a
#: kd = 1e308 overflowed M^-1 K in the control-period check).
GAIN_LIMIT = 1e12


def check_type(
    name: str,
    value: Any,
    kind: type | tuple[type, ...],
    expected: str,
    *,
    optional: bool = False,
    hint: str = "",
) -> None:
    """Refuse ``value`` unless it is a ``kind`` (or None, when ``optional``).

    Args:
        name: Argument name used in the error message.
        value: What was passed.
        kind: The accepted type or types.
        expected: How the message names them (e.g. ``"robust_ctrl.Plant"``).
        optional: Also accept None.
        hint: Appended to the message, e.g. how to build the right object.

    Raises:
        ArgumentTypeError: (a TypeError) Naming ``name``, what it expects and
            what it got.
    """
    if (optional and value is None) or isinstance(value, kind):
        return
    raise ArgumentTypeError(
        f"{name} must be a {expected}, got {type(value).__name__}{hint}"
    )


def floats(name: str, value: Any, expected: str) -> FloatArray:
    """``value`` as a float64 array, or an error naming ``name``."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigurationError(
            f"{name} must be numbers, {expected}, got {value!r}"
        ) from None


def at_most(name: str, value: int, cap: str, most: int) -> int:
    """Return ``value``, refusing one above the cap ``cap`` of robust_ctrl.caps.

    Args:
        name: Argument name used in the error message.
        value: A whole number, already checked as one.
        cap: The cap's name in :mod:`robust_ctrl.caps` (``"MAX_BUDGET"``).
        most: Its value.

    Raises:
        ConfigurationError: If ``value`` > ``most``, naming the cap.
    """
    if value > most:
        raise ConfigurationError(
            f"{name} must be at most {cap} = {most} (robust_ctrl.caps), got {value}"
        )
    return value


def as_count(name: str, value: Any, least: int = 1) -> int:
    """Return ``value`` as a whole number >= ``least`` (e.g. ``nv``).

    Args:
        name: Argument name used in the error message.
        value: An integer (Python or numpy); ``bool`` is refused.
        least: Smallest value allowed.

    Returns:
        ``value`` as an ``int``.

    Raises:
        ArgumentTypeError: (a TypeError) If ``value`` is not an integer (a
            float such as 2.5 or 4.0, a bool, a string).
        ConfigurationError: If ``value`` is below ``least``.
    """
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise ArgumentTypeError(
            f"{name} must be a whole number >= {least}, got {value!r} "
            f"({type(value).__name__})"
        )
    if value < least:
        raise ConfigurationError(
            f"{name} must be a whole number >= {least}, got {value}"
        )
    return int(value)


def as_vector(name: str, value: Any, size: int) -> FloatArray:
    """Return ``value`` as a finite float vector of shape ``(size,)``.

    Args:
        name: Argument name used in the error message.
        value: Array-like to check.
        size: Required length.

    Returns:
        A float64 array of shape ``(size,)``.

    Raises:
        ConfigurationError: (a ValueError) If an entry is not a number, the
            shape differs, or an entry is NaN or infinite.
    """
    array = floats(name, value, f"shape ({size},)")
    if array.shape != (size,):
        raise ConfigurationError(f"{name} must have shape ({size},), got {array.shape}")
    if not np.all(np.isfinite(array)):
        bad = int(np.flatnonzero(~np.isfinite(array))[0])
        raise ConfigurationError(
            f"{name} must be finite, got {array[bad]} at index {bad}"
        )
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
        ConfigurationError: (a ValueError) On an entry that is not a number,
            a wrong shape, a non-finite entry, an entry that is negative (or
            zero, unless ``allow_zero``) or above :data:`GAIN_LIMIT`.
    """
    array = floats(name, value, f"a scalar or shape ({size},)")
    if array.shape == ():
        array = np.full(size, float(array))
    array = as_vector(name, array, size)
    bad = array < 0.0 if allow_zero else array <= 0.0
    if np.any(bad):
        index = int(np.flatnonzero(bad)[0])
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigurationError(
            f"{name} must be {bound} in every entry, "
            f"got {array[index]} at index {index}"
        )
    if np.any(array > GAIN_LIMIT):
        index = int(np.flatnonzero(array > GAIN_LIMIT)[0])
        raise ConfigurationError(
            f"{name} must be <= {GAIN_LIMIT:g} in every entry (no actuator "
            f"realises more), got {array[index]} at index {index}"
        )
    return array


def as_real(name: str, value: Any) -> float:
    """Return ``value`` as a float (NaN and inf kept for the caller to judge).

    Raises:
        ConfigurationError: (a ValueError) If ``value`` is a bool, a string
            or not a number.
    """
    if not isinstance(value, bool | str):
        try:
            return float(value)
        except (TypeError, ValueError):
            pass
    raise ConfigurationError(f"{name} must be a number, got {value!r}")


def as_positive(name: str, value: float) -> float:
    """Return ``value`` as a finite float that is strictly positive.

    Raises:
        ConfigurationError: (a ValueError) If ``value`` is not a number, not
            finite or not > 0.
    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = np.nan
    if isinstance(value, bool | str) or not np.isfinite(number) or number <= 0.0:
        raise ConfigurationError(f"{name} must be a finite number > 0, got {value!r}")
    return number


def as_finite(name: str, value: float) -> float:
    """Return ``value`` as a finite float.

    Raises:
        ConfigurationError: (a ValueError) If ``value`` is not a number or not
            finite.
    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = np.nan
    if isinstance(value, bool | str) or not np.isfinite(number):
        raise ConfigurationError(f"{name} must be a finite number, got {value!r}")
    return number
