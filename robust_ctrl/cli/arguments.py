"""The command line's argument converters, each an argparse ``type``.

One converter per kind of value. Each returns the value read or raises
:class:`argparse.ArgumentTypeError`, whose message argparse prints after
``argument --option:``; so the message says what was expected and quotes
what was given.
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from robust_ctrl.caps import MAX_ARMATURE, MAX_FREQUENCY
from robust_ctrl.engine.spec import TrackingSpec, key_values, numbers
from robust_ctrl.errors import ConfigurationError

#: The keys of --reference.
REFERENCE_KEYS = ("center", "amplitude", "frequency")
#: --path's kinds and the keys each takes (see TaskSpaceReference.circle,
#: .line, .waypoints; move_time is line's duration, renamed so as not to be
#: read as --duration).
PATH_KEYS = {
    "circle": (
        "frame",
        "radius",
        "frequency",
        "center",
        "normal",
        "phase",
        "pose",
        "orientation",
    ),
    "line": (
        "frame",
        "displacement",
        "end",
        "start",
        "move_time",
        "pose",
        "orientation",
    ),
    "waypoints": ("frame", "points", "times", "pose", "orientation"),
}


#: The model data options: (option, what, unit), read into the
#: UncertaintyDistribution field of the option's name.
MODEL_DATA_OPTIONS = (
    (
        "--stiction",
        "static friction Fs (the torque a joint at rest holds before it "
        "breaks free; at least the Coulomb level at both ends)",
        "N m (N)",
    ),
    (
        "--stribeck-velocity",
        "Stribeck velocity vs (sliding friction h + (Fs - h) exp(-(dq/vs)^2); 0: none)",
        "rad/s (m/s)",
    ),
    (
        "--motor-lag",
        "motor torque lag time constant tau_m (first order; bandwidth "
        "1/(2 pi tau_m) Hz; 0: none)",
        "s",
    ),
    (
        "--motor-delay",
        "motor transport delay, any fraction of a control period (beside "
        "--delay, the controller's latency in whole periods; 0: none)",
        "s",
    ),
    (
        "--torque-resolution",
        "motor torque resolution (the command rounded to a multiple; 0: continuous)",
        "N m (N)",
    ),
)


def _number(text: str, expected: str = "a number") -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None


def positive(most: float = math.inf) -> Callable[[str], float]:
    """A number in (0, ``most``]; finite when ``most`` is infinite.

    Args:
        most: The largest value taken; infinite (the default) for any finite
            number > 0, as the run options take.

    Returns:
        The converter.
    """
    if math.isfinite(most):
        word, expected = "a number", f"a number > 0 and <= {most:g}"
    else:
        # (0, inf] would take inf: the bound left to state is finiteness
        word, expected = "a number > 0", "a finite number > 0"

    def parse(text: str) -> float:
        value = _number(text, word)
        # not ``value <= 0.0 or value > most``: both are False for NaN
        if not (0.0 < value <= most and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    return parse


def non_negative(most: float) -> Callable[[str], float]:
    """A number in [0, ``most``].

    Args:
        most: The largest value taken.

    Returns:
        The converter.
    """

    def parse(text: str) -> float:
        value = _number(text)
        if not 0.0 <= value <= most:
            raise argparse.ArgumentTypeError(
                f"expected a number >= 0 and <= {most:g}, got {text!r}"
            )
        return value

    return parse


def fraction(text: str) -> float:
    """A relative size in [0, 1)."""
    value = _number(text)
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(
            f"expected a fraction in [0, 1) (0.15 is 15 %), got {text!r}"
        )
    return value


def count(least: int, most: int | None = None) -> Callable[[str], int]:
    """A whole number in [``least``, ``most``].

    Args:
        least: The smallest value taken.
        most: The largest value taken; no bound when None.

    Returns:
        The converter.
    """
    expected = f"a whole number >= {least}" + (
        "" if most is None else f" and <= {most}"
    )

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = least - 1
        if value < least or (most is not None and value > most):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    return parse


def step_argument(text: str) -> float | str:
    """``--physics-step``: a step in s, finite and > 0, or ``auto``."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return positive()(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"expected a step in s > 0 or 'auto', got {text!r}"
        ) from None


