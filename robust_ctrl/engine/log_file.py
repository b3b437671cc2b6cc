"""The ``.npz`` file of a simulation log: its layout, writing it, reading it.

A saved :class:`~robust_ctrl.engine.log.SimulationLog` is one ``.npz``
archive: every series (:data:`SERIES`), ``gamma``, what the log knows beside
them (names, joint limits, settle time, engine, compiled, a motor's applied
torque ``tau_applied``) and a format mark,
each as an ``.npy`` member. The file may come from anyone, so
:func:`read_log_file` checks every member's header (dtype, dimensions, size
against the archive and :data:`~robust_ctrl.caps.MAX_LOG_BYTES`) and the
shapes against each other before it reads any data.
"""

from __future__ import annotations

import math
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from robust_ctrl.caps import MAX_LOG_BYTES
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.limits import JointLimits
from robust_ctrl.outputs import atomic_write

#: The per-instant series of a log, in their order in
#: :class:`~robust_ctrl.engine.log.SimulationLog`.
SERIES = (
    "t",
    "q",
    "dq",
    "q_ref",
    "dq_ref",
    "ddq_ref",
    "e",
    "de",
    "tau",
    "S",
    "controller_state",
)
#: Marks a ``.npz`` written by :func:`write_log_file`, with its layout.
_FORMAT_KEY = "robust_ctrl_simulation_log"
_FORMAT_VERSION = 3
#: Formats :func:`read_log_file` reads: 2 lacks ``engine`` and ``compiled``.
#: ``tau_applied`` is an optional member of format 3 (a log of an ideal
#: motor, and any written before motors, has none): no new format.
_READABLE_FORMATS = (2, 3)
#: The engines a run may have stepped on (``SimulationLog.engine``).
ENGINES = ("native", "python")
#: Each array of a saved log: the dtype kinds it may have (floats, text,
#: whole numbers) and its number of dimensions.
_MEMBERS = {
    **{name: ("f", 1 if name == "t" else 2) for name in SERIES},
    "gamma": ("f", 1),
    "dof_names": ("U", 1),
    "limits_lower": ("f", 1),
    "limits_upper": ("f", 1),
    "limits_position_index": ("iu", 1),
    "limits_velocity": ("f", 1),
    "limits_effort": ("f", 1),
    "settle_time": ("f", 0),
    "engine": ("U", 0),
    "compiled": ("b", 0),
    "tau_applied": ("f", 2),
    _FORMAT_KEY: ("iu", 0),
}
#: The arrays a log may lack: names, and the limits and settle time (a log
#: run without them); the limits come all together or not at all.
_LIMITS = tuple(n for n in _MEMBERS if n.startswith("limits_"))
_OPTIONAL = frozenset(
    {"dof_names", "settle_time", "engine", "compiled", "tau_applied", *_LIMITS}
)
_KIND_NAMES = {"f": "floats", "U": "text", "iu": "a whole number", "b": "a bool"}
#: What reading a damaged or forged archive raises.
_UNREADABLE = (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error)
_HEADER_READERS = {
    (1, 0): np.lib.format.read_array_header_1_0,
    (2, 0): np.lib.format.read_array_header_2_0,
}


def write_log_file(path: str | Path, fields: Mapping[str, Any]) -> None:
    """Write a log to ``path`` as ``.npz``; :func:`read_log_file` reads it back exactly.

    Args:
        path: The ``.npz`` file (replaced atomically if it exists).
        fields: The log's fields by name, as
            :class:`~robust_ctrl.engine.log.SimulationLog` has them: every
            series of :data:`SERIES`, ``gamma``, ``dof_names``, ``limits``,
            ``settle_time``, ``engine``, ``compiled`` and ``tau_applied``
            (None: not saved).

    Raises:
        ConfigurationError: If the folder of ``path`` does not exist.
    """
    target = Path(path)
    if not target.parent.is_dir():
        raise ConfigurationError(f"path: folder {str(target.parent)!r} does not exist")
    arrays: dict[str, Any] = {name: fields[name] for name in SERIES}
    arrays["gamma"] = fields["gamma"]
    if fields["dof_names"] is not None:
        arrays["dof_names"] = np.array(fields["dof_names"], dtype=str)
    if fields["limits"] is not None:
        arrays.update(fields["limits"].arrays())
    if fields["settle_time"] is not None:
        arrays["settle_time"] = np.array(float(fields["settle_time"]))
    if fields["engine"] is not None:
        arrays["engine"] = np.array(fields["engine"], dtype=str)
    if fields["compiled"] is not None:
        arrays["compiled"] = np.array(bool(fields["compiled"]))
    if fields.get("tau_applied") is not None:
        arrays["tau_applied"] = fields["tau_applied"]
    arrays[_FORMAT_KEY] = np.array(_FORMAT_VERSION)
    with atomic_write(target, "wb") as handle:
        np.savez(handle, **arrays)


