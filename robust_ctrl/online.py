"""The toolkit's control laws inside a user's own loop (a robot, MuJoCo, ...).

:class:`OnlineController` is the controller half of :func:`simulate`: given
the time and the measured state it builds the :class:`TrackingState` the
simulator would build, moves the law's adaptive or integral state forward by
the time since the previous call, and returns the torque. A user's loop, here
MuJoCo at 10 kHz (it makes no actuators from a URDF: the torque goes to
``qfrc_applied``)::

    import mujoco
    from robust_ctrl import AdaptivePDSMC, OnlineController
    from robust_ctrl import load_scara, paper_reference

    reference = paper_reference()
    online = OnlineController(AdaptivePDSMC(4), reference, load_scara())
    model = mujoco.MjModel.from_xml_path("urdf/scara.urdf")
    model.opt.timestep = 1e-4
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = reference.sample(0.0).q, reference.sample(0.0).dq
    for k in range(10_000):  # 1 s
        data.qfrc_applied[:] = online(k * 1e-4, data.qpos, data.qvel)
        mujoco.mj_step(model, data)

Called at the times ``k T`` with the states of a :func:`simulate` run and
``control_period=T``, it returns that run's torques bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from robust_ctrl._validation import FloatArray, as_positive, as_vector, check_type
from robust_ctrl.controllers.base import Controller, TrackingState
from robust_ctrl.model import RobotModel
from robust_ctrl.reference import Reference

#: Relative tolerance on the time between calls when ``control_period`` is
#: given: times ``k T`` differ from ``T`` by rounding only, about ``k`` units
#: of 2.2e-16 relative, so this admits a billion periods and no real jitter.
PERIOD_TOLERANCE = 1e-6


class OnlineController:
    """A law, a reference and a model, called once per control instant.

    At call ``k`` (time ``t_k``, measured ``q_k``, ``v_k``) it does what
    :func:`robust_ctrl.simulation.simulate` does at control instant ``k``:

        x_k = (t_k, q_k, v_k, r(t_k), e = q_d ⊖ q_k, de = dq_d - v_k)
        law.advance(x_{k-1}, t_k - t_{k-1})     # not on the first call, nor
                                                # when t_k == t_{k-1}
        tau_k = law.compute(x_k)

    (the simulator advances right after computing; doing it at the next call,
    once the elapsed time is known, is the same operations in the same
    order). ``e = pin.difference(model, q, q_d)``, so continuous joints
    (nq != nv) are handled as in the simulator.

    The law is reset on construction, as :func:`simulate` resets it.

    Args:
        law: The control law; must have ``law.nv == model.nv``.
        reference: Desired trajectory; ``reference.nq == model.nq`` and
            ``reference.nv == model.nv``.
        model: The robot whose ``q``, ``v`` the loop measures: a
            :class:`RobotModel` or a bare ``pinocchio.Model`` (fixed base).
        control_period: When given, in s (> 0), the law advances by exactly
            this period at every call that moves time forward, and each such
            call must come ``control_period`` after the previous one (within
            a relative :data:`PERIOD_TOLERANCE`). Pass the simulator's
            ``control_period`` to reproduce a :func:`simulate` run bit for
            bit: its times ``k T`` are rounded, so ``t_k - t_{k-1}`` is
            seldom exactly ``T`` (992 of the first 1000 differences for
            T = 1e-3 s), and forward-Euler laws integrate that difference.
            None (default): the law advances by the elapsed ``t_k - t_{k-1}``,
            which suits a loop whose period jitters.

    Attributes:
        law: The control law.
        reference: The desired trajectory.
        model: The robot model.
        nq: Size of ``q``.
        nv: Size of ``v`` and of the torque.
        control_period: The fixed period, in s, or None.

    Raises:
        TypeError: If ``law``, ``reference`` or ``model`` is not of its type.
        ValueError: If the sizes of law, reference and model disagree, or
            ``control_period`` is not a finite number > 0.
        UnsupportedModelError: If the model has a floating base or mimic
            joints.
    """

    def __init__(
        self,
        law: Controller,
        reference: Reference,
        model: RobotModel | pin.Model,
        *,
        control_period: float | None = None,
    ) -> None:
        check_type("law", law, Controller, "robust_ctrl.Controller")
        check_type("reference", reference, Reference, "robust_ctrl.reference.Reference")
        check_type(
            "model",
            model,
            (RobotModel, pin.Model),
            "robust_ctrl.RobotModel or a pinocchio.Model",
            hint=" (load a URDF with RobotModel.from_urdf(path))",
        )
        robot = model if isinstance(model, RobotModel) else RobotModel(model)
        nq, nv = robot.nq, robot.nv
        if law.nv != nv:
            raise ValueError(f"law has nv = {law.nv}, model has nv = {nv}")
        if reference.nq != nq or reference.nv != nv:
            raise ValueError(
                f"reference has (nq, nv) = ({reference.nq}, {reference.nv}), "
                f"model has ({nq}, {nv})"
            )
        self.law = law
        self.reference = reference
        self.model = robot
        self.nq = nq
        self.nv = nv
        self.control_period = (
            None
            if control_period is None
            else as_positive("control_period", control_period)
        )
        self._pin_model = robot.model
        self._previous: TrackingState | None = None
        self.reset()

    def reset(self) -> None:
        """Reset the law and forget the previous call (the next is a first call)."""
        self.law.reset()
        self._previous = None

    def __call__(self, t: float, q: FloatArray, v: FloatArray) -> FloatArray:
        """Advance the law to ``t`` and return its torque there.

        Args:
            t: Time, in s; finite and not earlier than the previous call's.
            q: Measured configuration, shape (nq,); copied.
            v: Measured velocity, shape (nv,), in rad / s (m / s); copied.

        Returns:
            Joint torque, shape (nv,), in N m (N for prismatic joints); a
            fresh array.

        Raises:
            ValueError: If ``t`` is not finite or earlier than the previous
                call's (or, with ``control_period``, off the period), ``q``
                or ``v`` has the wrong shape or a non-finite entry, the
                reference is not finite at ``t``, or the law returns a torque
                of the wrong shape or a non-finite one. Nothing has changed
                when the arguments are at fault; a faulty torque is raised
                after the law has advanced to ``t``.
        """
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise ValueError(f"t must be a finite number, in s, got {t!r}") from None
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t}")
        previous = self._previous
        dt = 0.0
        if previous is not None:
            dt = t - previous.t
            if dt < 0.0:
                raise ValueError(
                    f"t must not be earlier than the previous call's t = "
                    f"{previous.t!r} s, got {t!r} s"
                )
            period = self.control_period
            if period is not None and dt > 0.0:
                if abs(dt - period) > PERIOD_TOLERANCE * period:
                    raise ValueError(
                        f"t must be control_period = {period!r} s after the "
                        f"previous call's t = {previous.t!r} s, got {t!r} s "
                        f"(dt = {dt!r} s); pass control_period=None to advance "
                        "by the elapsed time"
                    )
                dt = period
        # copies: a loop may hand in views it overwrites (MuJoCo's data.qpos)
        q = as_vector("q", q, self.nq).copy()
        v = as_vector("v", v, self.nv).copy()
        r = self.reference.sample(t)
        x = TrackingState(t, q, v, r, pin.difference(self._pin_model, q, r.q), r.dq - v)
        if previous is not None and dt > 0.0:
            self.law.advance(previous, dt)
        self._previous = x
        tau = np.array(self.law.compute(x), dtype=float)
        if tau.shape != (self.nv,):
            raise ValueError(
                f"law returned a torque of shape {tau.shape}, expected "
                f"({self.nv},), at t = {t!r} s"
            )
        if not np.all(np.isfinite(tau)):
            bad = int(np.flatnonzero(~np.isfinite(tau))[0])
            raise ValueError(
                f"law returned a non-finite torque {tau} (index {bad}) at t = {t!r} s"
            )
        return tau
