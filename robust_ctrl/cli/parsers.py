"""The pieces of the command line several commands share.

The parser class that refuses a line by raising, the bounds several
commands' options share, and the option groups: the paper's scenario, the
controllers, the spec, the progress bar, the robot options, the declared
uncertainty and a robot command's run.
"""

from __future__ import annotations

import argparse
import difflib
import re
from collections.abc import Iterable, Sequence
from typing import Any, NoReturn

from robust_ctrl.caps import MAX_DURATION, MAX_PAYLOAD
from robust_ctrl.cli.arguments import (
    MODEL_DATA_OPTIONS,
    armature_argument,
    fraction,
    friction_bounds_argument,
    model_data_argument,
    non_negative,
    path,
    path_argument,
    positive,
    reference_argument,
    spec_argument,
)
from robust_ctrl.cli.robot import SCARA
from robust_ctrl.cli.run_options import add_run_options
from robust_ctrl.closed_loop.problem import DEFAULT_CONTROL_PERIOD
from robust_ctrl.controllers.registry import controller_names, label
from robust_ctrl.engine.options import RunOptions
from robust_ctrl.model.uncertainty import DEFAULT_FRICTION
from robust_ctrl.paper.scenario import PaperScenario

PROG = "robust-ctrl"
#: What argparse takes for a negative number rather than an option. Its own
#: pattern knows plain decimals only, so "--control-period -1e-4" or
#: "--duration -inf" were refused as "expected one argument" instead of
#: reaching the option's validator, which states the range it expects. A
#: pair such as "--viscous -1,1" is a value too.
NEGATIVE_NUMBER = re.compile(
    r"^-(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?(?:,.*)?$|^-(?:inf|infinity|nan)$",
    re.IGNORECASE,
)


class UsageError(Exception):
    """A command line argparse refused; the message names the option."""


def nearest(word: str, candidates: Iterable[str]) -> str | None:
    """The candidate closest to a mistyped ``word``, or None if none is close.

    Closeness is difflib's ratio (matching characters over length), at
    least 0.6: ``--contoller`` finds ``--controllers``, ``trak`` ``track``.
    """
    matches = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return matches[0] if matches else None


