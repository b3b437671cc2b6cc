"""What the commands run, as the options ask, checked before the first step.

A refusal found only once the runs are under way would cost their time, or,
in a campaign, be a row of every draw; so what the runs would refuse is
refused here, naming the option.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from robust_ctrl.cli.run_options import run_options_from
from robust_ctrl.closed_loop.inputs import instants_of
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.paper.scenario import PaperScenario


def paper_scenario(args: argparse.Namespace, **fields: Any) -> PaperScenario:
    """The paper scenario the options ask for, ``fields`` the command's own.

    Raises:
        ConfigurationError: If the run options do not fit together.
    """
    options = run_options_from(args, PaperScenario().options)
    return PaperScenario(
        duration=args.duration,
        options=options,
        coulomb_model=args.coulomb_model,
        **fields,
    )


def check_run(
    scenario: PaperScenario | TrackingProblem, options: str = "--duration"
) -> None:
    """Refuse a duration or delay the runs would refuse, before any starts.

    A campaign's draws would each fail on it, and be rows saying so.

    Args:
        scenario: What will run.
        options: The options that set the duration and period, for the message.

    Raises:
        ConfigurationError: Naming ``options`` or ``--delay``.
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


def check_spec(spec: TrackingSpec | None, duration: float, nv: int) -> None:
    """Refuse a spec no run of ``duration`` s on ``nv`` joints can be judged by.

    Raises:
        ConfigurationError: Naming ``--spec``.
    """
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


def distinct(names: Sequence[str], option: str = "--controllers") -> tuple[str, ...]:
    """``names``, refused if one is given twice.

    Raises:
        ConfigurationError: Naming ``option`` and the names given twice.
    """
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigurationError(f"{option}: {', '.join(twice)} given twice")
    return tuple(names)


def wants_progress(args: argparse.Namespace) -> bool:
    """Whether to show a progress bar; checks tqdm when it will.

    Raises:
        ConfigurationError: If the bar would show and tqdm is missing.
    """
    if args.no_progress or not sys.stderr.isatty():
        return False
    if importlib.util.find_spec("tqdm") is None:
        raise ConfigurationError(
            "the progress bar needs tqdm: pip install tqdm, or pass --no-progress"
        )
    return True
