"""Where a reference sits on an arm: named poses and the default reference."""

from __future__ import annotations

from typing import cast

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from robust_ctrl._validation import (
    FloatArray,
    as_positive,
    as_vector,
    check_type,
)
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.reference.joint_space import (
    Sinusoid,
    Waveform,
)

#: What :func:`default_reference` takes as its centre: None (the middle of
#: each joint's range), a named pose of the model, or a configuration (nq,).
Center = str | ArrayLike | None


def named_poses(model: pin.Model | RobotModel) -> dict[str, FloatArray]:
    """The reference configurations a model carries, by name, each (nq,).

    example-robot-data's loader reads them from the robot's SRDF (e.g.
    ``"home"``, ``"arm_up"``, ``"standing"``) into
    ``model.referenceConfigurations``; locking joints keeps them, reduced.

    Args:
        model: The robot: a :class:`~robust_ctrl.model.RobotModel` or its
            Pinocchio model.

    Returns:
        Name -> configuration, for those of the model's size (nq,).
    """
    if isinstance(model, RobotModel):
        model = model.model
    check_type("model", model, pin.Model, "RobotModel or a pinocchio.Model")
    # the binding's map iterates over entries with .key() and .data()
    poses = {
        str(entry.key()): np.array(entry.data(), dtype=float)
        for entry in model.referenceConfigurations
    }
    return {name: q for name, q in poses.items() if q.shape == (model.nq,)}


def _center(model: pin.Model, center: Center) -> FloatArray:
    """The configuration (nq,) ``center`` names or gives, checked."""
    if isinstance(center, str):
        poses = named_poses(model)
        if center not in poses:
            known = ", ".join(sorted(poses)) or "none"
            raise ConfigurationError(
                f"center: the model has no pose {center!r} (its named poses: "
                f"{known}); give a configuration of shape ({model.nq},)"
            )
        return poses[center]
    q = as_vector("center", center, model.nq)
    if not pin.isNormalized(model, q, 1e-9):
        raise ConfigurationError(
            "center is not normalized (a quaternion or a unit complex of a "
            "joint does not have norm 1)"
        )
    return q


def default_reference(
    model: pin.Model | RobotModel,
    amplitude: ArrayLike = 0.1,
    frequency: float = 1.0,
    *,
    center: Center = None,
) -> Sinusoid:
    """The paper's sinusoid generalised to any fixed-base model.

    Joint 1 follows ``a sin(w t)``, the others ``a cos(w t)`` (as eq. 67-70)
    around ``center``: by default the middle of each joint's range where the
    range is finite and narrower than 4 pi, the neutral configuration
    otherwise (continuous joints). A scalar amplitude shrinks to a quarter
    of a narrow range; a per-joint one is taken as given.

    Args:
        model: The robot: a :class:`~robust_ctrl.model.RobotModel` or its
            Pinocchio model.
        amplitude: a, in rad (m for prismatic joints); > 0: a scalar or
            shape (nv,).
        frequency: w, in rad / s; > 0.
        center: Where the motion is centred: None (as above), the name of a
            pose the model carries (:func:`named_poses`), or a configuration
            of shape (nq,).

    Returns:
        The reference.

    Raises:
        TypeError: If ``model`` is neither.
        ConfigurationError: On a model without a moving joint, an
            amplitude that is not > 0 of shape (nv,), an unknown pose name,
            or a centre of the wrong shape.
    """
    if isinstance(model, RobotModel):
        model = model.model
    check_type("model", model, pin.Model, "RobotModel or a pinocchio.Model")
    if model.nv == 0:
        raise ConfigurationError(
            f"model {model.name!r} has no moving joint (nv = 0): a reference "
            "needs at least one"
        )
    frequency = as_positive("frequency", frequency)
    per_joint = np.ndim(amplitude) > 0
    if per_joint:
        amplitudes = as_vector("amplitude", amplitude, model.nv)
        if not np.all(amplitudes > 0.0):
            raise ConfigurationError(
                f"amplitude must be > 0 on every joint, got {amplitudes}"
            )
    else:
        amplitudes = np.full(model.nv, as_positive("amplitude", cast(float, amplitude)))
    origin = pin.neutral(model) if center is None else _center(model, center)
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq != joint.nv:
            continue
        for k in range(joint.nq):
            lo = model.lowerPositionLimit[joint.idx_q + k]
            up = model.upperPositionLimit[joint.idx_q + k]
            if np.isfinite(lo) and np.isfinite(up) and 0.0 < up - lo < 4.0 * np.pi:
                if center is None:
                    origin[joint.idx_q + k] = 0.5 * (lo + up)
                if not per_joint:
                    amplitudes[joint.idx_v + k] = min(
                        amplitudes[joint.idx_v + k], 0.25 * (up - lo)
                    )
    waveform: list[Waveform] = ["cos"] * model.nv
    waveform[0] = "sin"
    return Sinusoid(
        origin,
        amplitudes,
        frequency,
        0.0,
        model if model.nq != model.nv else None,
        waveform=waveform,
    )
