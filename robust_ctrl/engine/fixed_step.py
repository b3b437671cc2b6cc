"""One fixed physics step of the runs of one plant, in numpy around ``pin.aba``.

The Python engine's step (:class:`~robust_ctrl.engine.physics.PythonPhysics`), and
the stages of the automatic step (:mod:`robust_ctrl.engine.auto_step`): the one
place where the plant's friction and disturbance enter an acceleration.

A joint with a Stribeck curve slides against h + (Fs - h) exp(-(dq / vs)^2)
in the Coulomb term's direction (sgn or tanh); under ``"per_step"`` the whole
term, magnitude included, is that of the step's start, under
``"per_stage"`` each stage's. A fixed step has no static band: a joint at
rest feels sgn(0) = 0 and moves off (sticking needs the automatic step's
events, :mod:`robust_ctrl.engine.friction_events`).
"""

from __future__ import annotations

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.engine.options import CoulombSign, Integrator
from robust_ctrl.model.plant import Plant


class PlantStep:
    """One fixed step of the runs of one plant, in numpy around ``pin.aba``.

    A batch of one is integrated on its row as plain vectors (``pin.aba``
    directly), which spares the per-stage bookkeeping of a batch. The
    accelerations are :meth:`Plant.acceleration`'s, without its per-call
    checks (the loop checks states once per period); a test holds the two
    together.

    Args:
        plant: The true robot of these runs.
        step: Integration step h, in s.
        integrator: ``"rk4"`` or ``"semi_implicit_euler"``.
        coulomb_sign: ``"per_stage"`` or ``"per_step"``.
        single: One run, stepped as vectors of shape (n,) rather than (1, n).
    """

    def __init__(
        self,
        plant: Plant,
        step: float,
        integrator: Integrator,
        coulomb_sign: CoulombSign,
        single: bool,
    ) -> None:
        self.dynamics = plant.dynamics
        self.h = step
        self.rk4 = integrator == "rk4"
        self.hold_sign = coulomb_sign == "per_step"
        self.viscous = plant.friction.viscous
        self.coulomb = plant.friction.coulomb
        self.direction = plant.friction.coulomb_direction
        self.friction = plant.friction
        #: Joints with a Stribeck curve (none in the paper's model).
        self.stribeck = plant.friction.stribeck_joints
        self.disturbance = plant.disturbance
        self.single = single
        self.forward = (
            plant.dynamics.acceleration if single else plant.dynamics.acceleration_batch
        )
        self.euclidean = plant.dynamics.euclidean

    def integrate(self, Q: FloatArray, V: FloatArray) -> FloatArray:
        """Configurations reached from Q along V (row by row on Lie groups)."""
        if self.euclidean:
            return Q + V
        if self.single:
            return self.dynamics.integrate(Q, V)
        return np.array(
            [self.dynamics.integrate(q, v) for q, v in zip(Q, V, strict=True)]
        )

    def held_torque(self, tau: FloatArray, V: FloatArray) -> FloatArray:
        """Tau minus the Coulomb term at V (its Stribeck excess included)."""
        direction = self.direction(V)
        torque = tau - self.coulomb * direction
        if self.stribeck:
            self.less_stribeck(torque, V, direction)
        return torque

    def less_stribeck(
        self, torque: FloatArray, V: FloatArray, direction: FloatArray
    ) -> None:
        """Subtracts each Stribeck joint's excess at V times its direction.

        In place, entry by entry (``math.exp``), as the compiled engine does it.
        """
        excess = self.friction.stribeck_excess
        for i in self.stribeck:
            if self.single:
                torque[i] = torque[i] - excess(i, float(V[i])) * direction[i]
            else:
                for b in range(V.shape[0]):
                    extra = excess(i, float(V[b, i]))
                    torque[b, i] = torque[b, i] - extra * direction[b, i]

    def acceleration(self, t: float, Q: FloatArray, V: FloatArray, torque: FloatArray):
        """Accelerations; ``torque`` is tau minus any held Coulomb term."""
        applied = torque - self.viscous * V
        if not self.hold_sign:
            applied -= self.coulomb * self.direction(V)
            if self.stribeck:
                self.less_stribeck(applied, V, self.direction(V))
        if self.disturbance is not None:
            if self.single:
                applied -= self.disturbance(t, Q, V)
            else:
                applied -= np.array(
                    [self.disturbance(t, q, v) for q, v in zip(Q, V, strict=True)]
                )
        return self.forward(Q, V, applied)

    def step(
        self,
        t: float,
        Q: FloatArray,
        V: FloatArray,
        tau: FloatArray,
        h: float | None = None,
        middle: FloatArray | None = None,
        end: FloatArray | None = None,
    ):
        """(Q, V) one step h later under the held torques ``tau``.

        With a motor's lag (:mod:`robust_ctrl.engine.motor_step`) the torque
        varies over the step: ``tau`` is the one at its start, ``middle``
        and ``end`` those at its middle and end (RK4's stages 2-3 and 4;
        Euler takes the start's); ``h`` the step, ``self.h`` when None.
        """
        h = self.h if h is None else h
        torque = tau
        if self.hold_sign:
            torque = self.held_torque(tau, V)
            if middle is not None and end is not None:
                middle, end = self.held_torque(middle, V), self.held_torque(end, V)
        if middle is None or end is None:
            middle = end = torque
        if not self.rk4:  # semi-implicit Euler
            V_next = V + h * self.acceleration(t, Q, V, torque)
            return self.integrate(Q, h * V_next), V_next
        half, sixth = 0.5 * h, h / 6.0
        a1 = self.acceleration(t, Q, V, torque)
        V2 = V + half * a1
        a2 = self.acceleration(t + half, self.integrate(Q, half * V), V2, middle)
        V3 = V + half * a2
        a3 = self.acceleration(t + half, self.integrate(Q, half * V2), V3, middle)
        V4 = V + h * a3
        a4 = self.acceleration(t + h, self.integrate(Q, h * V3), V4, end)
        Q_next = self.integrate(Q, sixth * (V + 2.0 * (V2 + V3) + V4))
        return Q_next, V + sixth * (a1 + 2.0 * (a2 + a3) + a4)
