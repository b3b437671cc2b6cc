"""The commands' output files, checked before the runs and written after.

An output that cannot be written is refused before anything runs, naming its
option; ``--json -`` is standard output, the human report then going to
standard error. An output's missing folders are made when it is written
(``--json out/track.json`` makes ``out/``), once checked that they can be.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TextIO

from robust_ctrl.errors import ConfigurationError, OutputFull
from robust_ctrl.outputs import atomic_write, check_output_file, require


def _to_stdout(json_path: Path | None) -> bool:
    return json_path is not None and str(json_path) == "-"


def check_json(json_path: Path | None) -> None:
    """``--json``, checked before the runs (``-`` is standard output).

    Raises:
        ConfigurationError: If the file cannot be written.
    """
    if json_path is not None and not _to_stdout(json_path):
        check_output(json_path, "--json")


def check_output(path: Path, option: str) -> None:
    """Check that ``path`` can be written, its missing folders made; make nothing.

    :func:`writing` makes the folders when the output is written.

    Args:
        path: The file to be written later.
        option: The option that gave it, for the message.

    Raises:
        ConfigurationError: Naming ``option``, if the file cannot be written
            or its folder cannot be made.
    """
    folder = Path(os.path.realpath(path)).parent if path.is_symlink() else path.parent
    if folder.is_dir():
        check_output_file(path, option)
    else:
        check_new_folder(folder, option)


def report_stream(json_path: Path | None) -> TextIO:
    """Where the human report goes: stderr when the JSON takes stdout."""
    return sys.stderr if _to_stdout(json_path) else sys.stdout


def write_json(json_path: Path, data: object) -> None:
    """``data`` as JSON to ``--json``: a file, or standard output for ``-``."""
    if _to_stdout(json_path):
        json.dump(data, sys.stdout, indent=2)
        print()
        return
    with writing("--json", json_path), atomic_write(json_path) as handle:
        json.dump(data, handle, indent=2)


@contextmanager
def writing(option: str, path: Path) -> Iterator[None]:
    """Make the output's missing folders; turn an error into one naming its option.

    Args:
        option: The option that gave the output.
        path: The output (a file, or the folder a command fills).

    Raises:
        OutputFull: If the disk filled, naming ``option``.
        ConfigurationError: On any other failure to write, naming ``option``.
    """
    make_folder_of(path, option)
    try:
        yield
    except OutputFull as error:
        raise OutputFull(f"{option}: {error}", error.path) from error
    except ConfigurationError as error:
        raise ConfigurationError(f"{option}: {error}") from error
    except OSError as error:
        raise ConfigurationError(
            f"{option}: cannot write {str(path)!r}: {error.strerror or error}"
        ) from error


def make_folder_of(path: Path, option: str) -> None:
    """Make the missing folders of an output, once it is about to be written.

    Args:
        path: The output (a file, or the folder a command fills).
        option: The option that gave it, for the message.

    Raises:
        ConfigurationError: Naming ``option``, if a folder cannot be made.
    """
    folder = path.absolute().parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ConfigurationError(
            f"{option}: cannot create {str(folder)!r}: {error.strerror or error}"
        ) from error


def _same_file(first: Path, second: Path) -> bool:
    """Whether two paths name one file (through links, once they exist)."""
    if first.exists() and second.exists():
        return os.path.samefile(first, second)
    return first.resolve() == second.resolve()


def distinct_outputs(outputs: Sequence[tuple[str, Path | None]]) -> None:
    """Refuse two outputs of one command that are the same file or folder.

    Args:
        outputs: Each output's option and path (None: not given).

    Raises:
        ConfigurationError: Naming the later of two options on one path.
    """
    given = [(option, path) for option, path in outputs if path is not None]
    for i, (option, target) in enumerate(given):
        for other, earlier in given[:i]:
            if _same_file(target, earlier):
                raise ConfigurationError(
                    f"{option}: {str(target)!r} is also {other}'s output; give "
                    "each output its own path"
                )


def check_new_folder(folder: Path, option: str) -> None:
    """Check that ``folder`` is, or can be made, a writable folder; make nothing.

    :func:`~robust_ctrl.outputs.check_output_folder` creates it, once the
    command has succeeded.

    Raises:
        ConfigurationError: Naming ``option``, if it cannot be.
    """
    if folder.exists():
        if not folder.is_dir():
            raise ConfigurationError(
                f"{option}: {str(folder)!r} is a file, not a folder"
            )
        _probe(folder, option, f"cannot write in {str(folder)!r}")
        return
    ancestor = folder.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ConfigurationError(
            f"{option}: cannot create {str(folder)!r}: {str(ancestor)!r} is a "
            "file, not a folder"
        )
    _probe(ancestor, option, f"cannot create {str(folder)!r} in {str(ancestor)!r}")


def _probe(folder: Path, option: str, refusal: str) -> None:
    """Make and remove a folder in ``folder``, or refuse with ``refusal``.

    A probe, not ``os.access``: root passes every permission check, and
    /proc or a read-only mount refuses only the real thing.
    """
    try:
        os.rmdir(tempfile.mkdtemp(dir=folder, prefix=".robust_ctrl-check-"))
    except OSError as error:
        raise ConfigurationError(f"{option}: {refusal}: {error.strerror}") from error


def png_output(args: argparse.Namespace) -> Path | None:
    """``--plot``, checked: a .png that is written, never replaced silently.

    Returns:
        The file, or None when ``--plot`` is not given.

    Raises:
        ConfigurationError: If it is no .png, cannot be written, exists
            without ``--overwrite``, or matplotlib is missing.
    """
    plot: Path | None = args.plot
    if plot is None:
        return None
    if plot.suffix.lower() != ".png":
        raise ConfigurationError(
            f"--plot: {str(plot)!r} must end in .png, got "
            f"{plot.suffix or 'no suffix'!r}"
        )
    require("matplotlib", "plots", "--plot")
    check_output(plot, "--plot")
    if plot.exists() and not args.overwrite:
        raise ConfigurationError(
            f"--plot: {str(plot)!r} exists; pass --overwrite to replace it"
        )
    return plot
