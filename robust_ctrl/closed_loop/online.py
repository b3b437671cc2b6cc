"""The toolkit's control laws inside a user's own loop (a robot, MuJoCo, ...).

:class:`OnlineController` is the controller half of :func:`simulate`: given
the time and the measured state it builds the :class:`TrackingState` the
simulator would build, moves the law's adaptive or integral state forward by
the time since the previous call, and returns the torque. A user's loop, here
MuJoCo at 10 kHz on the twin of the arm (:mod:`robust_ctrl.mujoco`: no
actuators, so the torque goes to ``qfrc_applied``, with the Coulomb friction
the toolkit's plant applies)::

    import mujoco
    import numpy as np
    from robust_ctrl import AdaptivePDSMC, OnlineController
    from robust_ctrl import load_scara, paper_reference
    from robust_ctrl.mujoco import mujoco_model

    robot, reference = load_scara(), paper_reference()
    online = OnlineController(AdaptivePDSMC(4), reference, robot)
    model = mujoco_model(robot, timestep=1e-4)
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = reference.sample(0.0).q, reference.sample(0.0).dq
    for k in range(10_000):  # 1 s
        tau = online(k * 1e-4, data.qpos, data.qvel)
        data.qfrc_applied[:] = tau - robot.coulomb * np.sign(data.qvel)
        mujoco.mj_step(model, data)

(:func:`robust_ctrl.mujoco.run_in_mujoco` is that loop for a problem's law,
on any arm.)

Called at the times ``k T`` with the states of a :func:`simulate` run and
``control_period=T``, it returns that run's torques bit for bit when it
clips as the run's plant did (``clip=False`` for a run without effort
limits; :meth:`TrackingProblem.online` clips by default, whatever the
problem's ``effort_limits``).

On hardware it never integrates more than ``max_step`` in one call (a stalled
loop is refused, or clamped on request), clips the torque to the model's
effort limits by default, counting what it clipped, and refuses a sample so
absurd that its error or torque is not finite before the law's state
integrates it, so that the next good sample goes on as if it never came.
"""

from __future__ import annotations

import math
import warnings
from typing import Literal

import numpy as np
import pinocchio as pin

from robust_ctrl._validation import FloatArray, as_positive, as_vector, check_type
from robust_ctrl.controllers.base import Controller, TrackingState
from robust_ctrl.errors import ConfigurationError, StallError, StallWarning
from robust_ctrl.model.plant import actuator_limits
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.reference.base import Reference

#: Relative tolerance on the time between calls when ``control_period`` is
#: given: times ``k T`` differ from ``T`` by rounding only, about ``k`` units
#: of 2.2e-16 relative, so this admits a billion periods and no real jitter.
PERIOD_TOLERANCE = 1e-6
#: ``max_step`` when ``control_period`` is given, in control periods.
MAX_STEP_PERIODS = 10
#: ``max_step`` without a ``control_period``, in s.
DEFAULT_MAX_STEP = 0.1
#: What an elapsed time beyond ``max_step`` does.
OnStall = Literal["raise", "clamp"]
ON_STALL: tuple[OnStall, ...] = ("raise", "clamp")


