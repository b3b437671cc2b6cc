"""The table of a Monte Carlo campaign on disk: its columns, CSV and Parquet.

A campaign table has one row per (draw, controller) with the columns of
:func:`campaign_columns`, among them the conditions of the base study that
decide the numbers (:data:`CONDITION_COLUMNS`). This module writes it as
the campaign runs (an append log beside the output, flushed after each
draw, replaced by the sorted table at the end, see :class:`TableFile`),
reads it back with its types (:func:`read_table`) and finds the draws a
table already holds when a campaign is resumed (:func:`finished_rows`),
refusing a table run under other conditions.
"""

from __future__ import annotations

import csv
import fcntl
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from robust_ctrl.caps import MAX_FIELD
from robust_ctrl.errors import ConfigurationError, OutputFull
from robust_ctrl.model.model_data import MODEL_DATA
from robust_ctrl.outputs import FULL_ERRORS, atomic_write, check_output_file, require

#: One row of a campaign table, by column.
Row = dict[str, object]
#: Metrics stored per joint in every row (see
#: :class:`~robust_ctrl.engine.metrics.TrackingMetrics`).
ROW_METRICS = (
    "iae",
    "ise",
    "max_error",
    "energy",
    "tv",
    "settled_max_error",
    "saturation",
    "position_excess",
    "velocity_excess",
)
#: Layout of the table this version writes; a table of another layout
#: (older: without the column) is not continued. 4: the Coulomb model,
#: effort limits, sensor, reference, initial state and model are recorded;
#: 5: the drawn stiction, motors and armature (``stiction_j`` ...,
#: :data:`~robust_ctrl.model.model_data.MODEL_DATA`), and the model's digest
#: covers them.
TABLE_FORMAT = 5
#: Output formats, by suffix.
FORMATS = (".csv", ".parquet")
#: Conditions of the base study, the same in every row of one campaign but
#: ``gains`` (its row's controller's): simulated time (s), control period
#: (s), physics step (s; the control period, the longest substep, with the
#: automatic step), the step rule (``fixed`` or ``auto``), the automatic
#: step's tolerance on q and dq and its most substeps per period (0 for a
#: fixed step), integrator, Coulomb sign, delay (control
#: periods), divergence speed (rad / s), a fingerprint of the gains, the
#: settle time of the settled error (s), the tracking spec the verdicts
#: judge ("" for none), the Coulomb friction model, whether torques are
#: clipped to the effort limits (1 or 0), whether the design lets the runs
#: start (``feasible``, ``allowed`` or ``refused``), digests of the base sensor, the
#: reference, the initial state and the nominal model ("" for no sensor or
#: the reference's initial state; see
#: :func:`~robust_ctrl.campaign.draw.study_conditions`) and the table's format.
CONDITION_COLUMNS = (
    "duration",
    "control_period",
    "physics_step",
    "step_rule",
    "step_tolerance_q",
    "step_tolerance_dq",
    "max_substeps",
    "integrator",
    "coulomb_sign",
    "delay",
    "divergence_speed",
    "gains",
    "settle_time",
    "spec",
    "coulomb_model",
    "effort_limits",
    "feasibility",
    "sensor",
    "reference",
    "initial_state",
    "model",
    "table_format",
)
#: Columns holding whole numbers and text; every other column is a float.
INT_COLUMNS = frozenset(
    {
        "draw",
        "diverged_joint",
        "sensor_seed",
        "delay",
        "max_substeps",
        "table_format",
        "compiled",
        "effort_limits",
    }
)
STR_COLUMNS = frozenset(
    {
        "controller",
        "status",
        "message",
        "verdict",
        "spec_reason",
        "spec",
        "inertia_scaling",
        "payload_frame",
        "integrator",
        "coulomb_sign",
        "step_rule",
        "gains",
        "engine",
        "coulomb_model",
        "feasibility",
        "sensor",
        "reference",
        "initial_state",
        "model",
        "search",
        "plan",
    }
)


