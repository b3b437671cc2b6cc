"""Command line: ``robust-ctrl design | track | benchmark | readings | ...``.

The commands: design, track, benchmark, readings, montecarlo, robustness,
urdf. ``design``, ``track``, ``montecarlo`` and ``robustness`` take one set of
robot options (``--robot NAME|PATH.urdf`` and what loads it, the declared
reference: a joint sinusoid ``--reference`` or a frame's path ``--path``)
and the friction either relative (``--friction``) or absolute
(``--viscous``, ``--coulomb``): with ``--robot`` the laws are designed for
that arm as :meth:`TrackingProblem.for_robot` does; without it, ``montecarlo`` and
``robustness`` stay the paper's scenario (Section 6's gains).

Every expected error (an option out of range, an output that cannot be
written, a missing extra, an unreachable scheduler) is found before the
first simulated step and printed as one line, ``robust-ctrl: error: ...``
naming the option, with exit status 2, as argparse does. Only the toolkit's
own errors (:class:`~robust_ctrl.errors.RobustCtrlError`) and OS errors on
the user's paths are read so; anything else is a bug, shown with its
traceback and a line saying so, exit status 1. Ctrl-C exits with status 130.
"""

from __future__ import annotations

import argparse
import errno
import importlib.metadata
import importlib.util
import json
import logging
import math
import os
import re
import sys
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn, TextIO

import numpy as np

from robust_ctrl.campaign_table import TableFile, campaign_columns, one_line
from robust_ctrl.controllers import CONTROLLER_NAMES
from robust_ctrl.controllers.registry import label
from robust_ctrl.design.feasibility import with_proposal
from robust_ctrl.errors import (
    CampaignIncomplete,
    ConfigurationError,
    OutputFull,
    RobustCtrlError,
)
from robust_ctrl.iae_table import (
    figure_files,
    format_report,
    run_benchmark,
    save_figures,
    to_json,
)
from robust_ctrl.model import RobotModel
from robust_ctrl.montecarlo import (
    connect_scheduler,
    parse_scheduler_address,
    run_campaign,
)
from robust_ctrl.options import RunOptions
from robust_ctrl.outputs import (
    atomic_write,
    check_output_file,
    check_output_folder,
    require,
)
from robust_ctrl.paper import PaperScenario
from robust_ctrl.problem import DEFAULT_CONTROL_PERIOD, TrackingProblem
from robust_ctrl.readings import (
    ALL_READINGS,
    format_readings,
    readings_to_json,
    run_readings,
)
from robust_ctrl.reference import (
    Reference,
    TaskSpaceReference,
    default_reference,
    named_poses,
)
from robust_ctrl.robots.scara import load_scara, write_scara_urdf
from robust_ctrl.robustness.study import format_study, run_study, study_to_json
from robust_ctrl.simulation import instants_of
from robust_ctrl.spec import TrackingSpec, key_values, numbers
from robust_ctrl.track import (
    TRUE_ARMS,
    declared_member,
    format_track,
    run_track,
    track_to_json,
)
from robust_ctrl.uncertainty import DEFAULT_FRICTION, UncertaintyDistribution
from robust_ctrl.units import dof_units

PROG = "robust-ctrl"
#: Controllers of a campaign unless told: the paper's three and a baseline.
CAMPAIGN_CONTROLLERS = ("smc_sgn", "pd_smc", "adaptive_additive", "computed_torque")
#: Controllers of a robustness study unless told: SMC with a layer (sgn
#: chatters at any margin), PD-SMC, both adaptive readings, a baseline.
ROBUSTNESS_CONTROLLERS = (
    "smc_sat",
    "pd_smc",
    "adaptive_additive",
    "adaptive_switching",
    "computed_torque",
)
#: Duration of a robustness study's runs unless told, in s: 2 s with the
#: settle time at 1 s, enough to settle at Section 6's gains.
ROBUSTNESS_DURATION = 2.0
#: Largest --budget of a worst-case search.
MAX_BUDGET = 100_000
#: How long to wait for a Dask scheduler unless told, in s.
SCHEDULER_TIMEOUT = 5.0
#: Exit status of a refused command line or configuration (argparse's).
EXIT_USAGE = 2
#: Exit status of a campaign whose every run failed with an error.
EXIT_FAILED = 1
#: Exit status of an error that is a bug (its traceback shown).
EXIT_BUG = 1
#: Exit status of a campaign whose executor lost draws (``--resume`` runs them).
EXIT_INCOMPLETE = 3
#: Exit status after Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130
#: Exit status when stdout's reader has gone (``| head``): 128 + SIGPIPE, as a
#: program the signal stopped.
EXIT_BROKEN_PIPE = 141
#: Largest --duration, in s (11.6 days): a sanity bound, far beyond any
#: study of the paper's 6 s, that keeps every derived count finite.
MAX_DURATION = 1e6
#: Largest switching gain, in N m: a sanity bound (the defaults are 10 and
#: 100 N m) below which the design checks' arithmetic stays finite.
MAX_GAIN = 1e6
#: Largest drawn payload, in kg (the SCARA's links weigh 3 to 15 kg).
MAX_PAYLOAD = 1e3
#: Largest drawn disturbance amplitude, in N m.
MAX_DISTURBANCE = 1e4
#: Largest encoder noise deviation and initial error, in rad: beyond half a
#: turn an angle's error means nothing more.
MAX_ANGLE = math.pi
#: Largest --runs: every draw, and every row, is held in memory.
MAX_RUNS = 100_000
#: Largest process pool: more processes than this only contend for the cores.
MAX_WORKERS = 4 * (os.cpu_count() or 1)
#: Largest --task-size: a task of 128 draws x 8 laws is 1024 runs in
#: lockstep, whose chunk buffers (4096 instants) take about 400 MB.
MAX_TASK_SIZE = 128
#: Longest --scheduler-timeout, in s.
MAX_SCHEDULER_TIMEOUT = 3600.0
#: What argparse takes for a negative number rather than an option. Its own
#: pattern knows plain decimals only, so "--control-period -1e-4" or
#: "--duration -inf" were refused as "expected one argument" instead of
#: reaching the option's validator, which states the range it expects. A
#: pair such as "--viscous -1,1" is a value too.
NEGATIVE_NUMBER = re.compile(
    r"^-(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?(?:,.*)?$|^-(?:inf|infinity|nan)$",
    re.IGNORECASE,
)
#: Largest --armature, in kg m^2: a sanity bound (geared rotors reflect
#: 1e-3 to 10 kg m^2).
MAX_ARMATURE = 1e4
#: Largest --reference frequency, in rad / s.
MAX_FREQUENCY = 1e4
#: The commands that take the robot options.
ROBOT_COMMANDS = ("design", "track", "montecarlo", "robustness")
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
#: --robot for the toolkit's own arm (the paper's SCARA, urdf/scara.urdf).
SCARA = "scara"
#: A library hint "name=value (--option ...)": the command line shows the
#: option only.
_LIBRARY_HINT = re.compile(r"\b[a-z_]+=\S+ \((--[^()]+)\)")
#: Library parameter names whose option is not their dashed name.
_PARAMETER_OPTIONS = {
    "uncertainty_sign": "--sign",
    "uncertainty_level": "--level",
    "payload_mass": "--payload",
    "position_noise": "--noise",
    "controllers": "--controllers",
    "timeout": "--scheduler-timeout",
}

BENCHMARK_DESCRIPTION = """\
Run the paper's Section 6 experiment (SCARA of Table 2, true arm 15 %
heavier and more frictional, reference of eq. 67-70) for eight controllers
and print their IAE per link beside the paper's Table 3, then the torque
chattering, control energy, each switching law's zero-order-hold limit
against the control period, whether Table 3 is reproduced, and the speed.
With the defaults (6 s, 1e-4 s period: 8 runs x 60 000 RK4 steps, batched,
the closed loop compiled, on one core) it takes about 6 s (measured on a
shared core; more on a loaded machine); the time grows as --duration /
--physics-step. --json
and --plot also write files; they are checked before anything runs."""