def path(text: str) -> Path:
    """A non-empty path; ``''`` would mean the cwd."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected a path, got {text!r}")
    return Path(text)


def address(text: str) -> str:
    """A non-empty scheduler address, stripped."""
    if not text.strip():
        raise argparse.ArgumentTypeError(
            "expected a scheduler address such as tcp://127.0.0.1:8786, got ''"
        )
    return text.strip()


def spec_argument(text: str) -> TrackingSpec:
    """``--spec``: ``key=value,...`` (see :meth:`TrackingSpec.parse`)."""
    try:
        return TrackingSpec.parse(text)
    except ConfigurationError as error:
        raise argparse.ArgumentTypeError(str(error).removeprefix("--spec: ")) from None


def reference_argument(text: str) -> dict[str, object]:
    """``--reference``: ``key=value,...`` as ``--spec`` (center, amplitude, frequency).

    ``center`` is a pose the model carries, by name, or a bracketed
    configuration; ``amplitude`` a number or a bracketed list; ``frequency``
    a number, in rad / s.
    """
    try:
        raw = key_values(text, "--reference", REFERENCE_KEYS)
        values: dict[str, object] = {}
        for key, value in raw.items():
            named = key == "center" and not value.startswith("[")
            values[key] = value if named else numbers("--reference", key, value)
    except ConfigurationError as error:
        raise argparse.ArgumentTypeError(
            str(error).removeprefix("--reference: ")
        ) from None
    frequency = values.get("frequency")
    if frequency is not None and not (
        isinstance(frequency, float) and 0.0 < frequency <= MAX_FREQUENCY
    ):
        raise argparse.ArgumentTypeError(
            f"frequency must be one number > 0 and <= {MAX_FREQUENCY:g} (rad/s), "
            f"got {raw['frequency']!r}"
        )
    return values


def armature_argument(text: str) -> float | list[float]:
    """``--armature``: one value for every joint, or a bracketed list, kg m^2."""
    try:
        value = numbers("--armature", "armature", text)
    except ConfigurationError as error:
        raise argparse.ArgumentTypeError(
            str(error).removeprefix("--armature: armature ")
        ) from None
    for item in np.atleast_1d(value):
        if not 0.0 <= item <= MAX_ARMATURE:
            raise argparse.ArgumentTypeError(
                f"expected values >= 0 and <= {MAX_ARMATURE:g} kg m^2, got {text!r}"
            )
    return value


def path_argument(text: str) -> dict[str, object]:
    """``--path``: ``KIND,key=value,...``, a task-space reference of a frame.

    KIND is circle, line or waypoints (:data:`PATH_KEYS` lists each one's
    keys); ``frame`` names the frame, ``pose`` is a pose the model carries,
    by name, or a bracketed configuration, ``orientation`` true or false,
    the other values numbers or bracketed lists (``points`` the waypoints'
    3 N coordinates in a row).
    """
    kind, _, rest = text.strip().partition(",")
    kind = kind.strip()
    if kind not in PATH_KEYS:
        raise argparse.ArgumentTypeError(
            f"expected KIND,key=value,... with KIND one of {', '.join(PATH_KEYS)}, "
            f"got {text!r}"
        )
    try:
        raw = key_values(rest, f"--path {kind}", PATH_KEYS[kind])
        values: dict[str, object] = {"kind": kind}
        for key, value in raw.items():
            if key == "frame" or (key == "pose" and not value.startswith("[")):
                values[key] = value
            elif key == "orientation":
                if value.lower() not in ("true", "false"):
                    raise ConfigurationError(
                        f"--path {kind}: orientation must be true or false, "
                        f"got {value!r}"
                    )
                values[key] = value.lower() == "true"
            else:
                values[key] = numbers(f"--path {kind}", key, value)
    except ConfigurationError as error:
        raise argparse.ArgumentTypeError(str(error).removeprefix("--path ")) from None
    if "frame" not in values:
        raise argparse.ArgumentTypeError(
            f"{kind}: give the frame that follows the path, e.g. "
            f"'{kind},frame=tool0,...'"
        )
    return values


def friction_bounds_argument(text: str) -> tuple[Any, Any]:
    """``--viscous`` / ``--coulomb``: ``LO,HI``, each a number or a bracketed list.

    Only the syntax and signs are checked here; the lengths against the
    arm's joints where the arm is known.
    """
    parts = re.split(r",(?![^\[]*\])", text.strip())
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(
            "expected LO,HI (each a number or '[v1 v2 ...]' per joint, >= 0, "
            f"LO <= HI), got {text!r}"
        )
    bounds = []
    for end, part in zip(("LO", "HI"), parts, strict=True):
        try:
            value = numbers("", end, part.strip())
        except ConfigurationError:
            raise argparse.ArgumentTypeError(
                f"{end} must be a number or '[v1 v2 ...]', got {part.strip()!r} "
                f"in {text!r}"
            ) from None
        array = np.asarray(value)
        if not (np.all(np.isfinite(array)) and np.all(array >= 0.0)):
            raise argparse.ArgumentTypeError(
                f"expected bounds finite and >= 0, got {text!r}"
            )
        bounds.append(value if isinstance(value, float) else tuple(value))
    lo, hi = (np.asarray(b) for b in bounds)
    if lo.shape != hi.shape and lo.ndim == hi.ndim == 1:
        raise argparse.ArgumentTypeError(
            f"LO and HI must have as many values, got {lo.size} and {hi.size}"
        )
    if np.any(lo > hi):
        raise argparse.ArgumentTypeError(
            f"expected LO <= HI in every entry, got {text!r}"
        )
    return bounds[0], bounds[1]


def model_data_argument(text: str) -> tuple[Any, Any]:
    """``--stiction``, ``--motor-lag`` ...: ``VALUE`` or ``LO,HI``.

    Each a number or a bracketed list per joint, finite and >= 0; one value
    is a range of zero width (the true arm's value). Read as
    :func:`friction_bounds_argument` reads a pair.
    """
    parts = re.split(r",(?![^\[]*\])", text.strip())
    if len(parts) == 1:
        try:
            value = numbers("", "VALUE", text.strip())
        except ConfigurationError:
            raise argparse.ArgumentTypeError(
                "expected VALUE or LO,HI (each a number or '[v1 v2 ...]' per "
                f"joint, >= 0), got {text!r}"
            ) from None
        array = np.asarray(value)
        if not (np.all(np.isfinite(array)) and np.all(array >= 0.0)):
            raise argparse.ArgumentTypeError(
                f"expected values finite and >= 0, got {text!r}"
            )
        point = value if isinstance(value, float) else tuple(value)
        return point, point
    return friction_bounds_argument(text)
