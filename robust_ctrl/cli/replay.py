"""``--replay FILE.html``: a command's runs as a standalone 3D replay.

Shared by ``track``, ``robustness`` and ``benchmark``: the file is checked
before any run (as every output is), written after them, and plays offline
(meshcat's viewer script and the scene are inlined; nothing is fetched).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TextIO

from robust_ctrl.cli.arguments import path
from robust_ctrl.cli.output_files import check_output, writing
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.registry import label
from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.errors import ConfigurationError, RobustCtrlWarning, RunFailed
from robust_ctrl.model.robot_model import RobotModel

#: What ``--replay`` may end in.
REPLAY_SUFFIXES = (".html", ".htm")
#: Samples a re-run for a replay keeps, about (see :func:`recorded_runs`).
REPLAY_SAMPLES = 3000


def magnification(text: str) -> float:
    """``--replay-magnify``: a finite number >= 1."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 1.0:
        raise argparse.ArgumentTypeError(
            f"expected a number >= 1 (1 draws the error as it is), got {text!r}"
        )
    return value


def add_replay(group: argparse._ArgumentGroup, what: str) -> None:
    """Add ``--replay`` and ``--replay-magnify`` to an outputs group.

    Args:
        group: The command's outputs group.
        what: What the replay shows, for the help (e.g. "each law's run").
    """
    group.add_argument(
        "--replay",
        type=path,
        metavar="HTML",
        help=f"also write a 3D replay of {what} to this .html file: one page "
        "that plays offline in a browser (arms, reference ghosts, the tool's "
        "desired and actual paths, a legend); its folder is made if missing "
        "(default: none)",
    )
    group.add_argument(
        "--replay-magnify",
        type=magnification,
        default=1.0,
        metavar="M",
        help="in the replay, draw the tool's actual path at desired + M "
        "(actual - desired), so that a small error shows; >= 1 (default "
        "%(default)g: as it is)",
    )


def check_replay(args: argparse.Namespace) -> Path | None:
    """``--replay``, checked before the runs.

    Returns:
        The file, or None when ``--replay`` is not given.

    Raises:
        ConfigurationError: If it is no .html file or cannot be written (its
            missing folders are made when it is written).
    """
    replay: Path | None = args.replay
    if replay is None:
        return None
    if replay.suffix.lower() not in REPLAY_SUFFIXES:
        raise ConfigurationError(
            f"--replay: {str(replay)!r} must end in .html, got "
            f"{replay.suffix or 'no suffix'!r}"
        )
    check_output(replay, "--replay")
    return replay


def write_replay(
    args: argparse.Namespace,
    robot: RobotModel,
    logs: Mapping[str, SimulationLog],
    report: TextIO,
    title: str | None = None,
    spacing: float | None = None,
) -> None:
    """Write the replay of ``logs`` to ``--replay`` and say so on ``report``.

    Args:
        args: The command's arguments (``replay``, ``replay_magnify``).
        robot: The robot of every log (its nominal model).
        logs: Label shown in the replay -> a run recorded in full; runs that
            ended early are cut to the shortest.
        report: Where the "wrote" line goes.
        title: The legend's first line; None: the robot and the duration.
        spacing: Distance between the arms, m; None: from the arm's reach.

    Raises:
        ConfigurationError: If the file cannot be written, naming --replay.
    """
    with warnings.catch_warnings():
        # meshcat 0.3.2 imports pyzmq's deprecated event loop; meshcat,
        # Pillow and the server's code load only when a replay is asked for
        warnings.filterwarnings(
            "ignore", "zmq.eventloop.ioloop is deprecated", DeprecationWarning
        )
        from robust_ctrl.visualization.meshcat import save_replay

    shortest = min(log.t.shape[0] for log in logs.values())
    cut = {label: log.truncated(shortest) for label, log in logs.items()}
    with writing("--replay", args.replay):
        written = save_replay(
            args.replay,
            robot,
            cut,
            option="--replay",
            magnification=args.replay_magnify,
            title=title,
            spacing=spacing,
        )
    print(f"wrote {written}", file=report)


def recorded_runs(
    problem: TrackingProblem, names: Sequence[str], report: TextIO
) -> dict[str, SimulationLog]:
    """The laws ``names`` run again on ``problem``, recorded for a replay.

    A command whose runs kept metrics only runs its laws once more, every
    ``k``-th control instant kept (about :data:`REPLAY_SAMPLES` in all: the
    replay's 30 frames per second and its trails need no more), their
    warnings silenced (the command's own runs gave them). A run that failed
    is left out, and ``report`` says so.

    Returns:
        The law's display name -> its log.
    """
    steps = problem.duration / problem.control_period
    every = max(1, int(steps // REPLAY_SAMPLES))
    logs: dict[str, SimulationLog] = {}
    with warnings.catch_warnings():
        # the command's own runs of these laws said it already, if at all
        warnings.simplefilter("ignore", RobustCtrlWarning)
        outcomes = problem.run_many(list(names), record="full", record_every=every)
    for name, outcome in zip(names, outcomes, strict=True):
        if isinstance(outcome, RunFailed):
            print(
                f"replay: {name} left out (its run ended at t = {outcome.time:.4g} s)",
                file=report,
            )
        elif isinstance(outcome, SimulationLog):  # record="full"
            logs[label(name)] = outcome
    return logs


def worst_member_runs(
    problem: TrackingProblem, law: str, worst: TrackingProblem, report: TextIO
) -> dict[str, SimulationLog]:
    """``law`` on the nominal arm and on the worst member found, for a replay.

    Args:
        problem: The study's problem (its nominal model is the arm at the
            box's centre, alpha = 0).
        law: The law whose worst case is shown.
        worst: The worst member's problem (``WorstCase.problem``).
        report: Where a left-out run is said.

    Returns:
        "<law>, nominal arm" and "<law>, worst member" -> their logs (those
        whose run did not fail).
    """
    nominal = recorded_runs(
        dataclasses.replace(problem, true=problem.nominal, disturbance=None),
        [law],
        report,
    )
    member = recorded_runs(worst, [law], report)
    return {
        **{f"{name}, nominal arm": log for name, log in nominal.items()},
        **{f"{name}, worst member": log for name, log in member.items()},
    }
