"""The bounds the paper's robust gains must exceed, estimated along a reference.

SMC needs k above the model mismatch (eq. 24-25); PD-SMC needs k above
|rho(t)|, rho = M ddq_r + C dq_r + G + F (eq. 20-21, Theorem 1). Both depend
on the true plant, which a real user does not have: these estimates are for
studies like the paper's, where the true plant is known to the simulation.
On the reference (e = de = 0) dq_r = dq_d and ddq_r = ddq_d.
"""

from __future__ import annotations

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.model.nominal import NominalModel
from robust_ctrl.model.plant import Plant
from robust_ctrl.reference.base import Reference


def rho_along_reference(plant: Plant, reference: Reference, times: FloatArray):
    """rho(t) of eq. (21) on the reference, shape (T, nv), in N m.

    Args:
        plant: The true plant (friction and disturbance included).
        reference: Desired trajectory.
        times: Sample times, shape (T,), in s.

    Returns:
        ``M ddq_d + C dq_d + G + F(dq_d) + tau_d`` at each time.
    """
    rows = []
    for t in times:
        r = reference.sample(float(t))
        rows.append(plant.required_torque(float(t), r.q, r.dq, r.ddq))
    return np.array(rows)


def mismatch_along_reference(
    plant: Plant, nominal: NominalModel, reference: Reference, times: FloatArray
) -> FloatArray:
    """True minus nominal inverse dynamics on the reference, shape (T, nv), N m.

    This is what SMC's switching term must dominate once on the surface.
    """
    rows = []
    for t in times:
        r = reference.sample(float(t))
        true = plant.required_torque(float(t), r.q, r.dq, r.ddq)
        rows.append(true - nominal.inverse_dynamics_with_friction(r.q, r.dq, r.ddq))
    return np.array(rows)
