"""What a closed-loop run is given, checked before anything is allocated.

The duration as a whole number of control periods (:func:`instants_of`),
the plants and controllers of a batch (:func:`check_types`), the initial
states one row per run (:func:`per_run`), and the memory a full log may take
(:func:`available_memory`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np

from robust_ctrl._validation import FloatArray, as_vector, check_type, floats
from robust_ctrl.controllers.base import (
    Controller,
)
from robust_ctrl.engine.log import LogRecorder
from robust_ctrl.engine.options import (
    MULTIPLE_TOLERANCE,
    RunOptions,
)
from robust_ctrl.errors import (
    ArgumentTypeError,
    ConfigurationError,
)
from robust_ctrl.model.plant import Plant
from robust_ctrl.reference.base import Reference

#: Most control instants in a run: beyond 2^53 the instant count k, and so
#: the time k T, is no longer exact in float64.
MAX_INSTANTS = 2**53
#: Reference samples the encoder-resolution check reads over a run.
ENCODER_CHECK_SAMPLES = 4097


def instants_of(duration: float, period: float) -> int:
    """Control periods in ``duration``: a whole number, >= 1.

    Raises:
        ConfigurationError: If ``duration`` is not finite and positive, is
            shorter than one period, is more than :data:`MAX_INSTANTS`
            periods, or is not a whole number of periods (relative tolerance
            1e-9); the message gives the nearest valid ones.
    """
    try:
        value = float(duration)
    except (TypeError, ValueError):
        value = math.nan
    if isinstance(duration, bool) or not math.isfinite(value) or value <= 0.0:
        raise ConfigurationError(
            f"duration must be a finite number > 0, in s, got {duration!r}"
        )
    duration = value
    ratio = duration / period
    # not ``ratio > MAX_INSTANTS``: that is False for NaN
    if not ratio <= MAX_INSTANTS:
        raise ConfigurationError(
            f"duration ({duration:g} s) must be at most {MAX_INSTANTS} control "
            f"periods ({period:g} s), got {ratio:.3g} periods"
        )
    n = round(ratio)
    if n < 1:
        raise ConfigurationError(
            f"duration ({duration:g} s) is shorter than one control period "
            f"({period:g} s)"
        )
    if abs(n * period - duration) > MULTIPLE_TOLERANCE * duration:
        below, above = math.floor(ratio), math.ceil(ratio)
        nearest = " or ".join(
            f"{count * period:.12g} s" for count in (below, above) if count >= 1
        )
        raise ConfigurationError(
            f"duration ({duration:.12g} s) is not a whole number of control "
            f"periods ({period:g} s); use {nearest} (it is refused, not "
            "shortened)"
        )
    return n


#: Bytes of full logs allocated without asking the OS first: reading
#: /proc/meminfo costs about 0.1 ms a batch, a 2 s UR5 log is 1 MB, and
#: numpy names the size itself should so little not fit.
SMALL_LOGS = 64 * 2**20


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation, or None if unknown."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_types(
    plant: Plant | Sequence[Plant],
    controllers: Sequence[Controller],
    reference: Reference,
) -> list[Plant]:
    """Refuse arguments of the wrong type, and a controller given twice.

    Returns:
        The plant of each run.

    Raises:
        TypeError: Naming the argument (``controllers[i]`` for a law,
            ``plant[i]`` for a plant) and the type it expects.
        ConfigurationError: If ``controllers`` is empty or holds one
            instance twice (the runs would share, and each advance, its
            state), or ``plant`` holds another number of plants or plants on
            other joints than the first.
    """
    if isinstance(plant, Plant | str) or not isinstance(plant, Sequence):
        check_type("plant", plant, Plant, "robust_ctrl.Plant or a sequence of them")
    check_type("reference", reference, Reference, "robust_ctrl.reference.Reference")
    if isinstance(controllers, Controller) or not isinstance(controllers, Sequence):
        raise ArgumentTypeError(
            f"controllers must be a sequence of Controller, got "
            f"{type(controllers).__name__}"
        )
    if not controllers:
        raise ConfigurationError("controllers must hold at least one controller")
    first: dict[int, int] = {}
    for i, controller in enumerate(controllers):
        check_type(
            f"controllers[{i}]", controller, Controller, "robust_ctrl.Controller"
        )
        j = first.setdefault(id(controller), i)
        if j != i:
            raise ConfigurationError(
                f"controllers[{i}] is the same instance as controllers[{j}] "
                f"({type(controller).__name__}): each run needs its own "
                "controller, or the runs share its state; build one per run"
            )
    if isinstance(plant, Plant):
        return [plant] * len(controllers)
    if len(plant) != len(controllers):
        raise ConfigurationError(
            f"plant must be one Plant or one per controller ({len(controllers)}), "
            f"got {len(plant)} plants"
        )
    for i, each in enumerate(plant):
        check_type(f"plant[{i}]", each, Plant, "robust_ctrl.Plant")
        if _joints(each) != _joints(plant[0]):
            raise ConfigurationError(
                f"plant[{i}] has joints {_joints(each)}, plant[0] has "
                f"{_joints(plant[0])}: the runs of a batch share one reference "
                "and one configuration space"
            )
    return list(plant)


def _joints(plant: Plant) -> list[tuple[str, str]]:
    """A plant's degrees of freedom by name, with their joint type where known."""
    model = getattr(plant.dynamics, "model", None)
    kinds = (
        [model.joints[j].shortname() for j in range(1, model.njoints)]
        if model is not None and len(model.joints) - 1 == len(plant.dynamics.dof_names)
        else ["?"] * len(plant.dynamics.dof_names)
    )
    return list(zip(plant.dynamics.dof_names, kinds, strict=True))


