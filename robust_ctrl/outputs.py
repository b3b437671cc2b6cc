"""Outputs and optional dependencies, checked before the work they follow.

A command that would write a file, or needs an extra, checks it first, so
that a bad path or a missing package fails in a second, not after minutes of
simulation, and never truncates a file that already exists.
"""

from __future__ import annotations

import errno
import importlib
import importlib.util
import os
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

from robust_ctrl.errors import ConfigurationError, OutputFull


def check_output_file(path: str | Path, option: str) -> Path:
    """Check that ``path`` can be written, without creating or touching it.

    A symbolic link is checked as its target (what :func:`atomic_write`
    writes); a FIFO or a device only for being writable.

    Args:
        path: The file to be written later.
        option: Name shown in the error (e.g. ``"--json"``).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        ConfigurationError: If ``path`` is a folder, its folder is missing,
            or the folder (or an existing file) is not writable.
    """
    given = Path(path)
    target = _target(given)
    if target.is_dir():
        raise ConfigurationError(f"{option}: {str(given)!r} is a folder, not a file")
    folder = target.parent
    if not folder.is_dir():
        raise ConfigurationError(f"{option}: folder {str(folder)!r} does not exist")
    info = _stat(target)
    if info is not None and not os.access(target, os.W_OK):
        raise ConfigurationError(f"{option}: {str(given)!r} is not writable")
    if info is not None and not stat.S_ISREG(info.st_mode):
        # a FIFO or a device is written in place (see atomic_write): no
        # sibling is made, so the folder need not be writable
        return given
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".robust_ctrl-check-"):
            pass
    except OSError as error:
        raise ConfigurationError(
            f"{option}: cannot write in {str(folder)!r}: {error.strerror}"
        ) from error
    return target


def check_output_folder(path: str | Path, option: str) -> Path:
    """Create ``path`` (and its parents) if needed and check it is writable.

    Raises:
        ConfigurationError: If it cannot be created or written in.
    """
    target = Path(path)
    try:
        target.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=target, prefix=".robust_ctrl-check-"):
            pass
    except OSError as error:
        raise ConfigurationError(
            f"{option}: cannot write in {str(target)!r}: {error.strerror}"
        ) from error
    return target


def require(module: str, extra: str, needed_by: str) -> None:
    """Check that an optional dependency can be imported, naming its extra.

    Args:
        module: Importable name (e.g. ``"matplotlib"``).
        extra: The project's extra that installs it (e.g. ``"plots"``).
        needed_by: What needs it (e.g. ``"--plot"``).

    Raises:
        ConfigurationError: If ``module`` is not installed.
    """
    if importlib.util.find_spec(module) is None:
        raise ConfigurationError(
            f"{needed_by} needs {module}: pip install 'robust_ctrl[{extra}]'"
        )


@contextmanager
def atomic_write(path: str | Path, mode: str = "w") -> Iterator[IO]:
    """Write ``path`` whole or not at all, never replacing what is not a file.

    The one writer of every file the toolkit writes:

    * a regular file (or a new one) is written to a temporary sibling, synced
      and renamed onto it: a failure leaves it as it was. It gets the
      permission bits of the file it replaces (setuid, setgid and sticky
      dropped) or, new, the umask's;
    * a symbolic link is kept: its target is written that way;
    * a FIFO or a device is opened without blocking and written in place;
      a FIFO no one reads is refused;
    * anything else (a folder, a socket) is refused.

    Args:
        path: Final file.
        mode: ``"w"`` (text) or ``"wb"``.

    Raises:
        ConfigurationError: If ``path`` is a folder, a socket or a FIFO with
            no reader, or its folder cannot be written in.
        OutputFull: If the disk is full or a file-size limit is reached
            (ENOSPC, EDQUOT, EFBIG); the message names the path and what was
            kept.
    """
    shown = str(path)
    target = _target(Path(path))
    info = _stat(target)
    in_place = info is not None and not stat.S_ISREG(info.st_mode)
    writer = (
        _written_in_place(target, info, mode, shown)
        if info is not None and in_place
        else _replaced(target, info, mode, shown)
    )
    try:
        with writer as handle:
            yield handle
    except OSError as error:
        if error.errno not in FULL_ERRORS:
            raise
        if in_place:
            kept = "it got only what was written before the error"
        elif info is None:
            kept = "nothing was left there"
        else:
            kept = "the file there was kept as it was"
        raise OutputFull(
            f"cannot write {shown!r}: {error.strerror}; {kept}", shown
        ) from error


#: The errors of a disk or quota that is full, or a file-size limit.
FULL_ERRORS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})
#: Longest file name given a temporary sibling named after it, in bytes
#: (names are at most 255 bytes; the sibling adds a dot and 8 random letters).
_LONGEST_NAMED_SIBLING = 200


def _target(path: Path) -> Path:
    """The file that writing ``path`` writes: a symbolic link's final target."""
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def _stat(target: Path) -> os.stat_result | None:
    try:
        return target.stat()
    except FileNotFoundError:
        return None


@contextmanager
def _replaced(
    target: Path, info: os.stat_result | None, mode: str, shown: str
) -> Iterator[IO]:
    """Write a temporary sibling of ``target``, renamed onto it on success."""
    prefix = (
        f".{target.name}."
        if len(os.fsencode(target.name)) <= _LONGEST_NAMED_SIBLING
        else ".robust_ctrl-"
    )
    try:
        handle = tempfile.NamedTemporaryFile(
            mode, dir=target.parent, prefix=prefix, delete=False
        )
    except OSError as error:
        if error.errno in FULL_ERRORS:
            raise
        raise ConfigurationError(
            f"cannot write {shown!r}: cannot write in {str(target.parent)!r}: "
            f"{error.strerror}"
        ) from error
    try:
        with handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        # a temporary file is private (0600); the output gets the permissions
        # of the file it replaces, never its setuid / setgid / sticky bits
        os.chmod(handle.name, _mode_for(info))
        os.replace(handle.name, target)
    except BaseException:
        Path(handle.name).unlink(missing_ok=True)
        raise


@contextmanager
def _written_in_place(
    target: Path, info: os.stat_result, mode: str, shown: str
) -> Iterator[IO]:
    """Write a FIFO or a device where it is; refuse anything else."""
    if stat.S_ISDIR(info.st_mode):
        raise ConfigurationError(f"{shown!r} is a folder, not a file")
    if not (
        stat.S_ISFIFO(info.st_mode)
        or stat.S_ISCHR(info.st_mode)
        or stat.S_ISBLK(info.st_mode)
    ):
        raise ConfigurationError(
            f"{shown!r} is neither a file, a FIFO nor a device: not written"
        )
    try:
        # without O_NONBLOCK, opening a FIFO no one reads would hang
        fd = os.open(target, os.O_WRONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as error:
        if error.errno == errno.ENXIO and stat.S_ISFIFO(info.st_mode):
            raise ConfigurationError(
                f"{shown!r} is a FIFO that no process reads: nothing was "
                "written (start its reader first)"
            ) from error
        raise
    # once open, writes wait for a slow reader rather than fail
    os.set_blocking(fd, True)
    with os.fdopen(fd, mode) as handle:
        yield handle


def _mode_for(info: os.stat_result | None) -> int:
    if info is not None:
        return info.st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask
