"""Command line: ``robust-ctrl design | track | benchmark | readings | ...``.

The commands: design, track, benchmark, readings, montecarlo, robustness,
urdf, each in its own module (its options and its run). ``design``,
``track``, ``montecarlo`` and ``robustness`` take one set of robot options
(``--robot NAME|PATH.urdf`` and what loads it, the declared reference: a
joint sinusoid ``--reference`` or a frame's path ``--path``) and the
friction either relative (``--friction``) or absolute (``--viscous``,
``--coulomb``): with ``--robot`` the laws are designed for that arm as
:meth:`TrackingProblem.for_robot` does; without it, ``montecarlo`` and
``robustness`` stay the paper's scenario (Section 6's gains).

Every expected error (an option out of range, an output that cannot be
written, a missing extra, an unreachable scheduler) is found before the
first simulated step and printed as one line, ``robust-ctrl: error: ...``
naming the option, with exit status 2, as argparse does. Only the toolkit's
own errors (:class:`~robust_ctrl.errors.RobustCtrlError`) and OS errors on
the user's paths are read so; anything else is a bug, shown with its
traceback and a line saying so, exit status 1. Ctrl-C exits with status 130.
The library's advice in those lines is said as the command's options
(``--armature``, not ``RobotModel.with_armature``: :mod:`robust_ctrl.cli.advice`);
a mistyped option, command or choice is answered with the nearest one.
"""

from __future__ import annotations

import argparse
import errno
import importlib.metadata
import os
import re
import sys
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from robust_ctrl.cli import (
    benchmark,
    design,
    montecarlo,
    readings,
    robustness,
    track,
    urdf,
)
from robust_ctrl.cli.advice import Option, in_cli_terms, option_table
from robust_ctrl.cli.exits import (
    EXIT_BROKEN_PIPE,
    EXIT_BUG,
    EXIT_INCOMPLETE,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
)
from robust_ctrl.cli.parsers import PROG, Parser, UsageError, robot_options
from robust_ctrl.closed_loop.problem import DEFAULT_CONTROL_PERIOD
from robust_ctrl.errors import CampaignIncomplete, RobustCtrlError
from robust_ctrl.paper.scenario import PaperScenario

#: The commands that take the robot options.
ROBOT_COMMANDS = ("design", "track", "montecarlo", "robustness")
#: Each command's module (its SUMMARY, DESCRIPTION, build and run), in the
#: order ``--help`` lists them.
_MODULES = {
    "design": design,
    "track": track,
    "benchmark": benchmark,
    "readings": readings,
    "montecarlo": montecarlo,
    "robustness": robustness,
    "urdf": urdf,
}
#: What runs each command: its parsed arguments -> its exit status.
COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    name: module.run for name, module in _MODULES.items()
}
#: Errors of the machine rather than of the toolkit, whatever the path:
#: no space left, a quota, a file-size limit.
_MACHINE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})


def _version() -> str:
    try:
        return importlib.metadata.version("robust_ctrl")
    except importlib.metadata.PackageNotFoundError:
        return "(not installed)"


def build_parser() -> tuple[
    argparse.ArgumentParser, dict[str, argparse.ArgumentParser]
]:
    """The command line, and each command's parser by name.

    Returns:
        The top-level parser and the commands' parsers.
    """
    parser = Parser(
        prog=PROG,
        description="Robust trajectory tracking on Pinocchio: laws designed "
        "for any arm (--robot: an example-robot-data name or a URDF) and "
        "tracked, the paper's benchmark, Monte Carlo campaigns, robustness "
        "margins and worst cases, the SCARA URDF.",
        epilog=f"'{PROG} COMMAND --help' describes each command.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    commands = parser.add_subparsers(
        dest="command", required=True, metavar="COMMAND", parser_class=Parser
    )
    built: dict[str, argparse.ArgumentParser] = {}
    robot = robot_options()
    for name, module in _MODULES.items():
        sub = commands.add_parser(
            name,
            help=module.SUMMARY,
            description=module.DESCRIPTION,
            parents=[robot] if name in ROBOT_COMMANDS else [],
        )
        module.build(sub)
        built[name] = sub
    return parser, built


def top_level_parser() -> argparse.ArgumentParser:
    """The ``robust-ctrl`` parser alone, its commands included.

    The docs' CLI reference is generated from it (sphinx-argparse takes a
    function that returns one parser).

    Returns:
        The top-level parser of :func:`build_parser`.
    """
    return build_parser()[0]