def read_log_file(path: str | Path) -> dict[str, Any]:
    """The fields of a log written by :func:`write_log_file`, checked first.

    The file may come from anyone: each array's header is read and
    checked first (the dtype the log writes, its number of dimensions,
    no more bytes than the archive holds for it, :data:`MAX_LOG_BYTES`
    in all), then the shapes against each other (every series has the
    rows of ``t``, the widths of ``q`` and ``dq``; ``gamma`` and
    ``dof_names`` have nv entries); only then is it read.

    Args:
        path: The ``.npz`` file.

    Returns:
        The keyword arguments of
        :class:`~robust_ctrl.engine.log.SimulationLog` (every field but
        ``substeps``, which is not saved).

    Raises:
        ConfigurationError: If nothing exists at ``path``, it is a folder,
            or it is not a saved log (e.g. an ``.npy`` array or a text
            file, Python objects, an array of another dtype, shape or
            size than a log has); the message names the path and the
            array.
    """
    source = Path(path)
    if source.is_dir():
        raise ConfigurationError(
            f"path {str(source)!r} is a folder, not a log saved by SimulationLog.save"
        )
    if not source.is_file():
        raise ConfigurationError(
            f"path: no file {str(source)!r} (nothing exists there)"
        )
    # np.load reads a lone .npy array, or tries a pickle, for what is
    # not a zip: neither is a saved log
    if not zipfile.is_zipfile(source):
        raise ConfigurationError(
            f"{str(source)!r} is not a log saved by SimulationLog.save "
            "(not an .npz archive)"
        )
    headers = _read_headers(source)
    missing = [n for n in _MEMBERS if n not in headers and n not in _OPTIONAL]
    limits = [n for n in _LIMITS if n in headers]
    if limits and len(limits) != len(_LIMITS):
        missing += [n for n in _LIMITS if n not in headers]
    if missing:
        raise _not_a_log(source, f"it lacks {', '.join(missing)}")
    _check_layout(source, {name: shape for name, (shape, _, _) in headers.items()})
    try:
        # each array from the very member whose header was checked
        with zipfile.ZipFile(source) as archive:
            stored: dict[str, Any] = {}
            for name, (_, _, info) in headers.items():
                with archive.open(info) as stream:
                    stored[name] = np.lib.format.read_array(stream, allow_pickle=False)
    except _UNREADABLE as error:
        raise _not_a_log(source, f"an .npz archive it cannot read: {error}") from error
    version = int(stored.pop(_FORMAT_KEY))
    if version not in _READABLE_FORMATS:
        raise ConfigurationError(
            f"{str(source)!r} is a log of format {version}; this version "
            f"reads formats {', '.join(map(str, _READABLE_FORMATS))}"
        )
    names = stored.pop("dof_names", None)
    settle = stored.pop("settle_time", None)
    engine = stored.pop("engine", None)
    compiled = stored.pop("compiled", None)
    applied = stored.pop("tau_applied", None)
    if engine is not None and str(engine) not in ENGINES:
        raise _not_a_log(source, f"its engine is {str(engine)!r}, not one of {ENGINES}")
    return {
        **{name: stored[name] for name in (*SERIES, "gamma")},
        "dof_names": None if names is None else tuple(str(n) for n in names),
        "limits": (
            JointLimits.from_arrays(stored) if "limits_effort" in stored else None
        ),
        "settle_time": None if settle is None else float(settle),
        "engine": None if engine is None else str(engine),
        "compiled": None if compiled is None else bool(compiled),
        "tau_applied": applied,
    }


def _not_a_log(source: Path, why: str) -> ConfigurationError:
    return ConfigurationError(
        f"{str(source)!r} is not a log saved by SimulationLog.save ({why})"
    )