def campaign_columns(nv: int, n_links: int) -> list[str]:
    """The columns of a campaign table, in order.

    Args:
        nv: Degrees of freedom.
        n_links: Links (joints with degrees of freedom).

    Returns:
        Status columns, the verdict against the spec (``verdict``: ``pass``,
        ``fail`` or "" without a spec; ``spec_value``: the violation, <= 1
        passes; ``spec_reason``), what ran (``engine``: ``native`` or
        ``python``; ``compiled``: 1 when the law ran in the compiled loop,
        else 0; both empty for a run that never started), then
        :data:`CONDITION_COLUMNS`, then the drawn parameters'
        (:func:`~robust_ctrl.campaign.draw.draw_parameters`, the model data
        of :data:`~robust_ctrl.model.model_data.MODEL_DATA` last), then
        ``{metric}_{j}`` for each of :data:`ROW_METRICS`.
    """
    columns = [
        "draw",
        "controller",
        "status",
        "diverged_time",
        "diverged_joint",
        "message",
        "verdict",
        "spec_value",
        "spec_reason",
        "engine",
        "compiled",
        *CONDITION_COLUMNS,
    ]
    columns += [f"mass_{i + 1}" for i in range(n_links)]
    for prefix in ("viscous", "coulomb", "viscous_abs", "coulomb_abs"):
        columns += [f"{prefix}_{j + 1}" for j in range(nv)]
    columns.append("payload")
    for prefix in (
        "disturbance_amplitude",
        "disturbance_frequency",
        "disturbance_phase",
        "initial_error",
    ):
        columns += [f"{prefix}_{j + 1}" for j in range(nv)]
    columns += [
        "sensor_seed",
        "position_noise",
        "velocity_noise",
        "inertia_scaling",
        "payload_frame",
    ]
    for name in MODEL_DATA:
        columns += [f"{name}_{j + 1}" for j in range(nv)]
    for metric in ROW_METRICS:
        columns += [f"{metric}_{j + 1}" for j in range(nv)]
    return columns


def one_line(text: str) -> str:
    """``text`` with every run of whitespace (newlines too) made one space.

    At most :data:`MAX_FIELD` characters (a longer text is cut, ending in
    ``...``): what a table cell holds.
    """
    # one row is one line of the CSV: a torn last line is then the only
    # damage a crash can do (see _read_csv)
    line = " ".join(text.split())
    return line if len(line) <= MAX_FIELD else line[: MAX_FIELD - 3] + "..."


#: What each status is: a run's result (ok, diverged) or its failure.
STATUSES = ("ok", "diverged", "failed")


def _typed(column: str, text: str) -> object:
    if column in STR_COLUMNS:
        return text
    if text == "":
        return None
    return int(text) if column in INT_COLUMNS else float(text)


def _kind(column: str) -> str:
    """What a cell of ``column`` holds, for messages."""
    if column in STR_COLUMNS:
        return "text"
    return "a whole number" if column in INT_COLUMNS else "a number"


def _read_csv(path: Path) -> tuple[list[str], list[Row]]:
    """Columns and typed rows of a campaign CSV; a torn last line is dropped."""
    with path.open(newline="") as handle:
        text = handle.read()
    if text and not text.endswith("\n"):
        # written row by row with a newline each: what follows the last one
        # is a write a crash cut short
        text = text[: text.rfind("\n") + 1]
    reader = csv.reader(text.splitlines(keepends=True))
    try:
        columns = next(reader, [])
        lines = list(reader)
    except csv.Error as error:
        raise ConfigurationError(
            f"out: line {reader.line_num} of {str(path)!r} is no campaign row "
            f"({error}; a cell holds at most MAX_FIELD = {MAX_FIELD} characters)"
        ) from None
    rows = []
    for number, values in enumerate(lines, start=2):
        if len(values) != len(columns):
            raise ConfigurationError(
                f"out: line {number} of {str(path)!r} has {len(values)} fields, "
                f"the header {len(columns)}: not a campaign table"
            )
        row: Row = {}
        for column, value in zip(columns, values, strict=True):
            try:
                row[column] = _typed(column, value)
            except ValueError:
                raise ConfigurationError(
                    f"out: line {number} of {str(path)!r}: column {column!r} holds "
                    f"{value!r}, not {_kind(column)}"
                ) from None
        rows.append(row)
    return columns, rows


def _arrow_schema(columns: Sequence[str]) -> Any:
    import pyarrow as pa

    def kind(column: str) -> Any:
        if column in STR_COLUMNS:
            return pa.string()
        return pa.int64() if column in INT_COLUMNS else pa.float64()

    return pa.schema([(c, kind(c)) for c in columns])