class Parser(argparse.ArgumentParser):
    """An argparse parser that raises its error instead of exiting.

    :func:`~robust_ctrl.cli.main.main` prints it as one line (argparse would
    add the usage). A mistyped option, command or choice is answered with
    the nearest one the parser knows (``did you mean --controllers?``).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def parse_known_args(  # type: ignore[override]
        self,
        args: Sequence[str] | None = None,
        namespace: argparse.Namespace | None = None,
    ) -> tuple[argparse.Namespace, list[str]]:
        """Parse as argparse does, refusing an unknown option by its nearest.

        A command's parser refuses it itself: the top-level parser, which
        argparse leaves to report a command's leftovers, knows none of the
        command's options.

        Raises:
            UsageError: On an option this parser does not know, naming the
                nearest it does when one is close.
        """
        parsed, extras = super().parse_known_args(args, namespace)
        for extra in extras:
            if extra.startswith("-") and not self._negative_number_matcher.match(extra):
                option = extra.partition("=")[0]
                known = [o for o in self._option_string_actions if o.startswith("--")]
                guess = nearest(option, known)
                raise UsageError(
                    f"unrecognized option {option}"
                    + (f"; did you mean {guess}?" if guess else "")
                )
        return parsed, extras

    def _check_value(self, action: argparse.Action, value: Any) -> None:
        """Refuse a value not among ``action``'s choices, naming the nearest.

        argparse's own check, which lists the choices, with the closest one
        added; it sees the commands' names too (a sub-command is a choice).
        """
        try:
            super()._check_value(action, value)
        except argparse.ArgumentError as error:
            choices = {str(c): c for c in action.choices or ()}
            guess = nearest(str(value), choices)
            if guess is None:
                raise
            raise argparse.ArgumentError(
                action, f"{error.message}; did you mean {choices[guess]!r}?"
            ) from None

    def error(self, message: str) -> NoReturn:
        """Raise the refusal for ``main`` to print.

        Raises:
            UsageError: Always, with argparse's message.
        """
        raise UsageError(message)


def add_scenario(
    parser: argparse.ArgumentParser, defaults: PaperScenario, recording: bool = True
) -> None:
    """The paper scenario's ``--duration``, ``--coulomb-model`` and run options.

    Args:
        parser: The command's parser.
        defaults: The scenario the command runs unless told.
        recording: Whether to offer ``--record`` and ``--record-every``.
    """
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
    add_run_options(parser, defaults.options, recording)


def add_controllers(
    parser: argparse.ArgumentParser, default: Sequence[str] | None = None
) -> None:
    """``--controllers``, among the laws registered when the parser is built.

    Args:
        parser: The command's parser.
        default: The controllers run unless told; every registered one when
            None.
    """
    names = controller_names()
    chosen = names if default is None else tuple(default)
    parser.add_argument(
        "--controllers",
        nargs="+",
        default=list(chosen),
        choices=names,
        metavar="NAME",
        help="controllers to run, by key, among "
        + ", ".join(f"{name} ({label(name)})" for name in names)
        + " "
        "(default: " + ("all" if chosen == names else " ".join(chosen)) + ")",
    )


def add_spec(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup, default: str
) -> None:
    """``--spec``, judged on every run; ``default`` says what runs without it."""
    parser.add_argument(
        "--spec",
        type=spec_argument,
        metavar="KEY=VALUE,...",
        help="what a run must achieve, judged on every run (montecarlo: a "
        "row's verdict, spec_value, spec_reason; track: a verdict per law): "
        "max_error (rad, m for a prismatic "
        "joint), settle_time (s), max_saturation (fraction of the time at an "
        "effort limit), limits (true/false); a value is a number or a per-joint "
        "list in brackets, items separated by spaces or ';', quoted for the "
        "shell, e.g. "
        "--spec 'max_error=[0.01 0.01 0.002 0.01],settle_time=1,max_saturation=0.05'; "
        f"a clause not given is not judged (default: {default})",
    )


def add_progress(parser: argparse._ActionsContainer) -> None:
    """``--no-progress``."""
    parser.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar (it is shown on stderr only when stderr is a terminal)",
    )


def robot_options() -> Parser:
    """The robot options every robot command shares (an argparse parent).

    Options of the arm and its reference go here; the declared or drawn
    uncertainty (``--mass``, ``--friction``, ``--payload``) is each command's,
    read by :func:`~robust_ctrl.cli.robot.uncertainty_from`.
    """
    parent = Parser(add_help=False)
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


def add_friction(group: argparse._ArgumentGroup, relative: str) -> None:
    """``--friction`` (relative, as ``relative`` says), ``--viscous``, ``--coulomb``.

    Read by :func:`~robust_ctrl.cli.robot.uncertainty_from` alone, which
    refuses a relative factor beside absolute bounds.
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
    add_model_data(group)


def add_model_data(group: argparse._ArgumentGroup) -> None:
    """The options of the true arm's stiction and motors (:data:`MODEL_DATA_OPTIONS`).

    Read by :func:`~robust_ctrl.cli.robot.uncertainty_from` into the
    declared uncertainty's fields of the same names.
    """
    for option, what, unit in MODEL_DATA_OPTIONS:
        group.add_argument(
            option,
            type=model_data_argument,
            metavar="VALUE|LO,HI",
            help=f"the true arm's {what} in {unit}: one value, or LO,HI a range "
            "of the declared set (a campaign draws it uniformly, track's "
            "--true-arm heavy takes HI and light LO, robustness searches it); "
            "each a number or '[v1 v2 ...]' per joint, >= 0; the nominal the "
            "laws know keeps the model's (a URDF has none), as with --viscous "
            "and --coulomb (default: the model's, none)",
        )


def add_declared(parser: argparse.ArgumentParser) -> None:
    """The declared uncertainty set the design must hold (design, track)."""
    group = parser.add_argument_group("declared uncertainty (what the gains hold)")
    group.add_argument(
        "--mass",
        type=fraction,
        metavar="FRACTION",
        default=0.15,
        help="half-width of every link's mass factor, in [0, 1) (default %(default)s)",
    )
    add_friction(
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


def add_robot_run(parser: argparse.ArgumentParser, duration: float) -> None:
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
    add_run_options(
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


def robot_control_period(parser: argparse.ArgumentParser) -> None:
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