MONTECARLO_DESCRIPTION = """\
Robustness campaign: draw --runs random plants around the paper's SCARA
(mass and friction factors, payload, disturbance, encoder noise, initial
error, all from one --seed), simulate every chosen controller on each, and
write one row per (draw, controller) to --out (CSV, or Parquet by suffix),
appended as draws finish; then print the IAE statistics per controller
(mean, median, 95th percentile, worst). The controllers keep the gains of
Section 6, designed for the nominal arm. The draws differ from the
benchmark's paper conditions (links 1-3 at exactly +15 %, inertia
unchanged): every link's mass factor is drawn, link 4's included, each
link's rotational inertia scales with its mass (a density change), and the
friction factors are drawn for all four joints. A draw of the default 4
controllers over 6 s costs about 2 s of CPU time; --workers processes share
the draws, in tasks of --task-size draws simulated together. Runs keep only
their metrics (--record metrics). An existing --out is never truncated:
pass --overwrite to replace it or --resume to finish it. With --robot the
draws are around that arm instead, its laws designed for it and for the
drawn set as TrackingProblem.for_robot does (1e-3 s control period unless
told; a payload on --payload-frame; --path for a task-space reference);
a reference the arm cannot follow is refused before any draw, with a
centre pose where it fits. Friction is drawn as factors on the model's
(--friction) or, for a URDF that ships none, within absolute bounds
(--viscous, --coulomb), whose draws get their own columns (viscous_abs_j,
coulomb_abs_j)."""

READINGS_DESCRIPTION = """\
Run the paper's documented readings side by side (docs/paper.md): each
reading fixes one open point of the paper differently from the benchmark's
default (sign of the adaptation, SMC's friction compensation, sgn or sat,
initial state, direction of the uncertainty, adaptation rate scale,
Coulomb timing) and runs SMC and both adaptive laws on it. Then print one
verdict table: per reading, per claim of the paper (C1 the proposed law
beats SMC on every link; C2 its summed IAE is about 30 % of SMC's; C3 the
IAE values have Table 3's magnitudes; C4 its torque is smoother), whether
the simulated numbers reproduce it, with the number the verdict rests on.
The paper's own Table 3 is checked the same way in the first row. The nine
readings at the paper's 6 s took 19 s end to end (18 s of CPU, native
engine; measured on a shared 2-core machine, more when it is loaded), with
a progress bar per reading."""

ROBUSTNESS_DESCRIPTION = """\
How robust is each law on the paper's SCARA (Section 6's gains)? For every
chosen controller: the robustness margin alpha found (the largest scale of
the declared box, alpha = 1 being +-15 % mass and friction on every link,
whose worst case found still meets --spec), found by bisection on alpha
with a worst-case search at each (vertices, a Latin hypercube, then CMA-ES,
--budget runs each, every generation one batch); beside it the sufficient
margin the continuous-time theory guarantees where it has one (SMC: k above
the model mismatch; PD-SMC: k above |rho|), the worst member of the
declared box and why it fails or holds, and Monte Carlo's worst over the
same box at the same budget. The default spec is the design's: settled
error (after half the duration) at most 5 % of each joint's motion, at most
5 % of the time at an effort limit, joint limits held. With the defaults (5
laws, --budget 32, 2 s runs) it takes a few minutes on one core. With
--robot the study is of that arm, its laws designed for it and the box as
TrackingProblem.for_robot does (1e-3 s control period unless told)."""

DESIGN_DESCRIPTION = """\
Design every law (or --controllers) for one arm, as
TrackingProblem.for_robot does, and print the design report: per joint the
inertia over the declared set, the torque the reference needs against the
effort limit and the model mismatch; per law its gains, the zero-order-hold
check at --control-period (1e-3 s unless told) and what bound each gain.
The arm is --robot (an example-robot-data name, a .urdf file, or scara,
the toolkit's own, the default); the declared set --mass, --friction (or
the absolute --viscous and --coulomb) and --payload on --payload-frame;
the reference --reference, or --path for a frame's path in task space
(a circle, a line, waypoints, by inverse kinematics). A reference the
arm cannot follow (torque or joint limits) is reported with a centre pose
where the same reference fits, found and checked by the toolkit. Runs
nothing: about a second."""

TRACK_DESCRIPTION = """\
The tracking benchmark of one arm: design every law (or --controllers) as
the design command does, run them together for --duration s on the true
arm, by default the heaviest member of the declared set (as the paper's
benchmark runs its SCARA at +15 %; --true-arm), and print
per law and joint the settled error (max |e| over the second half), the
fraction of the time at an effort limit, the torque's total variation
(chattering) and its energy, with the design's predicted settled error
beside the measured one where the design predicts it (SMC with a boundary
layer). With --path, each law's settled task-space error (the frame's
largest distance from its path over the second half, in mm) is printed
beside the joint errors (and in --json, in m). --json and --plot (IAE
bars) also write files; they are checked before anything runs. A
reference the arm cannot follow is refused before any run, with a centre
pose where it fits."""

URDF_DESCRIPTION = """\
Write the SCARA of the paper's Table 2 as a URDF file to PATH (the same
text as urdf/scara.urdf) and print the path. Instant."""


class _UsageError(Exception):
    """A command line argparse refused; the message names the option."""


class _Parser(argparse.ArgumentParser):
    """An argparse parser that raises its error instead of exiting.

    :func:`main` prints it as one line (argparse would add the usage).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def error(self, message: str) -> NoReturn:
        """Raise the refusal for :func:`main` to print."""
        raise _UsageError(message)


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def positive(most: float) -> Callable[[str], float]:
    """A number in (0, ``most``] (an argparse ``type``)."""

    def parse(text: str) -> float:
        value = _number(text)
        # not ``value <= 0.0 or value > most``: both are False for NaN
        if not 0.0 < value <= most:
            raise argparse.ArgumentTypeError(
                f"expected a number > 0 and <= {most:g}, got {text!r}"
            )
        return value

    return parse


def non_negative(most: float) -> Callable[[str], float]:
    """A number in [0, ``most``] (an argparse ``type``)."""

    def parse(text: str) -> float:
        value = _number(text)
        if not 0.0 <= value <= most:
            raise argparse.ArgumentTypeError(
                f"expected a number >= 0 and <= {most:g}, got {text!r}"
            )
        return value

    return parse


def fraction(text: str) -> float:
    """A relative size in [0, 1) (an argparse ``type``)."""
    value = _number(text)
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(
            f"expected a fraction in [0, 1) (0.15 is 15 %), got {text!r}"
        )
    return value


def count(least: int, most: int | None = None) -> Callable[[str], int]:
    """A whole number in [``least``, ``most``] (an argparse ``type``)."""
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


def path(text: str) -> Path:
    """A non-empty path (an argparse ``type``); ``''`` would mean the cwd."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected a path, got {text!r}")
    return Path(text)


