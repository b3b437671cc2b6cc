"""Outputs and optional dependencies, checked before the work they follow.

A command that would write a file, or needs an extra, checks it first, so
that a bad path or a missing package fails in a second, not after minutes of
simulation, and never truncates a file that already exists.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

from robust_ctrl.errors import ConfigurationError


def check_output_file(path: str | Path, option: str) -> Path:
    """Check that ``path`` can be written, without creating or touching it.

    Args:
        path: The file to be written later.
        option: Name shown in the error (e.g. ``"--json"``).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        ConfigurationError: If ``path`` is a folder, its folder is missing,
            or the folder (or an existing file) is not writable.
    """
    target = Path(path)
    if target.is_dir():
        raise ConfigurationError(f"{option}: {str(target)!r} is a folder, not a file")
    folder = target.parent
    if not folder.is_dir():
        raise ConfigurationError(f"{option}: folder {str(folder)!r} does not exist")
    if target.exists() and not os.access(target, os.W_OK):
        raise ConfigurationError(f"{option}: {str(target)!r} is not writable")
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
    """Write to a temporary file beside ``path``, renamed onto it on success.

    A failure while writing leaves ``path`` as it was; the written file is
    synced to disk before the rename, and keeps the mode of the file it
    replaces (a new one gets the umask's).

    Args:
        path: Final file.
        mode: ``"w"`` (text) or ``"wb"``.
    """
    target = Path(path)
    handle = tempfile.NamedTemporaryFile(
        mode, dir=target.parent, prefix=f".{target.name}.", delete=False
    )
    try:
        with handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        # a temporary file is private (0600); the output gets the mode the
        # file it replaces had, or the one the umask gives a new file
        os.chmod(handle.name, _mode_for(target))
        os.replace(handle.name, target)
    except BaseException:
        Path(handle.name).unlink(missing_ok=True)
        raise


def _mode_for(target: Path) -> int:
    if target.exists():
        return target.stat().st_mode & 0o7777
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask
