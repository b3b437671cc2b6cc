"""Digests of what a campaign's rows depend on: gains, models, references.

Each is SHA-256 over float64 bytes (Python's ``hash`` is salted per
process), so one study gives the same digests in every process: a resumed
campaign compares them with the rows it stored.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping

import numpy as np

from robust_ctrl.closed_loop.inputs import instants_of
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.model.model_data import MODEL_DATA, model_values
from robust_ctrl.model.robot_model import RobotModel


def gains_fingerprint(parameters: Mapping[str, object]) -> str:
    """A short digest of a controller's gains, the same in every process.

    The names and the float64 bytes (and shapes) of every parameter, in
    name order, go through SHA-256 (Python's ``hash`` is salted per
    process); a parameter that is not numeric enters by its ``repr``.

    Args:
        parameters: Constructor keyword arguments, e.g.
            ``problem.design.parameters("smc_sat")``.

    Returns:
        16 hexadecimal digits.
    """
    hashed = hashlib.sha256()
    for name in sorted(parameters):
        value = parameters[name]
        hashed.update(name.encode() + b"=")
        try:
            array = np.ascontiguousarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            hashed.update(b"repr:" + repr(value).encode())
        else:
            hashed.update(repr(array.shape).encode() + array.tobytes())
        hashed.update(b";")
    return hashed.hexdigest()[:16]


#: Most reference samples a study's fingerprint takes: every control
#: instant of a run up to this many, else this many evenly spread.
REFERENCE_SAMPLES = 4097


def digest(*parts: object) -> str:
    """16 hexadecimal digits of SHA-256 over ``parts`` (arrays by their bytes)."""
    return gains_fingerprint({f"{i:04d}": part for i, part in enumerate(parts)})


def model_fingerprint(robot: RobotModel) -> str:
    """A digest of what a simulation reads of a robot model.

    Its joints' kinds and placements, its links' inertias, its limits,
    armature, friction, stiction and motors (every
    :data:`~robust_ctrl.model.model_data.MODEL_DATA` value, so a declared
    Fs = h or an ideal motor digests as none declared: they simulate alike):
    two models with the same digest simulate alike. Geometry is not
    simulated and does not enter.
    """
    model = robot.model
    inertias = [
        np.concatenate([[i.mass], i.lever, np.asarray(i.inertia).ravel()])
        for i in model.inertias
    ]
    placements = [np.asarray(p.homogeneous) for p in model.jointPlacements]
    return digest(
        "|".join(j.shortname() for j in model.joints),
        np.array(inertias),
        np.array(placements),
        model.effortLimit,
        model.velocityLimit,
        model.lowerPositionLimit,
        model.upperPositionLimit,
        model.armature,
        robot.viscous,
        robot.coulomb,
        np.asarray(model.gravity.linear),
        *(model_values(robot, name) for name in MODEL_DATA if name != "armature"),
    )


def reference_fingerprint(base: TrackingProblem) -> str:
    """A digest of the reference as the runs see it: q, dq, ddq at its instants.

    The control instants of the run, or :data:`REFERENCE_SAMPLES` of them
    evenly spread over a longer one.
    """
    n = instants_of(base.duration, base.options.control_period)
    count = min(n + 1, REFERENCE_SAMPLES)
    times = np.linspace(0.0, n * base.options.control_period, count)
    return digest(*base.reference.sample_many(times))