def address(text: str) -> str:
    """A non-empty scheduler address (an argparse ``type``)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(
            "expected a scheduler address such as tcp://127.0.0.1:8786, got ''"
        )
    return text.strip()


def _version() -> str:
    try:
        return importlib.metadata.version("robust_ctrl")
    except importlib.metadata.PackageNotFoundError:
        return "(not installed)"


def _add_scenario(
    parser: argparse.ArgumentParser, defaults: PaperScenario, recording: bool = True
) -> None:
    group = parser.add_argument_group("scenario (Section 6)")
    group.add_argument(
        "--duration",
        type=positive(MAX_DURATION),
        default=defaults.duration,
        metavar="SECONDS",
        help="simulated time in s, a whole number of control periods longer "
        f"than --delay, at most {MAX_DURATION:g} (default %(default)s, the "
        "paper's figures)",
    )
    group.add_argument(
        "--coulomb-model",
        default=defaults.coulomb_model,
        choices=("sign", "smooth"),
        help="Coulomb friction as sgn(dq) (the paper's) or a smooth "
        "approximation, in plant and nominal model (default %(default)s)",
    )
    RunOptions.add_arguments(parser, defaults.options, recording)


def _add_controllers(parser: argparse.ArgumentParser, default: Sequence[str]) -> None:
    parser.add_argument(
        "--controllers",
        nargs="+",
        default=list(default),
        choices=CONTROLLER_NAMES,
        metavar="NAME",
        help="controllers to run, by key, among "
        + ", ".join(f"{name} ({label(name)})" for name in CONTROLLER_NAMES)
        + " "
        "(default: "
        + ("all" if tuple(default) == CONTROLLER_NAMES else " ".join(default))
        + ")",
    )


def spec_argument(text: str) -> TrackingSpec:
    """``--spec``: ``key=value,...`` (see :meth:`TrackingSpec.parse`)."""
    try:
        return TrackingSpec.parse(text)
    except ConfigurationError as error:
        raise argparse.ArgumentTypeError(str(error).removeprefix("--spec: ")) from None


def _add_spec(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup, default: str
) -> None:
    """``--spec``, judged on every run; ``default`` says what runs without it."""
    parser.add_argument(
        "--spec",
        type=spec_argument,
        metavar="KEY=VALUE,...",
        help="what a run must achieve, judged on every run (a campaign row's "
        "verdict, spec_value, spec_reason): max_error (rad, m for a prismatic "
        "joint), settle_time (s), max_saturation (fraction of the time at an "
        "effort limit), limits (true/false); a value is a number or a per-joint "
        "list in brackets, items separated by spaces or ';', quoted for the "
        "shell, e.g. "
        "--spec 'max_error=[0.01 0.01 0.002 0.01],settle_time=1,max_saturation=0.05'; "
        f"a clause not given is not judged (default: {default})",
    )


def _add_progress(parser: argparse._ActionsContainer) -> None:
    parser.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar (it is shown on stderr only when stderr is a terminal)",
    )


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


def _robot_options() -> _Parser:
    """The robot options every robot command shares (an argparse parent).

    Options of the arm and its reference go here; the declared or drawn
    uncertainty (``--mass``, ``--friction``, ``--payload``) is each command's,
    read by :func:`_uncertainty`.
    """
    parent = _Parser(add_help=False)
    group = parent.add_argument_group("robot")
    group.add_argument(
        "--robot",
        metavar="NAME|PATH.urdf",
        help="the arm: an example-robot-data name (ur5, panda, z1, ...), a "
        f"URDF file, or {SCARA} (the toolkit's SCARA of Table 2); the laws are "
        "designed for it (default: the command's own, see its description)",
    )
    group.add_argument(
        "--package-dir",
        type=path,
        action="append",
        metavar="DIR",
        help="with a URDF --robot, a folder searched for its package:// meshes "
        "(DIR/<package>/...); repeat for several (default: the URDF's folder)",
    )
    group.add_argument(
        "--locked-joints",
        nargs="+",
        metavar="JOINT",
        help="joints to remove, frozen at 0 (e.g. a gripper's fingers) (default: none)",
    )
    group.add_argument(
        "--fixed-base",
        action="store_true",
        help="lock a floating root joint (legged and mobile robots' arms)",
    )
    group.add_argument(
        "--armature",
        type=armature_argument,
        metavar="KG_M2",
        help="reflected rotor inertia of every joint, or per joint as "
        "'[a1 a2 ...]', in kg m^2 (kg for prismatic), >= 0 (default: the "
        "model's, usually none)",
    )
    group.add_argument(
        "--payload-frame",
        metavar="FRAME",
        help="the frame carrying --payload (default: tool0 on the SCARA; "
        "needed with --payload on another arm)",
    )
    group.add_argument(
        "--reference",
        type=reference_argument,
        default={},
        metavar="KEY=VALUE,...",
        help="the reference, joint 1 a sin(w t), the others a cos(w t), "
        "around a centre: center (a pose the model names, e.g. home, or "
        "'[q1 q2 ...]', nq values; default the middle of each joint's range), "
        "amplitude a (rad or m, a number or '[a1 a2 ...]'; default 0.1, at "
        "most a quarter of a joint's range), frequency w (rad/s; default 1), "
        "e.g. --reference 'center=home,amplitude=0.2,frequency=3.14'",
    )
    group.add_argument(
        "--path",
        dest="task_path",
        type=path_argument,
        metavar="KIND,KEY=VALUE,...",
        help="instead of --reference, a path of a frame, followed by inverse "
        "kinematics (TaskSpaceReference); every kind takes frame (required), "
        "pose (the arm's posture: a pose the model names or '[q1 q2 ...]'; "
        "default --reference's centre) and orientation (true: hold the "
        "frame's orientation at pose's; default false); circle: radius (m, "
        "default 0.1), frequency (rad/s, default 1), center '[x y z]' (m, "
        "default where the frame is at pose), normal '[x y z]' (default "
        "[0 0 1]), phase (rad); line: displacement '[x y z]' or end "
        "'[x y z]' (m), start (default where the frame is at pose), "
        "move_time (s, default 1); waypoints: points '[x1 y1 z1 x2 y2 z2 "
        "...]' (m) and times '[t1 t2 ...]' (s); e.g. --path "
        "'circle,frame=tool0,radius=0.1,frequency=3.14' (default: none); "
        "track then reports the frame's error from its path, in mm",
    )
    return parent


def _add_friction(group: argparse._ArgumentGroup, relative: str) -> None:
    """``--friction`` (relative, as ``relative`` says), ``--viscous``, ``--coulomb``.

    Read by :func:`_uncertainty` alone, which refuses a relative factor
    beside absolute bounds.
    """
    group.add_argument(
        "--friction",
        type=fraction,
        metavar="FRACTION",
        help=f"{relative} (default {DEFAULT_FRICTION:g}; 0 with --viscous or "
        "--coulomb, which it cannot be given with)",
    )
    for option, quantity, unit in (
        ("--viscous", "viscous coefficients", "N m s/rad (N s/m)"),
        ("--coulomb", "Coulomb levels", "N m (N)"),
    ):
        group.add_argument(
            option,
            type=friction_bounds_argument,
            metavar="LO,HI",
            help=f"absolute bounds of the true {quantity} in {unit}, each one "
            "number or '[v1 v2 ...]' per joint, instead of --friction (most "
            "URDFs ship zero friction, which no factor changes); the nominal "
            "keeps the model's, the true plant's lies in [LO, HI] (a campaign "
            "draws it uniformly) "
            "(default: relative to the model's)",
        )


def _add_declared(parser: argparse.ArgumentParser) -> None:
    """The declared uncertainty set the design must hold (design, track)."""
    group = parser.add_argument_group("declared uncertainty (what the gains hold)")
    group.add_argument(
        "--mass",
        type=fraction,
        metavar="FRACTION",
        default=0.15,
        help="half-width of every link's mass factor, in [0, 1) (default %(default)s)",
    )
    _add_friction(
        group,
        "half-width of the viscous and Coulomb friction factors, in [0, 1)",
    )
    group.add_argument(
        "--payload",
        type=non_negative(MAX_PAYLOAD),
        default=0.0,
        metavar="KG",
        help=f"largest payload on --payload-frame in kg, in [0, {MAX_PAYLOAD:g}] "
        "(default %(default)s)",
    )


def _add_robot_run(parser: argparse.ArgumentParser, duration: float) -> None:
    """--duration, --coulomb-model and the run options of a robot command."""
    group = parser.add_argument_group("run")
    group.add_argument(
        "--duration",
        type=positive(MAX_DURATION),
        default=duration,
        metavar="SECONDS",
        help="simulated time in s, a whole number of control periods, at most "
        f"{MAX_DURATION:g}; the design samples the reference over it (default "
        "%(default)s)",
    )
    group.add_argument(
        "--coulomb-model",
        default="sign",
        choices=("sign", "smooth"),
        help="Coulomb friction as sgn(dq) or a smooth approximation, in plant "
        "and nominal model (default %(default)s)",
    )
    RunOptions.add_arguments(
        parser, RunOptions(control_period=DEFAULT_CONTROL_PERIOD), recording=False
    )
    _physics_step_of_design(parser)


def _physics_step_of_design(parser: argparse.ArgumentParser) -> None:
    """Say that with a robot the design chooses the physics step by default."""
    for action in parser._actions:  # argparse offers no public list
        if action.dest == "physics_step":
            action.help = (
                "integration step in s (the control period must be a whole "
                "multiple of it), or 'auto' (the default): Dormand-Prince 5(4) "
                "substeps chosen per run and period to --step-tolerance"
            )


def _robot_control_period(parser: argparse.ArgumentParser) -> None:
    """--control-period's and --physics-step's defaults, with and without --robot."""
    paper = PaperScenario().control_period
    parser.set_defaults(control_period=None)
    for action in parser._actions:  # argparse offers no public list
        if action.dest == "control_period":
            action.help = (
                f"zero-order-hold control period in s (default {paper:g}, the "
                f"paper's; {DEFAULT_CONTROL_PERIOD:g} with --robot)"
            )
        if action.dest == "physics_step":
            action.help = (
                "integration step in s (the control period a whole multiple "
                "of it), or 'auto': Dormand-Prince 5(4) substeps chosen per "
                "run and period to --step-tolerance (default: the control "
                "period, the paper's 1e-4 s; auto with --robot)"
            )


def _design_parser(parser: argparse.ArgumentParser) -> None:
    _add_controllers(parser, CONTROLLER_NAMES)
    _add_declared(parser)
    _add_robot_run(parser, 5.0)


def _track_parser(parser: argparse.ArgumentParser) -> None:
    _add_controllers(parser, CONTROLLER_NAMES)
    _add_declared(parser)
    parser.add_argument(
        "--true-arm",
        choices=TRUE_ARMS,
        default="heavy",
        help="the arm simulated: the heaviest member of the declared set (every "
        "link's mass +mass, friction at its upper bound, +friction or the HI "
        "of --viscous and --coulomb, the full payload, as the paper's +15 %%), "
        "the lightest, or the nominal arm (default %(default)s)",
    )
    _add_robot_run(parser, 2.0)
    outputs = parser.add_argument_group("outputs")
    outputs.add_argument(
        "--json",
        type=path,
        metavar="PATH",
        help="also write the results as JSON to this file (its folder must "
        "exist; '-': to stdout, the report then goes to stderr; default: none)",
    )
    outputs.add_argument(
        "--plot",
        type=path,
        metavar="PNG",
        help="also save the IAE per joint and law to this .png file, not "
        "replaced if it exists unless --overwrite; needs matplotlib "
        "(default: none)",
    )
    outputs.add_argument(
        "--overwrite",
        action="store_true",
        help="replace --plot if it exists",
    )


def _benchmark_parser(parser: argparse.ArgumentParser) -> None:
    defaults = PaperScenario()
    parser.add_argument(
        "--sign",
        type=int,
        choices=(-1, 1),
        default=defaults.uncertainty_sign,
        help="direction of the uncertainty: +1 the true arm is heavier and "
        "more frictional than the nominal, -1 lighter (default %(default)s)",
    )
    parser.add_argument(
        "--level",
        type=fraction,
        metavar="FRACTION",
        default=defaults.uncertainty_level,
        help="relative size of the mass and friction uncertainty of links "
        "1-3, in [0, 1) (default %(default)s, i.e. 15 %%)",
    )
    parser.add_argument(
        "--initial-state",
        default=defaults.initial_state,
        choices=("on_reference", "at_rest_on_reference", "at_rest_at_zero"),
        help="where the arm starts: on q_d(0) with dq_d(0), at rest on "
        "q_d(0), or at rest at q = 0 (default %(default)s)",
    )
    parser.add_argument(
        "--smc-gain",
        type=positive(MAX_GAIN),
        default=defaults.smc_gain,
        metavar="N_M",
        help=f"SMC switching gain k in N m, > 0 and <= {MAX_GAIN:g} "
        "(default %(default)s)",
    )
    parser.add_argument(
        "--pd-smc-gain",
        type=positive(MAX_GAIN),
        default=defaults.pd_smc_gain,
        metavar="N_M",
        help=f"PD-SMC switching gain k in N m, > 0 and <= {MAX_GAIN:g} "
        "(default %(default)s)",
    )
    _add_controllers(parser, CONTROLLER_NAMES)
    _add_scenario(parser, defaults)
    outputs = parser.add_argument_group("outputs")
    outputs.add_argument(
        "--json",
        type=path,
        metavar="PATH",
        help="also write the results as JSON to this file (its folder must "
        "exist; not the --plot folder; '-': to stdout, the report then goes "
        "to stderr; default: none)",
    )
    outputs.add_argument(
        "--plot",
        type=path,
        metavar="DIR",
        help="also save Figure 7 and the per-link Figures 3-6 as PNG files "
        "in DIR, created (after the runs) if needed; figures DIR already "
        "holds are not replaced unless --overwrite; needs matplotlib "
        "(default: none)",
    )
    outputs.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the figures --plot DIR already holds",
    )
    outputs.add_argument(
        "--one-by-one",
        action="store_true",
        help="run the controllers one after another instead of batched "
        "(same numbers; for timing)",
    )
    _add_progress(outputs)


def _readings_parser(parser: argparse.ArgumentParser) -> None:
    names = [r.name for r in ALL_READINGS]
    parser.add_argument(
        "--readings",
        nargs="+",
        default=names,
        choices=names,
        metavar="NAME",
        help=f"readings to run, among {', '.join(names)} (default: all)",
    )
    parser.add_argument(
        "--duration",
        type=positive(MAX_DURATION),
        default=PaperScenario().duration,
        metavar="SECONDS",
        help="simulated time of each run in s, a whole number of control "
        f"periods, at most {MAX_DURATION:g} (default %(default)s, the "
        "paper's; Table 3's verdict C3 is only meaningful at 6 s)",
    )
    parser.add_argument(
        "--engine",
        default="auto",
        choices=("auto", "native", "python"),
        help="physics engine: compiled, numpy, or compiled where it can "
        "(default %(default)s; same numbers)",
    )
    parser.add_argument(
        "--json",
        type=path,
        metavar="PATH",
        help="also write the verdicts and every IAE as JSON to this file "
        "(its folder must exist; '-': to stdout, the report then goes to "
        "stderr; default: none)",
    )
    _add_progress(parser)


def _montecarlo_parser(parser: argparse.ArgumentParser) -> None:
    defaults = PaperScenario()
    parser.add_argument(
        "--runs",
        type=count(1, MAX_RUNS),
        metavar="N",
        required=True,
        help=f"number of random plants drawn, >= 1 and <= {MAX_RUNS} (required)",
    )
    parser.add_argument(
        "--out",
        type=path,
        required=True,
        metavar="PATH",
        help="table to write, .csv or .parquet (required)",
    )
    existing = parser.add_mutually_exclusive_group()
    existing.add_argument(
        "--overwrite",
        action="store_true",
        help="replace --out, and --plot, if they exist",
    )
    existing.add_argument(
        "--resume",
        action="store_true",
        help="continue the campaign in --out, skipping the draws it holds",
    )
    parser.add_argument(
        "--seed",
        type=count(0),
        metavar="N",
        default=0,
        help="seed of every draw, >= 0 (default %(default)s)",
    )
    _add_controllers(parser, CAMPAIGN_CONTROLLERS)
    _add_spec(parser, "no verdict")
    drawn = parser.add_argument_group("what is drawn (uniformly, per draw)")
    drawn.add_argument(
        "--mass",
        type=fraction,
        metavar="FRACTION",
        default=0.15,
        help="half-width of the mass factors 1 +- mass of every link (link 4 "
        "too; rotational inertia scales with mass), in [0, 1) "
        "(default %(default)s)",
    )
    _add_friction(
        drawn,
        "half-width of the viscous and Coulomb friction factors of every "
        "joint, in [0, 1)",
    )
    drawn.add_argument(
        "--payload",
        type=non_negative(MAX_PAYLOAD),
        default=0.0,
        metavar="KG",
        help=f"largest payload in kg, in [0, {MAX_PAYLOAD:g}], on --payload-frame "
        "(tool0 on the SCARA) (default %(default)s)",
    )
    drawn.add_argument(
        "--disturbance",
        type=non_negative(MAX_DISTURBANCE),
        default=0.0,
        metavar="N_M",
        help="largest amplitude of a sinusoidal disturbance per joint in N m, "
        f"in [0, {MAX_DISTURBANCE:g}] (default %(default)s)",
    )
    drawn.add_argument(
        "--noise",
        type=non_negative(MAX_ANGLE),
        default=0.0,
        metavar="RAD",
        help="encoder noise standard deviation in rad, in [0, pi] "
        "(default %(default)s)",
    )
    drawn.add_argument(
        "--initial-error",
        type=non_negative(MAX_ANGLE),
        default=0.0,
        metavar="RAD",
        help="half-width of a uniform initial position error in rad, in "
        "[0, pi] (default %(default)s)",
    )
    # a campaign records metrics only (run_campaign sees to it)
    _add_scenario(parser, defaults, recording=False)
    where = parser.add_argument_group("where it runs")
    where.add_argument(
        "--workers",
        type=count(1, MAX_WORKERS),
        metavar="N",
        default=os.cpu_count() or 1,
        help=f"process-pool size, >= 1 and <= {MAX_WORKERS} (4 x the CPU "
        "count) (default: the CPU count, %(default)s)",
    )
    where.add_argument(
        "--task-size",
        type=count(1, MAX_TASK_SIZE),
        metavar="N",
        help=f"draws simulated together in one batch, >= 1 and <= {MAX_TASK_SIZE}; "
        "the table does not depend on it, a larger task is faster per draw "
        "and loses more to a killed worker (default: 16, or fewer so that "
        "every worker gets one)",
    )
    where.add_argument(
        "--scheduler",
        type=address,
        metavar="ADDRESS",
        help="run on this Dask scheduler instead (tcp://host:port, "
        "tls://host:port or host:port); needs robust_ctrl[dask] (default: a "
        "local process pool)",
    )
    where.add_argument(
        "--scheduler-timeout",
        type=positive(MAX_SCHEDULER_TIMEOUT),
        default=SCHEDULER_TIMEOUT,
        metavar="SECONDS",
        help="how long to wait for --scheduler, in s, at most "
        f"{MAX_SCHEDULER_TIMEOUT:g} (default %(default)s)",
    )
    outputs = parser.add_argument_group("outputs")
    outputs.add_argument(
        "--plot",
        type=path,
        metavar="PNG",
        help="also save the IAE distributions per controller and joint to "
        "this .png file, not replaced if it exists unless --overwrite; needs "
        "matplotlib (default: none)",
    )
    _add_progress(outputs)


def _robustness_parser(parser: argparse.ArgumentParser) -> None:
    _add_controllers(parser, ROBUSTNESS_CONTROLLERS)
    search = parser.add_argument_group("search")
    search.add_argument(
        "--budget",
        type=count(1, MAX_BUDGET),
        default=32,
        metavar="N",
        help="runs per worst-case search, and Monte Carlo draws beside it "
        "(default %(default)s)",
    )
    search.add_argument(
        "--steps",
        type=count(0, 20),
        default=4,
        metavar="N",
        help="bisection searches on alpha once it is bracketed, <= 20 "
        "(default %(default)s)",
    )
    search.add_argument(
        "--monte-carlo",
        type=count(1, MAX_RUNS),
        nargs="*",
        default=[],
        metavar="N",
        help="further Monte Carlo sample sizes to compare with (default: the "
        "budget only)",
    )
    search.add_argument(
        "--seed",
        type=count(0),
        metavar="N",
        default=0,
        help="seed of every search and draw, >= 0 (default %(default)s)",
    )
    _add_spec(search, "the design's default spec, printed with the results")
    box = parser.add_argument_group("the declared box (alpha = 1)")
    box.add_argument(
        "--mass",
        type=fraction,
        metavar="FRACTION",
        default=0.15,
        help="half-width of the mass factors per link, in [0, 1) (default "
        "%(default)s; inertias keep their value, as the paper's)",
    )
    _add_friction(
        box,
        "half-width of the viscous and Coulomb factors, in [0, 1)",
    )
    box.add_argument(
        "--payload",
        type=non_negative(MAX_PAYLOAD),
        default=0.0,
        metavar="KG",
        help=f"largest payload in kg, in [0, {MAX_PAYLOAD:g}], on --payload-frame "
        "(tool0 on the SCARA) (default %(default)s)",
    )
    defaults = PaperScenario(duration=ROBUSTNESS_DURATION)
    _add_scenario(parser, defaults, recording=False)
    outputs = parser.add_argument_group("outputs")
    outputs.add_argument(
        "--workers",
        type=count(1, MAX_WORKERS),
        metavar="N",
        default=1,
        help="process pool for the runs; 1: in this process, one batch per "
        "generation (default %(default)s)",
    )
    outputs.add_argument(
        "--json",
        type=path,
        metavar="PATH",
        help="also write the study as JSON to this file (default: none)",
    )
    _add_progress(outputs)


def _parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    """The command line, and each subcommand's parser by name."""
    parser = _Parser(
        prog=PROG,
        description="Robust trajectory tracking on Pinocchio: laws designed "
        "for any arm (--robot: an example-robot-data name or a URDF) and "
        "tracked, the paper's benchmark, Monte Carlo campaigns, robustness "
        "margins and worst cases, the SCARA URDF.",
        epilog=f"'{PROG} COMMAND --help' describes each command.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    commands = parser.add_subparsers(
        dest="command", required=True, metavar="COMMAND", parser_class=_Parser
    )
    built: dict[str, argparse.ArgumentParser] = {}
    robot = _robot_options()
    for name, summary, description, build in (
        (
            "design",
            "design every law for an arm and print the report",
            DESIGN_DESCRIPTION,
            _design_parser,
        ),
        (
            "track",
            "every designed law tracking on an arm: errors beside the design's",
            TRACK_DESCRIPTION,
            _track_parser,
        ),
        (
            "benchmark",
            "the paper's IAE table (Section 6) beside ours",
            BENCHMARK_DESCRIPTION,
            _benchmark_parser,
        ),
        (
            "readings",
            "the paper's readings side by side, each claim's verdict computed",
            READINGS_DESCRIPTION,
            _readings_parser,
        ),
        (
            "montecarlo",
            "robustness campaign over random plants around Section 6's SCARA "
            "or --robot",
            MONTECARLO_DESCRIPTION,
            _montecarlo_parser,
        ),
        (
            "robustness",
            "margins and worst cases of each law over the declared box",
            ROBUSTNESS_DESCRIPTION,
            _robustness_parser,
        ),
        ("urdf", "write the SCARA URDF (Table 2)", URDF_DESCRIPTION, None),
    ):
        takes_robot = name in ROBOT_COMMANDS
        sub = commands.add_parser(
            name,
            help=summary,
            description=description,
            parents=[robot] if takes_robot else [],
        )
        if build is not None:
            build(sub)
        if name in ("montecarlo", "robustness"):
            _robot_control_period(sub)
        built[name] = sub
    built["urdf"].add_argument(
        "path", type=path, metavar="PATH", help="URDF file to write"
    )
    return parser, built