class OnlineController:
    """A law, a reference and a model, called once per control instant.

    At call ``k`` (time ``t_k``, measured ``q_k``, ``v_k``) it does what
    :func:`robust_ctrl.closed_loop.simulation.simulate` does at control instant ``k``::

        x_k = (t_k, q_k, v_k, r(t_k), e = q_d ⊖ q_k, de = dq_d - v_k)
        law.advance(x_{k-1}, t_k - t_{k-1})     # not on the first call, nor
                                                # when t_k == t_{k-1}
        tau_k = clip(law.compute(x_k), -limit, limit)

    (the simulator advances right after computing; doing it at the next call,
    once the elapsed time is known, is the same operations in the same
    order). ``e = pin.difference(model, q, q_d)``, so continuous joints
    (nq != nv) are handled as in the simulator.

    A stall (an elapsed time beyond ``max_step``) is refused by default: the
    law would integrate the whole gap, and after 5 s at rest a PID's integral
    or an adaptive gain has wound up beyond the actuators' limits (a PID with
    0.02 rad of error: 11 kN m on a 300 N m SCARA joint). Going on from a
    stall is the loop owner's decision (re-home, or :meth:`reset` and start
    again), so it is raised where it happened; ``on_stall="clamp"`` instead
    integrates only ``max_step`` and warns.

    The law is reset on construction, as :func:`simulate` resets it.

    Args:
        law: The control law; must have ``law.nv == model.nv``.
        reference: Desired trajectory; ``reference.nq == model.nq`` and
            ``reference.nv == model.nv``.
        model: The robot whose ``q``, ``v`` the loop measures: a
            :class:`RobotModel` or a bare ``pinocchio.Model`` (fixed base).
            Its ``effortLimit`` bounds the torque.
        control_period: When given, in s (> 0), each call that moves time
            forward must come a whole number ``n`` of periods after the
            previous one (within a relative :data:`PERIOD_TOLERANCE`; ``n > 1``
            when the loop missed instants), and the law advances by exactly
            ``n * control_period``. Pass the simulator's ``control_period`` to
            reproduce a :func:`simulate` run bit for bit: its times ``k T``
            are rounded, so ``t_k - t_{k-1}`` is seldom exactly ``T`` (992 of
            the first 1000 differences for T = 1e-3 s), and forward-Euler
            laws integrate that difference. None (default): the law advances
            by the elapsed ``t_k - t_{k-1}``, which suits a loop whose period
            jitters.
        max_step: Longest elapsed time between two calls the law integrates,
            in s; > 0 and, with a ``control_period``, at least one period.
            None (default): :data:`MAX_STEP_PERIODS` control periods when
            ``control_period`` is given, else :data:`DEFAULT_MAX_STEP`.
        on_stall: What a call more than ``max_step`` after the previous one
            does: ``"raise"`` (default) a :class:`StallError`, changing
            nothing; ``"clamp"``: the law advances by ``max_step`` only, with
            a :class:`StallWarning`.
        clip: Clip the torque to the model's effort limits, on the joints
            whose ``effortLimit`` is > 0 (0 means unknown: unlimited), as
            :meth:`Plant.saturate` does. False returns the law's torque.

    Attributes:
        law: The control law.
        reference: The desired trajectory.
        model: The robot model.
        nq: Size of ``q``.
        nv: Size of ``v`` and of the torque.
        control_period: The fixed period, in s, or None.
        max_step: The longest elapsed time integrated in one call, in s.
        on_stall: ``"raise"`` or ``"clamp"``.
        effort_limit: The clipping bounds, shape (nv,), in N m (N for
            prismatic joints), inf on unlimited joints; None when nothing is
            clipped (``clip=False`` or no joint has a limit).
        clipped_calls: Calls since construction or :meth:`reset` whose
            torque was clipped.
        last_clipped: Names of the degrees of freedom clipped at the latest
            call that clipped (empty until one does).

    Raises:
        TypeError: (:class:`~robust_ctrl.errors.RobustCtrlError`) If ``law``,
            ``reference`` or ``model`` is not of its type.
        ConfigurationError: (a ValueError) If the sizes of law, reference and
            model disagree, ``control_period`` or ``max_step`` is not a
            finite number > 0, ``max_step`` is shorter than the period, or
            ``on_stall`` is not one of :data:`ON_STALL`.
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
        max_step: float | None = None,
        on_stall: OnStall = "raise",
        clip: bool = True,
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
        check_type("clip", clip, bool, "bool")
        robot = model if isinstance(model, RobotModel) else RobotModel(model)
        nq, nv = robot.nq, robot.nv
        if law.nv != nv:
            raise ConfigurationError(f"law has nv = {law.nv}, model has nv = {nv}")
        if reference.nq != nq or reference.nv != nv:
            raise ConfigurationError(
                f"reference has (nq, nv) = ({reference.nq}, {reference.nv}), "
                f"model has ({nq}, {nv})"
            )
        if on_stall not in ON_STALL:
            raise ConfigurationError(
                f"on_stall must be one of {ON_STALL}, got {on_stall!r}"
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
        if max_step is None:
            self.max_step = (
                DEFAULT_MAX_STEP
                if self.control_period is None
                else MAX_STEP_PERIODS * self.control_period
            )
        else:
            self.max_step = as_positive("max_step", max_step)
        if self.control_period is not None and self.max_step < self.control_period:
            raise ConfigurationError(
                f"max_step must be at least control_period = "
                f"{self.control_period!r} s, got {self.max_step!r} s"
            )
        self.on_stall = on_stall
        self.effort_limit = actuator_limits(robot) if clip else None
        self._pin_model = robot.model
        self._previous: TrackingState | None = None
        self.clipped_calls = 0
        self.last_clipped: list[str] = []
        self.reset()

    def reset(self) -> None:
        """Reset the law, forget the previous call and zero the clipping count."""
        self.law.reset()
        self._previous = None
        self.clipped_calls = 0
        self.last_clipped = []

    def _roll_back(self, saved: FloatArray) -> str:
        """Put the law back in the state ``saved`` before a refused call.

        Returns:
            What the refusal left, to end its message: the law as the
            previous call left it, or, when that state cannot be restored
            (already non-finite, or a law whose :attr:`~Controller.state`
            does not round-trip through :meth:`~Controller.restore`), that
            :meth:`reset` is needed.
        """
        try:
            self.law.restore(saved)
        except ConfigurationError:
            pass
        else:
            if np.array_equal(self.law.state, saved):
                return (
                    "refused: the law's state is as the previous call left it, "
                    "so the next sample goes on from there"
                )
        return (
            "the law's state is lost (it cannot be put back as the previous "
            "call left it): call reset() before the next sample"
        )

    def _step(self, t: float, previous: float) -> float:
        """The time the law integrates from ``previous`` to ``t``, in s.

        Raises:
            ConfigurationError: If ``t`` is earlier than ``previous`` or, with
                a ``control_period``, not a whole number of periods after it.
            StallError: If ``t - previous`` exceeds ``max_step`` and
                ``on_stall`` is ``"raise"``.

        Warns:
            StallWarning: If it exceeds ``max_step`` and ``on_stall`` is
                ``"clamp"``.
        """
        dt = t - previous
        if dt < 0.0:
            raise ConfigurationError(
                f"t must not be earlier than the previous call's t = "
                f"{previous!r} s, got {t!r} s"
            )
        # the same rounding slack as the period check: 10 periods of k T
        # times can add to a hair above 10 T
        if dt > self.max_step * (1.0 + PERIOD_TOLERANCE):
            message = (
                f"t = {t!r} s comes {dt:.6g} s after the previous call's t = "
                f"{previous!r} s, more than max_step = {self.max_step!r} s "
                "(a stalled loop or a clock jump)"
            )
            if self.on_stall == "raise":
                raise StallError(
                    f"{message}: refused, nothing changed; call reset() to "
                    "start again, or pass on_stall='clamp' to integrate only "
                    "max_step",
                    t,
                    previous,
                    self.max_step,
                )
            warnings.warn(
                f"{message}: the law integrates max_step only",
                StallWarning,
                stacklevel=3,
            )
            return self.max_step
        period = self.control_period
        if period is None or dt == 0.0:
            return dt
        periods = max(1, round(dt / period))
        if abs(dt - periods * period) > PERIOD_TOLERANCE * periods * period:
            raise ConfigurationError(
                f"t must be a whole number of control_period = {period!r} s "
                f"after the previous call's t = {previous!r} s, got {t!r} s "
                f"(dt = {dt!r} s); pass control_period=None to advance by the "
                "elapsed time"
            )
        return periods * period

    def __call__(self, t: float, q: FloatArray, v: FloatArray) -> FloatArray:
        """Advance the law to ``t`` and return its torque there.

        Args:
            t: Time, in s; finite and not earlier than the previous call's.
            q: Measured configuration, shape (nq,); copied.
            v: Measured velocity, shape (nv,), in rad / s (m / s); copied.

        Returns:
            Joint torque, shape (nv,), in N m (N for prismatic joints),
            within ``effort_limit``; a fresh array.

        Raises:
            ConfigurationError: (a ValueError) If ``t`` is not finite or
                earlier than the previous call's (or, with
                ``control_period``, off the period), ``q`` or ``v`` has the
                wrong shape or a non-finite entry, the tracking error ``e``
                or ``de`` is not finite (a sample so absurd that it
                overflows, e.g. q = -1.7e308), the reference is not finite at
                ``t``, or the law returns a torque of the wrong shape or a
                non-finite one. Nothing has changed when the arguments are
                at fault. A faulty torque is refused with the law put back
                as the previous call left it, so that the next good sample
                gives what it would have given had the refused call never
                come; where that state cannot be put back (it was already
                lost) the message says to call :meth:`reset`.
            StallError: If ``t`` is more than ``max_step`` after the previous
                call's and ``on_stall`` is ``"raise"``; nothing has changed.

        Warns:
            StallWarning: Instead of the StallError, with ``on_stall="clamp"``.
        """
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise ConfigurationError(
                f"t must be a finite number, in s, got {t!r}"
            ) from None
        if not math.isfinite(t):
            raise ConfigurationError(f"t must be finite, got {t}")
        # copies: a loop may hand in views it overwrites (MuJoCo's data.qpos)
        q = as_vector("q", q, self.nq).copy()
        v = as_vector("v", v, self.nv).copy()
        previous = self._previous
        dt = 0.0 if previous is None else self._step(t, previous.t)
        r = self.reference.sample(t)
        with np.errstate(over="ignore", invalid="ignore"):
            e, de = pin.difference(self._pin_model, q, r.q), r.dq - v
        # refused before the law sees it: advancing on it would carry the
        # overflow into an integral or an adaptive gain for good
        for name, error, measured, values in (("e", e, "q", q), ("de", de, "v", v)):
            if not np.all(np.isfinite(error)):
                bad = int(np.flatnonzero(~np.isfinite(error))[0])
                raise ConfigurationError(
                    f"the tracking error {name} is not finite at index {bad} at "
                    f"t = {t!r} s ({measured}[{bad}] = {values[bad]!r} overflows "
                    "it): an absurd sample, refused, nothing changed"
                )
        x = TrackingState(t, q, v, r, e, de)
        saved = self.law.state.copy()
        if previous is not None and dt > 0.0:
            self.law.advance(previous, dt)
        with np.errstate(over="ignore", invalid="ignore"):
            tau = np.array(self.law.compute(x), dtype=float)
        fault = None
        if tau.shape != (self.nv,):
            fault = (
                f"law returned a torque of shape {tau.shape}, expected "
                f"({self.nv},), at t = {t!r} s"
            )
        elif not np.all(np.isfinite(tau)):
            bad = int(np.flatnonzero(~np.isfinite(tau))[0])
            fault = (
                f"law returned a non-finite torque {tau} (index {bad}) at t = {t!r} s"
            )
        if fault is not None:
            raise ConfigurationError(f"{fault}; {self._roll_back(saved)}")
        self._previous = x
        limit = self.effort_limit
        if limit is not None:
            beyond = np.abs(tau) > limit
            if beyond.any():
                self.clipped_calls += 1
                names = self.model.dof_names
                self.last_clipped = [names[j] for j in np.flatnonzero(beyond)]
                np.clip(tau, -limit, limit, out=tau)
        return tau