def _one_line(message: str, options: dict[str, Option]) -> str:
    """``message`` on one line, led by the option its first word names.

    ``"scheduler: cannot reach ..."`` becomes ``"--scheduler: cannot reach
    ..."``, ``"duration (1e-06 s) is ..."`` ``"--duration: duration ..."``,
    and the library's advice is said as options (:func:`in_cli_terms`):
    ``"pass overwrite=True (--overwrite)"`` becomes ``"pass --overwrite"``.
    """
    text = in_cli_terms(" ".join(message.split()), options)
    first = re.match(r"(\w+)(:?)", text)
    if first is None or first.group(1) not in options:
        return text
    option = options[first.group(1)].flag
    if first.group(2):
        return option + text[first.end(1) :]
    return f"{option}: {text}"


def _fail(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return EXIT_USAGE


def _shows_warnings(args: argparse.Namespace) -> bool:
    """Whether ``main`` shows the command's warnings itself (robot commands)."""
    return args.command in ("design", "track") or (
        args.command in ROBOT_COMMANDS and args.robot is not None
    )


@contextmanager
def _warnings_after(active: bool, options: dict[str, Option]) -> Iterator[None]:
    """Show the warnings raised inside, once each, as lines on stderr, at the end.

    Only when the command succeeds: a refusal is its one line, not the design
    warnings that led to it (the refusal says the same). Their advice is
    said as the command's ``options`` (:func:`in_cli_terms`).
    """
    if not active:
        yield
        return
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    raised = dict.fromkeys(
        f"{type(w.message).__name__}: {in_cli_terms(str(w.message), options)}"
        for w in caught
    )
    for line in raised:
        print(f"{PROG}: warning: {line}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``robust-ctrl`` console script.

    Args:
        argv: The arguments after the program name; ``sys.argv[1:]`` when None.

    Returns:
        The exit status: 0 on success, 2 on a refused command line or
        configuration (one line on stderr), 1 on a bug (its traceback and a
        line saying it is one), 3 when a campaign's executor lost draws (one
        line; ``--resume`` runs them), 4 when ``track --fail-on-spec`` finds
        a run that fails the spec, 130 after Ctrl-C, 141 when stdout is
        closed early (``| head``).
    """
    parser, commands = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as error:
        return _fail(" ".join(str(error).split()))
    if getattr(args, "control_period", 0.0) is None:
        args.control_period = (
            DEFAULT_CONTROL_PERIOD
            if args.robot is not None
            else PaperScenario().control_period
        )
    options = option_table(commands[args.command])
    try:
        with _warnings_after(_shows_warnings(args), options):
            return COMMANDS[args.command](args)
    except CampaignIncomplete as error:
        print(f"{PROG}: error: {_one_line(str(error), {})}", file=sys.stderr)
        return EXIT_INCOMPLETE
    except KeyboardInterrupt:
        saved = ""
        out = getattr(args, "out", None)
        if args.command in ("montecarlo", "robustness") and out and out.exists():
            saved = f"; the finished draws are in {out} (--resume continues)"
        print(f"{PROG}: interrupted{saved}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except RobustCtrlError as error:
        return _fail(_one_line(str(error), options))
    except BrokenPipeError:
        # the reader left (``| head``): not a bug; stdout is pointed at
        # /dev/null so that the interpreter's own flush at exit stays quiet
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except OSError as error:
        if not _on_user_path(error, args):
            return _bug(error)
        return _fail(_one_line(str(error), options))
    except Exception as error:  # anything else is a bug: shown whole
        return _bug(error)


def _on_user_path(error: OSError, args: argparse.Namespace) -> bool:
    """Whether ``error`` concerns a path the user gave (or the machine's limits).

    A failure on a path the toolkit chose itself (a package's data, a
    cache) is a bug and shown as one.
    """
    if error.errno in _MACHINE_ERRNOS:
        return True
    given = [Path(v).absolute() for v in vars(args).values() if isinstance(v, Path)]
    for name in (error.filename, error.filename2):
        if not isinstance(name, str | bytes | os.PathLike):
            continue
        failed = Path(os.fsdecode(name)).absolute()
        # a temporary sibling of an output, a figure in an output folder
        if any(
            failed == p or p in failed.parents or failed.parent == p.parent
            for p in given
        ):
            return True
    return False


def _bug(error: BaseException) -> int:
    """Show an unexpected error whole: it is a bug, not the user's input."""
    traceback.print_exception(error)
    print(
        f"{PROG}: internal error: {type(error).__name__} is a bug in "
        f"robust_ctrl {_version()}, not a fault of the command line; please "
        "report it to the robust_ctrl maintainers (the project's issue "
        "tracker) with the command and the traceback above",
        file=sys.stderr,
    )
    return EXIT_BUG


if __name__ == "__main__":
    sys.exit(main())