def _option_names(parser: argparse.ArgumentParser) -> dict[str, str]:
    """Library parameter name -> the option that sets it, for error messages."""
    names = dict(_PARAMETER_OPTIONS)
    for action in parser._actions:  # argparse offers no public list
        if action.option_strings:
            names[action.dest] = action.option_strings[-1]
        elif action.dest != "help":
            names[action.dest] = str(action.metavar or action.dest)
    return names


def _one_line(message: str, options: dict[str, str]) -> str:
    """``message`` on one line, led by the option its first word names.

    ``"scheduler: cannot reach ..."`` becomes ``"--scheduler: cannot reach
    ..."``, ``"duration (1e-06 s) is ..."`` ``"--duration: duration ..."``,
    and a library hint ``"pass overwrite=True (--overwrite)"`` ``"pass
    --overwrite"``.
    """
    text = _LIBRARY_HINT.sub(r"\1", " ".join(message.split()))
    first = re.match(r"(\w+)(:?)", text)
    if first is None or first.group(1) not in options:
        return text
    option = options[first.group(1)]
    if first.group(2):
        return option + text[first.end(1) :]
    return f"{option}: {text}"


def _fail(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return EXIT_USAGE


def _progress(args: argparse.Namespace) -> bool:
    """Whether to show a progress bar; checks tqdm when it will."""
    if args.no_progress or not sys.stderr.isatty():
        return False
    if importlib.util.find_spec("tqdm") is None:
        raise ConfigurationError(
            "the progress bar needs tqdm: pip install tqdm, or pass --no-progress"
        )
    return True


def _distinct(names: Sequence[str], option: str = "--controllers") -> tuple[str, ...]:
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigurationError(f"{option}: {', '.join(twice)} given twice")
    return tuple(names)


def _scenario(args: argparse.Namespace, **fields: Any) -> PaperScenario:
    """The scenario the options ask for."""
    options = RunOptions.from_arguments(args, PaperScenario().options)
    return PaperScenario(
        duration=args.duration,
        options=options,
        coulomb_model=args.coulomb_model,
        **fields,
    )


def _check_run(
    scenario: PaperScenario | TrackingProblem, options: str = "--duration"
) -> None:
    """Refuse a duration or delay the runs would refuse, before any starts.

    A campaign's draws would each fail on it, and be rows saying so.

    Args:
        scenario: What will run.
        options: The options that set the duration and period, for the message.
    """
    period = scenario.control_period
    try:
        instants = instants_of(scenario.duration, period)
    except ConfigurationError as error:
        raise ConfigurationError(f"{options}: {error}") from None
    delay = scenario.options.delay
    if delay >= instants:
        raise ConfigurationError(
            f"--delay: {delay} control periods ({period:g} s each) are not "
            f"shorter than the run ({scenario.duration:g} s, {instants} "
            "periods): the controller would never act on a measurement"
        )


def _same_file(first: Path, second: Path) -> bool:
    """Whether two paths name one file (through links, once they exist)."""
    if first.exists() and second.exists():
        return os.path.samefile(first, second)
    return first.resolve() == second.resolve()


def _distinct_outputs(outputs: Sequence[tuple[str, Path | None]]) -> None:
    """Refuse two outputs of one command that are the same file or folder."""
    given = [(option, path) for option, path in outputs if path is not None]
    for i, (option, target) in enumerate(given):
        for other, earlier in given[:i]:
            if _same_file(target, earlier):
                raise ConfigurationError(
                    f"{option}: {str(target)!r} is also {other}'s output; give "
                    "each output its own path"
                )


def _check_new_folder(folder: Path, option: str) -> None:
    """Check that ``folder`` is, or can be made, a writable folder; make nothing.

    :func:`check_output_folder` creates it, once the command has succeeded.
    """
    if folder.exists():
        if not folder.is_dir():
            raise ConfigurationError(
                f"{option}: {str(folder)!r} is a file, not a folder"
            )
        if not os.access(folder, os.W_OK | os.X_OK):
            raise ConfigurationError(f"{option}: cannot write in {str(folder)!r}")
        return
    ancestor = folder.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ConfigurationError(
            f"{option}: cannot create {str(folder)!r}: {str(ancestor)!r} is a "
            "file, not a folder"
        )
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ConfigurationError(
            f"{option}: cannot create {str(folder)!r}: {str(ancestor)!r} is "
            "not writable"
        )


def _benchmark(args: argparse.Namespace) -> int:
    names = _distinct(args.controllers)
    _check_json(args.json)
    if args.plot is not None:
        if args.record != "full":
            raise ConfigurationError("--plot: the figures need --record full")
        require("matplotlib", "plots", "--plot")
        _check_new_folder(args.plot, "--plot")
        existing = [f for f in figure_files(args.plot, load_scara().nv) if f.exists()]
        if existing and not args.overwrite:
            raise ConfigurationError(
                f"--plot: {str(existing[0])!r} exists ({len(existing)} of the "
                "figures do); pass --overwrite to replace them"
            )
    _distinct_outputs([("--json", args.json), ("--plot", args.plot)])
    progress = _progress(args)
    scenario = _scenario(
        args,
        uncertainty_sign=args.sign,
        uncertainty_level=args.level,
        initial_state=args.initial_state,
        smc_gain=args.smc_gain,
        pd_smc_gain=args.pd_smc_gain,
    )
    _check_run(scenario, "--duration, --control-period")
    result = run_benchmark(
        scenario,
        names,
        keep_logs=args.plot is not None,
        batched=not args.one_by_one,
        progress=progress,
    )
    report = _report_stream(args.json)
    print(format_report(result), file=report)
    if args.json is not None:
        _write_json(args.json, to_json(result))
    if args.plot is not None:
        # made only now, so that a refused or interrupted run leaves nothing
        check_output_folder(args.plot, "--plot")
        with _writing("--plot", args.plot):
            for written in save_figures(result, args.plot):
                print(f"wrote {written}", file=report)
    return 0


def _to_stdout(json_path: Path | None) -> bool:
    return json_path is not None and str(json_path) == "-"


def _check_json(json_path: Path | None) -> None:
    """``--json``, checked before the runs (``-`` is standard output)."""
    if json_path is not None and not _to_stdout(json_path):
        check_output_file(json_path, "--json")


def _report_stream(json_path: Path | None) -> TextIO:
    """Where the human report goes: stderr when the JSON takes stdout."""
    return sys.stderr if _to_stdout(json_path) else sys.stdout


def _write_json(json_path: Path, data: object) -> None:
    """``data`` as JSON to ``--json``: a file, or standard output for ``-``."""
    if _to_stdout(json_path):
        json.dump(data, sys.stdout, indent=2)
        print()
        return
    with _writing("--json", json_path), atomic_write(json_path) as handle:
        json.dump(data, handle, indent=2)


@contextmanager
def _writing(option: str, path: Path) -> Iterator[None]:
    """Turn an error while writing an output into one naming its option."""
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


def _campaign_output(args: argparse.Namespace) -> Path:
    """``--out``, checked: a known suffix, writable, never truncated silently."""
    out: Path = args.out
    if str(out) == "-":
        raise ConfigurationError(
            "--out: a campaign table cannot go to standard output ('-'): it is "
            "appended to as draws finish and replaced at the end; give a file"
        )
    suffix = out.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise ConfigurationError(
            f"--out: {str(out)!r} must end in .csv or .parquet, got "
            f"{suffix or 'no suffix'!r}"
        )
    if suffix == ".parquet":
        require("pyarrow", "data", "--out *.parquet")
    check_output_file(out, "--out")
    if out.exists() and not (args.overwrite or args.resume):
        raise ConfigurationError(
            f"--out: {str(out)!r} exists; pass --overwrite to replace it or "
            "--resume to continue it"
        )
    return out


def _campaign_plot(args: argparse.Namespace) -> Path | None:
    """``--plot``, checked: a .png that is written, never replaced silently."""
    plot: Path | None = args.plot
    if plot is None:
        return None
    if plot.suffix.lower() != ".png":
        raise ConfigurationError(
            f"--plot: {str(plot)!r} must end in .png, got "
            f"{plot.suffix or 'no suffix'!r}"
        )
    require("matplotlib", "plots", "--plot")
    check_output_file(plot, "--plot")
    if plot.exists() and not args.overwrite:
        raise ConfigurationError(
            f"--plot: {str(plot)!r} exists; pass --overwrite to replace it"
        )
    return plot


def _check_resume(out: Path, nv: int, n_links: int) -> None:
    """Read the table ``--resume`` continues, so that a file that is none fails now.

    The library's own reading would let pyarrow's or the codec's message out
    as it is.
    """
    try:
        TableFile(out, campaign_columns(nv, n_links)).read()
    except RobustCtrlError:
        raise
    except (ValueError, OSError) as error:
        raise ConfigurationError(
            f"--out: cannot resume {str(out)!r}: it is not a readable campaign "
            f"table ({one_line(str(error))})"
        ) from error


def _montecarlo(args: argparse.Namespace) -> int:
    names = _distinct(args.controllers)
    out = _campaign_output(args)
    plot = _campaign_plot(args)
    _distinct_outputs([("--out", out), ("--plot", plot)])
    if args.scheduler is not None:
        parse_scheduler_address(args.scheduler)
        require("distributed", "dask", "--scheduler")
    progress = _progress(args)
    drawn = {
        "disturbance": args.disturbance,
        "position_noise": args.noise,
        "initial_error": args.initial_error,
    }
    if args.robot is None:
        _refuse_arm_options(args)
        distribution = _uncertainty(args, load_scara(), **drawn)
        scenario = _scenario(args)
        _check_run(scenario, "--duration, --control-period")
        base = scenario.problem()
    else:
        robot = _load_robot(args)
        distribution = _uncertainty(args, robot, **drawn)
        # the gains hold the set the draws come from
        base = _robot_problem(args, robot, distribution, names)
        _check_run(base, "--duration, --control-period")
        _check_feasible(base)
    _check_spec(args.spec, args.duration, base.nominal.nv)
    if args.resume:
        _check_resume(out, base.nominal.nv, len(base.nominal.joint_names))
    client = None
    if args.scheduler is not None:
        client = connect_scheduler(args.scheduler, args.scheduler_timeout)
        # a lost scheduler is the one line of CampaignIncomplete, not the
        # client's traceback of every reconnection it tried
        logging.getLogger("distributed.client").setLevel(logging.CRITICAL)
    try:
        result = run_campaign(
            base,
            distribution,
            names,
            args.runs,
            args.seed,
            executor=client.get_executor() if client else None,
            workers=None if client else args.workers,
            task_size=args.task_size,
            out=out,
            overwrite=args.overwrite,
            resume=args.resume,
            progress=progress,
            spec=args.spec,
        )
    finally:
        if client is not None:
            client.close()
    print(
        result.format_summary(
            dof_names=base.nominal.dof_names, units=dof_units(base.nominal.model)
        )
    )
    if args.spec is not None:
        passed = sum(r["verdict"] == "pass" for r in result.rows)
        print(
            f"spec ({args.spec.describe()}): {passed} of {len(result.rows)} runs "
            "pass (verdict and spec_reason columns)"
        )
    print(
        f"wrote {out} ({len(result.rows)} rows, {len(result.failures())} "
        "diverged or failed)"
    )
    if plot is not None:
        from robust_ctrl.visualization.plots import campaign_figure

        values = {name: result.values(name) for name in result.controllers}
        figure = campaign_figure(
            values,
            robot=base.nominal,
            conditions=(
                f"{args.runs} draws (seed {args.seed}), mass ±{args.mass:.0%}, "
                f"{_friction_words(distribution)}, {args.duration:g} s"
            ),
        )
        with _writing("--plot", plot), atomic_write(plot, "wb") as handle:
            figure.savefig(handle, format="png", dpi=120)
        print(f"wrote {plot}")
    if result.rows and all(r["status"] == "failed" for r in result.rows):
        # a diverged run is a result; a campaign of errors only is not one
        print(
            f"{PROG}: every run failed with an error (see the message column "
            f"of {out}); first: {result.rows[0]['message']}",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return 0


def _friction_words(distribution: UncertaintyDistribution) -> str:
    """The drawn friction in a few words, for a figure's conditions."""
    words = [
        f"{name} in [{np.min(bounds[0]):g}, {np.max(bounds[1]):g}] {unit}"
        for name, unit, bounds in (
            ("viscous", "N m s/rad", distribution.viscous),
            ("Coulomb", "N m", distribution.coulomb),
        )
        if bounds is not None
    ]
    if distribution.friction > 0.0 or not words:
        words.insert(0, f"friction ±{distribution.friction:.0%}")
    return ", ".join(words)


def _check_spec(spec: TrackingSpec | None, duration: float, nv: int) -> None:
    """Refuse a spec no run of ``duration`` s on ``nv`` joints can be judged by."""
    if spec is None:
        return
    if spec.settle_time is not None and spec.settle_time >= duration:
        raise ConfigurationError(
            f"--spec: settle_time ({spec.settle_time:g} s) must be shorter than "
            f"--duration ({duration:g} s)"
        )
    for name in ("max_error", "max_saturation"):
        value = getattr(spec, name)
        if value is not None and len(np.atleast_1d(value)) not in (1, nv):
            raise ConfigurationError(
                f"--spec: {name} has {len(np.atleast_1d(value))} values; the arm "
                f"has {nv} joints (give one, or one per joint)"
            )


def _robustness(args: argparse.Namespace) -> int:
    names = _distinct(args.controllers)
    if args.json is not None:
        check_output_file(args.json, "--json")
    progress = _progress(args)
    if args.robot is None:
        _refuse_arm_options(args)
        declared = _uncertainty(args, load_scara(), inertia_scaling="none")
        scenario = _scenario(args)
        _check_run(scenario, "--duration, --control-period")
        problem = scenario.problem()
    else:
        robot = _load_robot(args)
        declared = _uncertainty(args, robot, inertia_scaling="none")
        problem = _robot_problem(args, robot, declared, names)
        _check_run(problem, "--duration, --control-period")
        _check_feasible(problem)
    _check_spec(args.spec, args.duration, problem.nominal.nv)
    spec = args.spec or problem.design.default_spec()
    executor = None
    if args.workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        executor = ProcessPoolExecutor(args.workers)
    try:
        study = run_study(
            problem,
            names,
            spec,
            declared,
            args.budget,
            args.seed,
            steps=args.steps,
            samples_of=args.monte_carlo,
            executor=executor,
            progress=progress,
        )
    finally:
        if executor is not None:
            executor.shutdown()
    print(format_study(study))
    if args.json is not None:
        with _writing("--json", args.json), atomic_write(args.json) as handle:
            json.dump(study_to_json(study), handle, indent=2)
    return 0


def _refuse_arm_options(args: argparse.Namespace) -> None:
    """Refuse the arm options a command without ``--robot`` would ignore.

    Without ``--robot``, montecarlo and robustness run the paper's scenario
    (its SCARA, reference and Section 6 gains), which none of them changes.
    """
    given = {
        "--package-dir": bool(args.package_dir),
        "--locked-joints": bool(args.locked_joints),
        "--fixed-base": args.fixed_base,
        "--armature": args.armature is not None,
        "--reference": bool(args.reference),
    }
    for option, present in given.items():
        if present:
            raise ConfigurationError(
                f"{option}: needs --robot; without it {args.command} runs the "
                "paper's Section 6 scenario (its SCARA, reference and gains), "
                f"which {option} would not change (--robot {SCARA}: the SCARA "
                "with its laws designed for it)"
            )


def _load_robot(args: argparse.Namespace) -> RobotModel:
    """The arm ``--robot`` names, loaded as its options say (warnings shown)."""
    if args.robot is not None and not args.robot.strip():
        raise ConfigurationError(
            f"--robot: empty; give an example-robot-data name, a .urdf file or {SCARA}"
        )
    name = args.robot or SCARA
    locked = args.locked_joints
    is_file = name.lower().endswith(".urdf") or Path(name).exists()
    if args.package_dir and not is_file:
        raise ConfigurationError(
            f"--package-dir: only a URDF --robot has package:// meshes to look "
            f"up; {name!r} is not a .urdf file"
        )
    try:
        if name == SCARA:
            robot = load_scara()
            if locked:
                robot = robot.locked(locked)
        elif is_file:
            dirs = [str(d) for d in args.package_dir or []]
            robot = RobotModel.from_urdf(
                Path(name), dirs or None, locked, args.fixed_base
            )
        else:
            robot = RobotModel.from_example_robot_data(name, locked, args.fixed_base)
    except RobustCtrlError as error:
        message = str(error)
        if message.startswith(("locked_joints", "joint_names")):
            raise ConfigurationError(
                "--locked-joints:" + message.partition(":")[2]
            ) from error
        if "floating-base models are not supported" in message:
            # the library's remedy names its keywords; say the options instead
            raise ConfigurationError(
                f"--robot: {message.partition('. To control')[0]}: pass "
                "--fixed-base to lock a floating root joint, or --locked-joints "
                "to freeze it at 0"
            ) from error
        raise ConfigurationError(f"--robot: {message}") from error
    if robot.nv == 0:
        option = "--locked-joints" if locked else "--robot"
        raise ConfigurationError(
            f"{option}: {robot.name!r} has no moving joint left (nv = 0): "
            "nothing to control"
        )
    if args.armature is not None:
        robot = robot.with_armature(args.armature)
    return robot


def _reference(args: argparse.Namespace, robot: RobotModel) -> Reference:
    """The reference ``--path`` or ``--reference`` asks for on ``robot``."""
    values: dict[str, Any] = args.reference
    if args.task_path is not None:
        if values:
            raise ConfigurationError(
                "--path: the task-space path is the reference; --reference (a "
                "joint sinusoid) cannot be given with it (pose=... in --path "
                "sets the arm's posture)"
            )
        return _task_reference(args.task_path, robot)
    try:
        return default_reference(
            robot,
            amplitude=values.get("amplitude", 0.1),
            frequency=values.get("frequency", 1.0),
            center=values.get("center"),
        )
    except ConfigurationError as error:
        raise ConfigurationError(f"--reference: {error}") from error


def _task_reference(values: dict[str, Any], robot: RobotModel) -> TaskSpaceReference:
    """The task-space reference of ``--path`` (what :func:`path_argument` read)."""
    values = dict(values)
    kind, frame = values.pop("kind"), values.pop("frame")
    pose = values.pop("pose", None)
    if isinstance(pose, str):
        poses = named_poses(robot)
        if pose not in poses:
            raise ConfigurationError(
                f"--path: {robot.name!r} has no pose {pose!r} (its named poses: "
                f"{', '.join(sorted(poses)) or 'none'}); give '[q1 q2 ...]'"
            )
        pose = poses[pose]
    common = {"pose": pose, "orientation": values.pop("orientation", False)}
    try:
        if kind == "circle":
            return TaskSpaceReference.circle(robot, frame, **values, **common)
        if kind == "line":
            duration = values.pop("move_time", 1.0)
            return TaskSpaceReference.line(
                robot, frame, **values, duration=duration, **common
            )
        points = np.asarray(values.get("points", []), dtype=float)
        if points.size % 3 or "times" not in values:
            raise ConfigurationError(
                "waypoints need points '[x1 y1 z1 x2 y2 z2 ...]' (3 N numbers, "
                "in m) and times '[t1 t2 ...]' (N, in s)"
            )
        return TaskSpaceReference.waypoints(
            robot, frame, points.reshape(-1, 3), values["times"], **common
        )
    except ConfigurationError as error:
        raise ConfigurationError(f"--path: {error}") from error


def _uncertainty(
    args: argparse.Namespace, robot: RobotModel, **fields: Any
) -> UncertaintyDistribution:
    """The uncertainty a command declares or draws, from its options.

    The one place the uncertainty options are read: ``--mass``,
    ``--friction`` or the absolute ``--viscous`` and ``--coulomb`` (a
    relative factor beside absolute bounds is refused: both would declare
    the same coefficients), ``--payload`` on ``--payload-frame`` (tool0 on
    the SCARA), and the command's own ``fields`` (a campaign's disturbance,
    noise, initial error; a box's inertia reading).
    """
    absolute = [
        option
        for option, bounds in (("--viscous", args.viscous), ("--coulomb", args.coulomb))
        if bounds is not None
    ]
    if absolute and args.friction is not None and args.friction > 0.0:
        raise ConfigurationError(
            f"--friction: a relative factor ({args.friction:g}) and "
            f"{' and '.join(absolute)} (absolute bounds) both declare the friction "
            "coefficients: give one (--friction 0, or leave it out, with "
            "absolute bounds)"
        )
    frame = None
    if args.payload_frame is not None and not args.payload > 0.0:
        # a frame alone declares nothing: the user meant a payload
        raise ConfigurationError(
            f"--payload-frame: {args.payload_frame!r} carries no payload; give "
            "--payload KG > 0 with it"
        )
    if args.payload > 0.0:
        frame = args.payload_frame or ("tool0" if args.robot in (None, SCARA) else None)
        if frame is None:
            raise ConfigurationError(
                "--payload-frame: give the frame that carries --payload on "
                f"{robot.name!r} (e.g. its tool or last link)"
            )
        if not robot.model.existFrame(frame):
            raise ConfigurationError(
                f"--payload-frame: {robot.name!r} has no frame {frame!r}"
            )
    return UncertaintyDistribution(
        mass=args.mass,
        friction=args.friction,
        payload_frame=frame,
        payload_mass=args.payload,
        viscous=args.viscous,
        coulomb=args.coulomb,
        **fields,
    )


def _robot_problem(
    args: argparse.Namespace,
    robot: RobotModel,
    uncertainty: UncertaintyDistribution,
    controllers: Sequence[str],
    true: RobotModel | None = None,
) -> TrackingProblem:
    """The study of ``robot`` the options ask for, designed as for_robot does."""
    return TrackingProblem.for_robot(
        robot,
        true,
        reference=_reference(args, robot),
        uncertainty=uncertainty,
        control_period=args.control_period,
        duration=args.duration,
        # a robot's study integrates as finely as its plant needs, unless told
        physics_step="auto" if args.physics_step is None else args.physics_step,
        controllers=controllers,
        options=RunOptions.from_arguments(args, RunOptions()),
        coulomb_model=args.coulomb_model,
    )


def _check_feasible(problem: TrackingProblem) -> None:
    """Refuse a reference the runs would refuse, with a centre that fits."""
    error = problem.design.infeasibility_error(torque=problem.effort_limits)
    if error is not None:
        refusal = with_proposal(
            error, problem.design.basis, problem.reference, problem.effort_limits
        )
        raise ConfigurationError(f"--reference: {refusal}") from refusal


def _shows_warnings(args: argparse.Namespace) -> bool:
    """Whether ``main`` shows the command's warnings itself (robot commands)."""
    return args.command in ("design", "track") or (
        args.command in ROBOT_COMMANDS and args.robot is not None
    )


@contextmanager
def _warnings_after(active: bool) -> Iterator[None]:
    """Show the warnings raised inside, once each, as lines on stderr, at the end.

    Only when the command succeeds: a refusal is its one line, not the design
    warnings that led to it (the refusal says the same).
    """
    if not active:
        yield
        return
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    raised = dict.fromkeys(f"{type(w.message).__name__}: {w.message}" for w in caught)
    for line in raised:
        print(f"{PROG}: warning: {line}", file=sys.stderr)


def _design(args: argparse.Namespace) -> int:
    names = _distinct(args.controllers)
    robot = _load_robot(args)
    problem = _robot_problem(args, robot, _uncertainty(args, robot), names)
    _check_run(problem, "--duration, --control-period")
    print(problem.design)
    error = problem.design.infeasibility_error(torque=problem.effort_limits)
    if error is not None:
        refusal = with_proposal(
            error, problem.design.basis, problem.reference, problem.effort_limits
        )
        print(f"\nA run would be refused: {refusal}")
    return 0


def _track(args: argparse.Namespace) -> int:
    names = _distinct(args.controllers)
    _check_json(args.json)
    plot = _campaign_plot(args)
    _distinct_outputs([("--json", args.json), ("--plot", plot)])
    robot = _load_robot(args)
    declared = _uncertainty(args, robot)
    true = declared_member(robot, declared, args.true_arm)
    problem = _robot_problem(args, robot, declared, names, true)
    _check_run(problem, "--duration, --control-period")
    _check_feasible(problem)
    result = run_track(problem, names)
    report = _report_stream(args.json)
    print(format_track(result), file=report)
    print(
        f"{len(names)} run{'s' * (len(names) > 1)} of {problem.duration:g} s "
        "simulated together in "
        f"{result.seconds:.2f} s",
        file=report,
    )
    if args.json is not None:
        _write_json(args.json, track_to_json(result))
    if plot is not None:
        from robust_ctrl.visualization.plots import iae_bars

        figure = iae_bars(
            {run.name: run.metrics.iae for run in result.runs if run.metrics},
            robot=problem.nominal,
            conditions=f"{problem.nominal.name}, {problem.duration:g} s at "
            f"{problem.control_period:g} s",
        )
        with _writing("--plot", plot), atomic_write(plot, "wb") as handle:
            figure.savefig(handle, format="png", dpi=120)
        print(f"wrote {plot}", file=report)
    return 0


def _readings(args: argparse.Namespace) -> int:
    _check_json(args.json)
    wanted = _distinct(args.readings, "--readings")
    chosen = [r for r in ALL_READINGS if r.name in wanted]
    for reading in chosen:
        _check_run(reading.paper_scenario(args.duration, args.engine))
    progress = _progress(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = run_readings(
            chosen, duration=args.duration, engine=args.engine, progress=progress
        )
    report = _report_stream(args.json)
    print(format_readings(result), file=report)
    # the simulator's warnings, once each, under the table they qualify
    raised = dict.fromkeys(f"{type(w.message).__name__}: {w.message}" for w in caught)
    if raised:
        print("\nWarnings the runs raised:", file=report)
        print("\n".join(f"  {line}" for line in raised), file=report)
    if args.json is not None:
        _write_json(args.json, readings_to_json(result))
    return 0


def _urdf(args: argparse.Namespace) -> int:
    check_output_file(args.path, "PATH")
    with _writing("PATH", args.path):
        print(write_scara_urdf(args.path))
    return 0


_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "design": _design,
    "track": _track,
    "benchmark": _benchmark,
    "readings": _readings,
    "montecarlo": _montecarlo,
    "robustness": _robustness,
    "urdf": _urdf,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``robust-ctrl`` console script.

    Args:
        argv: The arguments after the program name; ``sys.argv[1:]`` when None.

    Returns:
        The exit status: 0 on success, 2 on a refused command line or
        configuration (one line on stderr), 1 on a bug (its traceback and a
        line saying it is one), 3 when a campaign's executor lost draws (one
        line; ``--resume`` runs them), 130 after Ctrl-C, 141 when stdout is
        closed early (``| head``).
    """
    parser, commands = _parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as error:
        return _fail(" ".join(str(error).split()))
    if getattr(args, "control_period", 0.0) is None:
        args.control_period = (
            DEFAULT_CONTROL_PERIOD
            if args.robot is not None
            else PaperScenario().control_period
        )
    try:
        with _warnings_after(_shows_warnings(args)):
            return _COMMANDS[args.command](args)
    except CampaignIncomplete as error:
        print(f"{PROG}: error: {_one_line(str(error), {})}", file=sys.stderr)
        return EXIT_INCOMPLETE
    except KeyboardInterrupt:
        saved = ""
        if args.command == "montecarlo" and args.out.exists():
            saved = f"; the finished draws are in {args.out} (--resume continues)"
        print(f"{PROG}: interrupted{saved}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except RobustCtrlError as error:
        return _fail(_one_line(str(error), _option_names(commands[args.command])))
    except BrokenPipeError:
        # the reader left (``| head``): not a bug; stdout is pointed at
        # /dev/null so that the interpreter's own flush at exit stays quiet
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except OSError as error:
        if not _on_user_path(error, args):
            return _bug(error)
        return _fail(_one_line(str(error), _option_names(commands[args.command])))
    except Exception as error:  # anything else is a bug: shown whole
        return _bug(error)


#: Errors of the machine rather than of the toolkit, whatever the path:
#: no space left, a quota, a file-size limit.
_MACHINE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})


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