def _read_parquet(path: Path) -> tuple[list[str], list[Row]]:
    """Columns and rows of a campaign Parquet file, its column types checked."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    for field in table.schema:
        kind = field.type
        if pa.types.is_null(kind):  # every cell empty
            continue
        if field.name in STR_COLUMNS:
            fits = pa.types.is_string(kind) or pa.types.is_large_string(kind)
        elif field.name in INT_COLUMNS:
            fits = pa.types.is_integer(kind)
        else:
            fits = pa.types.is_floating(kind) or pa.types.is_integer(kind)
        if not fits:
            raise ConfigurationError(
                f"out: {str(path)!r}: column {field.name!r} is of type {kind}, "
                f"not {_kind(field.name)}"
            )
    return list(table.column_names), table.to_pylist()


def table_shape(columns: Sequence[str]) -> tuple[int, int]:
    """The (nv, n_links) a campaign table's columns are numbered for.

    nv is the most joints any per-joint family numbers (``viscous_j``,
    ``iae_j``, ...), so that a table lacking a whole family still counts
    its joints; n_links is the number of ``mass_i`` columns.
    """
    families = ("viscous", "coulomb", "initial_error", *ROW_METRICS)
    nv = max(
        sum(1 for c in columns if re.fullmatch(rf"{family}_\d+", c))
        for family in families
    )
    return nv, sum(1 for c in columns if re.fullmatch(r"mass_\d+", c))


def check_table(
    path: str | Path,
    columns: Sequence[str],
    rows: Sequence[Row],
    nv: int,
    n_links: int,
    option: str = "path",
) -> None:
    """Refuse a table a campaign result cannot be read from, naming what is wrong.

    Args:
        path: Where the table was read (for the message).
        columns: Its columns.
        rows: Its typed rows (:func:`read_table`).
        nv: Degrees of freedom.
        n_links: Links.
        option: The argument the message blames (``out`` for a resume).

    Raises:
        ConfigurationError: If a column of :func:`campaign_columns` is
            missing, or a row has no whole-number ``draw`` >= 0, no
            ``controller``, a ``status`` not in :data:`STATUSES`, is ok with
            a metric missing or not a number, or has a cell longer than
            :data:`MAX_FIELD`; the message names the file, the column and
            the row.
    """
    missing = [c for c in campaign_columns(nv, n_links) if c not in columns]
    if missing:
        raise ConfigurationError(
            f"{option}: {str(path)!r} is not a campaign table of {nv} joints and "
            f"{n_links} links: it lacks the column(s) {missing}"
        )
    metrics = [f"{m}_{j + 1}" for m in ROW_METRICS for j in range(nv)]
    for number, row in enumerate(rows, start=1):
        where = f"{option}: {str(path)!r}, row {number}"
        long = [c for c, v in row.items() if isinstance(v, str) and len(v) > MAX_FIELD]
        if long:
            raise ConfigurationError(
                f"{where}: column {long[0]!r} holds {len(str(row[long[0]]))} "
                f"characters, more than a cell holds (MAX_FIELD = {MAX_FIELD})"
            )
        draw = row["draw"]
        if not isinstance(draw, int) or isinstance(draw, bool) or draw < 0:
            raise ConfigurationError(f"{where}: column 'draw' holds {draw!r}")
        if not row["controller"]:
            raise ConfigurationError(f"{where}: column 'controller' is empty")
        if row["status"] not in STATUSES:
            raise ConfigurationError(
                f"{where}: column 'status' holds {row['status']!r}, not one of "
                f"{STATUSES}"
            )
        if row["status"] != "ok":
            continue
        for column in metrics:
            value = row[column]
            if value is None:
                raise ConfigurationError(
                    f"{where}: an ok run with no value in column {column!r}"
                )
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigurationError(
                    f"{where}: an ok run with {value!r} in column {column!r}, "
                    "not a number"
                )


def read_table(path: str | Path) -> tuple[list[str], list[Row]]:
    """The columns and typed rows of a campaign table, as stored.

    Whole-number columns (:data:`INT_COLUMNS`) are ints, text columns
    (:data:`STR_COLUMNS`) str, the others floats; an empty cell is None. A
    torn last line of a CSV (a crash in the middle of an append) is dropped.

    Args:
        path: A ``.csv`` or ``.parquet`` table.

    Returns:
        The column names in order, and the rows.

    Raises:
        ConfigurationError: If ``path`` has another suffix, is not a table
            of its suffix's format, has a malformed row, or (Parquet)
            pyarrow is missing.
        OSError: If it cannot be read.
    """
    source = Path(path)
    if source.suffix.lower() not in FORMATS:
        raise ConfigurationError(
            f"path: {str(source)!r} must end in one of {FORMATS}, got {source.suffix!r}"
        )
    if source.suffix.lower() == ".parquet":
        require("pyarrow", "data", "reading a .parquet table")
        import pyarrow as pa

        try:
            return _read_parquet(source)
        except pa.ArrowInvalid as error:
            raise ConfigurationError(
                f"path: {str(source)!r} is not a Parquet table: {error}"
            ) from error
    try:
        return _read_csv(source)
    except UnicodeDecodeError as error:
        raise ConfigurationError(
            f"path: {str(source)!r} is not a CSV text table ({error.reason} at "
            f"byte {error.start})"
        ) from error


class TableFile:
    """A campaign's output: an append log while it runs, a sorted table after.

    Rows are appended to the sidecar ``<name>.partial.csv`` (e.g.
    ``mc.csv.partial.csv``, ``mc.parquet.partial.csv``) as draws finish; the
    output itself is not touched until the end, when the sorted table
    replaces it atomically and the sidecar is removed. An existing output
    therefore survives an overwriting campaign that stops before its first
    draw, and a crash (``kill -9``) leaves the output as it was beside the
    sidecar that :meth:`read` continues from.

    Args:
        path: The output, ``.csv`` or ``.parquet``.
        columns: Its columns (:func:`campaign_columns`).
    """

    def __init__(self, path: Path, columns: list[str]) -> None:
        self.path = path
        self.columns = columns
        self.parquet = path.suffix.lower() == ".parquet"
        self.log = path.with_name(path.name + ".partial.csv")
        self.lock = path.with_name(path.name + ".lock")
        self._handle: Any = None
        self._writer: Any = None
        self._lock: Any = None

    def hold(self) -> None:
        """Take the output's lock (``<name>.lock``) until :meth:`finish`.

        Raises:
            ConfigurationError: If another campaign holds it: the table is
                being written, and neither overwriting nor resuming it may
                start.
        """
        while self._lock is None:
            handle = self.lock.open("a")
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.close()
                raise ConfigurationError(
                    f"out: {str(self.path)!r} is being written by another "
                    f"campaign, which holds {str(self.lock)!r}; wait until it "
                    "ends before overwriting or resuming it"
                ) from None
            # the holder before removes the file as it lets go: a lock taken
            # on a removed file guards nothing, take the new one's
            if _same_file(self.lock, handle.fileno()):
                self._lock = handle
            else:
                handle.close()

    def release(self) -> None:
        """Let go of the lock (and remove its file), if held."""
        if self._lock is not None:
            self.lock.unlink(missing_ok=True)
            self._lock.close()
            self._lock = None

    def exists(self) -> bool:
        """Whether the table or its log is on disk."""
        return self.path.exists() or self.log.exists()

    def read(self) -> list[Row]:
        """Rows already on disk (final table, then log), checked against columns.

        Raises:
            ConfigurationError: If a file is of another table format or has
                other columns (another robot, or a table written before
                tables recorded their conditions), or a row is malformed or
                no result (:func:`check_table`).
        """
        found = []
        if self.path.exists():
            read = _read_parquet if self.parquet else _read_csv
            found.append((self.path, read(self.path)))
        if self.log.exists():
            found.append((self.log, _read_csv(self.log)))
        rows: list[Row] = []
        nv, n_links = table_shape(self.columns)
        for source, (columns, stored) in found:
            formats = {r.get("table_format") for r in stored} - {TABLE_FORMAT}
            if "table_format" in columns and formats:
                raise ConfigurationError(
                    f"out: {str(source)!r} is a campaign table of format "
                    f"{sorted(formats, key=str)[0]!r}, this version writes format "
                    f"{TABLE_FORMAT} (it records more of the conditions) and does "
                    "not continue another; pass overwrite=True (--overwrite) or "
                    "write to a new file"
                )
            if columns != self.columns:
                raise ConfigurationError(_other_columns(source, columns, self.columns))
            check_table(source, columns, stored, nv, n_links, "out")
            rows += stored
        return rows

    def start(self, rows: Sequence[Row]) -> None:
        """Begin the log with ``rows`` (atomically), then append to it."""
        with atomic_write(self.log, "w") as handle:
            self._csv(handle).writeheader()
            self._csv(handle).writerows(rows)
        self._handle = self.log.open("a", newline="")
        self._writer = self._csv(self._handle)

    def append(self, rows: Sequence[Row]) -> None:
        """Add one draw's rows and push them to the disk.

        Raises:
            OutputFull: If the disk is full or a size limit is reached; the
                rows appended before are kept, for resuming.
        """
        try:
            self._writer.writerows(rows)
            self._handle.flush()
            os.fsync(self._handle.fileno())
        except OSError as error:
            if error.errno not in FULL_ERRORS:
                raise
            raise OutputFull(
                f"out: cannot append to {str(self.log)!r}: {error.strerror}; "
                f"{self._kept()}",
                str(self.log),
            ) from error

    def _kept(self) -> str:
        return (
            f"the rows of the draws finished before are kept in {str(self.log)!r}: "
            "make room, then resume=True (--resume) continues"
        )

    def finish(self, rows: Sequence[Row]) -> None:
        """Replace the output by the sorted table ``rows``, then drop the log.

        With no rows (a campaign stopped before its first draw), the output
        is left as it was: an overwriting campaign that produced nothing
        must not have destroyed the table it was to replace. The lock is
        let go in any case.

        Raises:
            OutputFull: If the disk is full or a size limit is reached; the
                output is as it was and the log keeps the rows, for resuming.
        """
        try:
            self.close()
            if rows and self.parquet:
                import pyarrow as pa
                import pyarrow.parquet as pq

                schema = _arrow_schema(self.columns)
                table = pa.Table.from_pylist(list(rows), schema=schema)
                with atomic_write(self.path, "wb") as handle:
                    pq.write_table(table, handle)
            elif rows:
                with atomic_write(self.path, "w") as handle:
                    writer = self._csv(handle)
                    writer.writeheader()
                    writer.writerows(rows)
        except OutputFull as error:
            raise OutputFull(f"out: {error}; {self._kept()}", error.path) from error
        except ConfigurationError as error:  # e.g. a FIFO with no reader
            raise ConfigurationError(f"out: {error}; {self._kept()}") from error
        finally:
            self.release()
        self.log.unlink(missing_ok=True)

    def close(self) -> None:
        """Close the log (the rows appended so far stay on disk)."""
        if self._handle is not None:
            handle, self._handle = self._handle, None
            try:
                handle.close()
            except OSError as error:
                # the rows an append could not write are lost (a torn last
                # line at most, which reading drops); the file is closed
                if error.errno not in FULL_ERRORS:
                    raise

    def _csv(self, handle: Any) -> csv.DictWriter:
        return csv.DictWriter(handle, self.columns, lineterminator="\n")


def _other_columns(
    source: Path, columns: Sequence[str], expected: Sequence[str]
) -> str:
    """Why a stored table with ``columns`` cannot be continued."""
    missing = [c for c in expected if c not in columns]
    extra = [c for c in columns if c not in expected]
    if missing and not extra and set(missing) <= set(CONDITION_COLUMNS):
        return (
            f"out: {str(source)!r} does not record the conditions it was run "
            f"under (no {missing} columns: written by an older robust_ctrl), so "
            "it cannot be checked against this study; pass overwrite=True "
            "(--overwrite) to replace it"
        )
    if {"draw", "controller"} <= set(columns) and "table_format" not in columns:
        return (
            f"out: {str(source)!r} is a campaign table of an older layout (before "
            f"table format {TABLE_FORMAT}), which this version does not continue; "
            "pass overwrite=True (--overwrite) or write to a new file"
        )
    return (
        f"out: {str(source)!r} has not this campaign's columns "
        f"(missing {missing}, unexpected {extra}): another robot or "
        "version wrote it; pass overwrite=True (--overwrite) to replace it"
    )


def open_output(
    out: str | Path, columns: list[str], overwrite: bool, resume: bool
) -> TableFile:
    """Check a campaign's output before any run (format, extras, path, file).

    Args:
        out: The table to write, ``.csv`` or ``.parquet``.
        columns: Its columns (:func:`campaign_columns`).
        overwrite: Whether an existing table may be replaced.
        resume: Whether an existing table is to be continued.

    Returns:
        The output, its lock held (see :meth:`TableFile.hold`), not yet
        started (see :meth:`TableFile.start`).

    Raises:
        ConfigurationError: If ``out`` has another suffix, needs a missing
            pyarrow, cannot be written, is being written by another
            campaign, or exists without ``overwrite`` or ``resume``; or if
            both are passed.
    """
    path = Path(out)
    if path.suffix.lower() not in FORMATS:
        raise ConfigurationError(
            f"out: {str(path)!r} must end in one of {FORMATS}, got {path.suffix!r}"
        )
    if path.suffix.lower() == ".parquet":
        require("pyarrow", "data", "out: a .parquet table")
    check_output_file(path, "out")
    table = TableFile(path, columns)
    if overwrite and resume:
        raise ConfigurationError("out: pass overwrite=True or resume=True, not both")
    table.hold()
    if table.exists() and not (overwrite or resume):
        table.release()
        found = [str(p) for p in (table.path, table.log) if p.exists()]
        raise ConfigurationError(
            f"out: {' and '.join(map(repr, found))} "
            f"{'exists' if len(found) == 1 else 'exist'}; pass overwrite=True "
            "(--overwrite) or resume=True (--resume)"
        )
    return table


def _same_file(path: Path, fd: int) -> bool:
    """Whether ``path`` still names the file open as ``fd``."""
    try:
        return os.stat(path).st_ino == os.fstat(fd).st_ino
    except FileNotFoundError:
        return False


def stored_conditions_differ(
    path: Path, row: Row, conditions: Mapping[str, object]
) -> str | None:
    """Why a stored row was run under other ``conditions``; None if it was not.

    Args:
        path: The table it was read from (for the message).
        row: The stored row.
        conditions: This study's :data:`CONDITION_COLUMNS` for its controller.
    """
    for column, value in conditions.items():
        if row[column] != value:
            return (
                f"out: {str(path)!r} was run under other conditions: its "
                f"{row['controller']} rows have {column} = {row[column]!r}, this "
                f"study {value!r}; resume with the same study, or pass "
                "overwrite=True (--overwrite)"
            )
    return None


def finished_rows(
    table: TableFile,
    parameters: Sequence[Row],
    conditions: Mapping[str, Row],
    controllers: Sequence[str],
) -> list[Row]:
    """Rows of the draws ``table`` already holds for every controller.

    Args:
        table: The output of the campaign being resumed.
        parameters: Each draw's drawn parameters, in draw order (the
            campaign's :func:`~robust_ctrl.campaign.draw.draw_parameters`).
        conditions: Per controller key, the :data:`CONDITION_COLUMNS` of
            its rows in this campaign
            (:func:`~robust_ctrl.campaign.draw.study_conditions`).
        controllers: The campaign's controller keys, in order.

    Returns:
        The complete draws' rows, sorted by (draw, controller order); the
        last copy of a row wins.

    Raises:
        ConfigurationError: If a stored row's conditions differ from
            ``conditions`` (another duration, period, step, integrator,
            Coulomb sign, delay, divergence speed or gains: named, with
            both values), a stored draw's parameters differ from
            ``parameters`` (another seed or distribution), or the table
            holds a draw or controller this campaign does not have.
    """
    by_draw: dict[int, dict[str, Row]] = {}
    for row in table.read():
        index = row["draw"]
        if not isinstance(index, int) or not 0 <= index < len(parameters):
            raise ConfigurationError(
                f"out: {str(table.path)!r} holds draw {index!r}, outside this "
                f"campaign's {len(parameters)} runs; pass overwrite=True (--overwrite)"
            )
        if row["controller"] not in controllers:
            raise ConfigurationError(
                f"out: {str(table.path)!r} holds controller {row['controller']!r}, "
                f"not among this campaign's {list(controllers)}"
            )
        differ = stored_conditions_differ(
            table.path, row, conditions[str(row["controller"])]
        )
        if differ is not None:
            raise ConfigurationError(differ)
        for column, value in parameters[index].items():
            if row[column] != value:
                raise ConfigurationError(
                    f"out: {str(table.path)!r} was drawn differently: draw {index} "
                    f"has {column} = {row[column]!r}, this seed and distribution "
                    f"give {value!r}; resume with the same seed and distribution, "
                    "or pass overwrite=True (--overwrite)"
                )
        # the last copy wins: a rerun draw follows the one it replaces
        by_draw.setdefault(index, {})[str(row["controller"])] = row
    return [
        by_draw[index][name]
        for index in sorted(by_draw)
        if len(by_draw[index]) == len(controllers)
        for name in controllers
    ]