def per_run(
    name: str, value: FloatArray | None, default: FloatArray, runs: int, size: int
) -> FloatArray:
    """An initial state as one row per run, shape (B, size).

    Raises:
        ConfigurationError: Unless ``value`` is None, shape (size,) or
            (B, size), and finite.
    """
    if value is None:
        return np.tile(default, (runs, 1))
    expected = f"shape ({size},) or ({runs}, {size}) (one row per run)"
    array = floats(name, value, expected)
    if array.ndim <= 1:
        return np.tile(as_vector(name, array, size), (runs, 1))
    if array.shape != (runs, size):
        raise ConfigurationError(
            f"{name} must have {expected}, got shape {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        b, j = (int(i[0]) for i in np.nonzero(~np.isfinite(array)))
        raise ConfigurationError(
            f"{name} must be finite, got {array[b, j]} at row {b}, index {j}"
        )
    return array


def check_encoder(
    steps: FloatArray,
    reference: Reference,
    instants: int,
    period: float,
    dof_names: Sequence[str],
) -> None:
    """Refuse an encoder step (nv,) coarser than the reference's motion on a joint.

    The motion is read at up to :data:`ENCODER_CHECK_SAMPLES` instants
    spread over the run (``instants`` control periods of ``period`` s),
    before it starts.

    Raises:
        ConfigurationError: Naming the joint and both sizes.
    """
    if not np.any(steps > 0.0):
        return
    count = min(instants + 1, ENCODER_CHECK_SAMPLES)
    rows = np.unique(np.linspace(0, instants, count).round().astype(np.int64))
    q_ref = reference.sample_many(rows * period)[0]
    motion = q_ref.max(axis=0) - q_ref.min(axis=0)
    coarse = (steps > 0.0) & (steps > motion)
    if np.any(coarse):
        j = int(np.flatnonzero(coarse)[0])
        raise ConfigurationError(
            f"sensor.encoder_resolution ({steps[j]:g}) on "
            f"{dof_names[j]!r} exceeds the reference's motion "
            f"on that joint over the run ({motion[j]:.3g}): every reading "
            "would round to the same few counts"
        )


def check_memory(
    options: RunOptions, instants: int, runs: int, nq: int, nv: int, sizes: list[int]
) -> None:
    """Refuse full logs that cannot fit in the memory available, before allocating.

    Args:
        options: The run options (their ``record`` and ``record_every``).
        instants: Control periods in the run.
        runs: Runs in the batch.
        nq: Configuration size.
        nv: Velocity size.
        sizes: Each run's law state size (plus nv where a motor's applied
            torque is logged too).

    Raises:
        ConfigurationError: Saying how much is needed and how to need less.
    """
    if options.record != "full":
        return
    every = options.record_every
    needed = sum(
        LogRecorder.bytes_needed(instants + 1, every, nq, nv, k) for k in sizes
    )
    if needed <= SMALL_LOGS:
        return
    available = available_memory()
    if available is None or needed <= available:
        return
    gib = 2.0**30
    raise ConfigurationError(
        f"the full logs of these {runs} run(s) need {needed / gib:.3g} GiB, "
        f"more than the {available / gib:.3g} GiB of memory available; "
        "pass record='metrics' (--record metrics) to keep only metrics and "
        "final states, or record_every=k (--record-every K) to keep every "
        "k-th instant"
    )
