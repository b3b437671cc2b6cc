"""The run options on the command line: the ``simulation`` group and reading it.

:class:`~robust_ctrl.engine.options.RunOptions` declares and validates the
options; this module is how a command line sets them, so that the engine
knows nothing of argparse.
"""

from __future__ import annotations

import argparse
from typing import get_args

from robust_ctrl.cli.arguments import count, positive, step_argument
from robust_ctrl.engine.options import (
    CoulombSign,
    Engine,
    Integrator,
    Recording,
    RunOptions,
)

#: The options the command line sets (the sensor and threads stay
#: library-only).
CLI_FIELDS = (
    "control_period",
    "physics_step",
    "step_tolerance",
    "max_substeps",
    "integrator",
    "coulomb_sign",
    "engine",
    "delay",
    "check_period",
    "divergence_speed",
    "record",
    "record_every",
)


def add_run_options(
    parser: argparse.ArgumentParser,
    defaults: RunOptions,
    recording: bool = True,
) -> None:
    """Add the run options to a command line, in a group ``simulation``.

    Adds ``--control-period --physics-step --step-tolerance --max-substeps
    --integrator --coulomb-sign --engine --delay --no-check-period
    --divergence-speed`` and, with ``recording``, ``--record --record-every``;
    a value out of range makes the parser refuse the line with one message.
    Read them back with :func:`run_options_from`.

    Args:
        parser: The command's parser.
        defaults: The options the command runs with unless told, shown in
            the help.
        recording: Whether to offer ``--record`` and ``--record-every``; a
            command that fixes what it records, as a campaign does, leaves
            them out.
    """
    group = parser.add_argument_group("simulation")
    group.add_argument(
        "--control-period",
        type=positive(),
        default=defaults.control_period,
        metavar="SECONDS",
        help="zero-order-hold control period in s (default %(default)s)",
    )
    group.add_argument(
        "--physics-step",
        type=step_argument,
        default=defaults.physics_step,
        metavar="SECONDS|auto",
        help="integration step in s, the control period a whole multiple "
        "of it, or 'auto': Dormand-Prince 5(4) substeps chosen per control "
        "period to meet --step-tolerance (default: "
        + (
            "the control period"
            if defaults.physics_step is None
            else f"{defaults.physics_step}"
        )
        + ")",
    )
    group.add_argument(
        "--step-tolerance",
        type=positive(),
        nargs=2,
        default=defaults.step_tolerance,
        metavar=("Q_TOL", "DQ_TOL"),
        help="with --physics-step auto, the error allowed per control "
        "period on q (rad or m) and dq (rad/s or m/s) (default "
        f"{defaults.step_tolerance[0]:g} {defaults.step_tolerance[1]:g})",
    )
    group.add_argument(
        "--max-substeps",
        type=count(1),
        default=defaults.max_substeps,
        metavar="N",
        help="with --physics-step auto, most substeps per control period "
        "(default %(default)s)",
    )
    group.add_argument(
        "--integrator",
        choices=get_args(Integrator),
        default=defaults.integrator,
        help="fixed-step integrator (default %(default)s)",
    )
    group.add_argument(
        "--coulomb-sign",
        choices=get_args(CoulombSign),
        default=defaults.coulomb_sign,
        help="Coulomb friction sign taken at every RK4 stage or held over "
        "each physics step (default %(default)s)",
    )
    group.add_argument(
        "--engine",
        choices=get_args(Engine),
        default=defaults.engine,
        help="physics engine: compiled, numpy, or compiled where it can "
        "(default %(default)s; same numbers)",
    )
    group.add_argument(
        "--delay",
        type=count(0),
        default=defaults.delay,
        metavar="PERIODS",
        help="control periods between measurement and actuation (default %(default)s)",
    )
    group.add_argument(
        "--no-check-period",
        dest="check_period",
        action="store_false",
        default=defaults.check_period,
        help="do not warn when the control period exceeds the estimated "
        "zero-order-hold stability limit",
    )
    group.add_argument(
        "--divergence-speed",
        type=positive(),
        default=defaults.divergence_speed,
        metavar="RAD_PER_S",
        help="joint speed in rad/s (m/s) beyond which a run counts as "
        "diverged (default %(default)s)",
    )
    if not recording:
        return
    group.add_argument(
        "--record",
        choices=get_args(Recording),
        default=defaults.record,
        help="keep the full log, or only metrics and final state in "
        "constant memory (default %(default)s)",
    )
    group.add_argument(
        "--record-every",
        type=count(1),
        default=defaults.record_every,
        metavar="K",
        help="with --record full, keep every K-th control instant and the "
        "last (default %(default)s)",
    )


def run_options_from(namespace: argparse.Namespace, defaults: RunOptions) -> RunOptions:
    """The run options a parsed command line asks for.

    Args:
        namespace: What ``parser.parse_args()`` returned, on a parser given
            :func:`add_run_options`; options it lacks keep ``defaults``.
        defaults: The options the command line starts from.

    Returns:
        ``defaults`` with the options the line sets.

    Raises:
        ConfigurationError: If the options do not fit together (e.g. a
            control period that is not a multiple of the physics step).
    """
    given = {
        name: getattr(namespace, name)
        for name in CLI_FIELDS
        if hasattr(namespace, name)
    }
    if "step_tolerance" in given:
        given["step_tolerance"] = tuple(given["step_tolerance"])
    return defaults.replace(**given)