def _read_headers(
    source: Path,
) -> dict[str, tuple[tuple[int, ...], np.dtype, zipfile.ZipInfo]]:
    """The shape, dtype and member of each array of a log's archive, from headers.

    First refuses an archive in which two members name the same array
    (``q.npy`` twice, or ``q`` beside ``q.npy``: a reader would check one
    and read the other). Then reads the ``.npy`` header of every member
    :func:`read_log_file` reads (a few hundred bytes each), never their
    data, and refuses a dtype the log does not write, a wrong number of
    dimensions, and a declared size above what the archive records for the
    member or above :data:`~robust_ctrl.caps.MAX_LOG_BYTES` in all.

    Raises:
        ConfigurationError: Naming the path and the array.
    """
    headers = {}
    total = 0
    try:
        with zipfile.ZipFile(source) as archive:
            members = archive.infolist()
            seen: dict[str, str] = {}
            for info in members:
                name = info.filename.removesuffix(".npy")
                if name in seen:
                    raise _not_a_log(
                        source,
                        f"two of its members name the array {name}: "
                        f"{seen[name]!r} and {info.filename!r}",
                    )
                seen[name] = info.filename
            for info in members:
                name = info.filename.removesuffix(".npy")
                if name not in _MEMBERS:
                    continue
                with archive.open(info) as stream:
                    version = np.lib.format.read_magic(stream)
                    if version not in _HEADER_READERS:
                        raise _not_a_log(
                            source, f"its {name} array has .npy version {version}"
                        )
                    shape, _, dtype = _HEADER_READERS[version](stream)
                    data = info.file_size - stream.tell()
                kind, ndim = _MEMBERS[name]
                if dtype.hasobject:
                    raise _not_a_log(
                        source,
                        f"its {name} array holds Python objects, which a saved "
                        "log never does",
                    )
                if dtype.kind not in kind or len(shape) != ndim:
                    raise _not_a_log(
                        source,
                        f"its {name} array is {dtype} of shape {shape}; a log "
                        f"writes {_KIND_NAMES[kind]} of {ndim} dimensions",
                    )
                size = math.prod(shape) * dtype.itemsize
                if size > data:
                    raise _not_a_log(
                        source,
                        f"its {name} array declares shape {shape} of {dtype}, "
                        f"{size} bytes, but the archive holds {max(data, 0)} "
                        "bytes for it",
                    )
                total += size
                if total > MAX_LOG_BYTES:
                    raise _not_a_log(
                        source,
                        f"its arrays, up to {name}, hold more than "
                        f"MAX_LOG_BYTES = {MAX_LOG_BYTES} bytes",
                    )
                headers[name] = (shape, dtype, info)
    except _UNREADABLE as error:
        if isinstance(error, ConfigurationError):
            raise
        raise _not_a_log(source, f"an .npz archive it cannot read: {error}") from error
    return headers


def _check_layout(source: Path, shapes: dict[str, tuple[int, ...]]) -> None:
    """Refuse arrays whose shapes do not fit together as one log's.

    Raises:
        ConfigurationError: Naming the path and the first array that does
            not fit (its shape and the expected one).
    """
    rows = shapes["t"][0]
    nq, nv = shapes["q"][1], shapes["dq"][1]
    expected: dict[str, tuple[int | None, ...]] = {
        name: (rows, nq if name in ("q", "q_ref") else nv)
        for name in SERIES
        if name not in ("t", "controller_state")
    }
    expected["tau_applied"] = (rows, nv)
    expected["controller_state"] = (rows, None)
    expected["gamma"] = (nv,)
    expected["dof_names"] = (nv,)
    expected.update({name: (nv,) for name in _LIMITS})
    expected["settle_time"] = ()
    expected["engine"] = ()
    expected["compiled"] = ()
    expected[_FORMAT_KEY] = ()
    for name, want in expected.items():
        shape = shapes.get(name)
        if shape is None:
            continue
        if len(shape) != len(want) or any(
            w is not None and s != w for s, w in zip(shape, want, strict=True)
        ):
            shown = tuple("k" if w is None else w for w in want)
            raise _not_a_log(
                source,
                f"its {name} array has shape {shape}; with {rows} rows of t, "
                f"nq = {nq} and nv = {nv} a log's has {shown}",
            )
