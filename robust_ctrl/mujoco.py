"""A MuJoCo twin of any :class:`RobotModel`, and a law run in it.

:func:`mujoco_model` builds, through MuJoCo's model-editing API
(``mujoco.MjSpec``), the model MuJoCo would need to integrate the same
rigid-body dynamics as the toolkit: one body per Pinocchio joint, placed by
``jointPlacements``, carrying that joint's inertia, armature and viscous
damping, under the model's gravity, with no geometry (so no meshes to find
and no contacts) and no joint limits. Three traps of the hand-made route
(``MjModel.from_xml_path`` on the URDF, then edits) are avoided by
construction:

* **inertias** are given before compilation (``fullinertia`` about the centre
  of mass, in the body frame). Written into a compiled model instead, a new
  ``body_iquat`` is silently ignored on a body whose inertial frame the
  compiler found to coincide with its body frame (``body_sameframe``,
  ``body_simple``, ``dof_simplenum``: MuJoCo then skips the rotation), which
  was a 7.4e-3 error in M(q) in a hand-made check;
* **Coulomb friction** is applied as the toolkit applies it, ``h sgn(dq)``
  in ``qfrc_applied`` with the sign held over each physics step (RunOptions'
  default ``coulomb_sign="per_step"``); MuJoCo's own ``frictionloss`` is a
  soft constraint, another friction model, available as
  ``coulomb="frictionloss"`` to measure that model difference;
* **continuous joints** (Pinocchio's (cos, sin), nq = 2, nv = 1) are MuJoCo
  hinges with an angle: :class:`TwinCoordinates` converts, and maps the
  toolkit's order of the degrees of freedom onto MuJoCo's (depth-first).

:func:`run_in_mujoco` runs a law of a :class:`TrackingProblem` in the twin of
its true robot through :meth:`TrackingProblem.online`, at the problem's
control period, and logs what :meth:`TrackingProblem.run` logs; with RK4 at
the same physics step the two agree to rounding. MuJoCo is an optional
dependency: ``pip install 'robust_ctrl[mujoco]'``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import pinocchio as pin

from robust_ctrl._validation import (
    FloatArray,
    IntArray,
    as_positive,
    as_vector,
    check_type,
)
from robust_ctrl.errors import (
    ConfigurationError,
    SimulationDiverged,
    UnsupportedModelError,
)
from robust_ctrl.model.friction import JointFriction
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.outputs import require

if TYPE_CHECKING:
    import mujoco

    from robust_ctrl.closed_loop.problem import TrackingProblem
    from robust_ctrl.controllers.base import Controller

#: How the twin carries Coulomb friction: ``"applied"`` as the toolkit does
#: (``h sgn(dq)`` held per step, added by :func:`run_in_mujoco`; the model's
#: ``dof_frictionloss`` is 0), or ``"frictionloss"``: MuJoCo's own model.
CoulombMode = Literal["applied", "frictionloss"]
COULOMB_MODES: tuple[CoulombMode, ...] = ("applied", "frictionloss")
#: MuJoCo's integrators by their MJCF names. ``"RK4"`` is the toolkit's
#: ``"rk4"`` step for step; ``"Euler"`` (with MuJoCo's implicit damping
#: disabled, as :func:`mujoco_model` does) is its ``"semi_implicit_euler"``.
MujocoIntegrator = Literal["RK4", "Euler", "implicit", "implicitfast"]
INTEGRATORS: tuple[MujocoIntegrator, ...] = ("RK4", "Euler", "implicit", "implicitfast")
#: The MuJoCo integrator of each of the toolkit's.
TOOLKIT_INTEGRATOR: dict[str, MujocoIntegrator] = {
    "rk4": "RK4",
    "semi_implicit_euler": "Euler",
}
#: Physics step of :func:`mujoco_model` when none is given, in s (the
#: toolkit's DEFAULT_PERIOD).
DEFAULT_TIMESTEP = 1e-4
#: Smallest mass of a moving body MuJoCo compiles, in kg (its mjMINVAL).
MINIMUM_MASS = 1e-15
#: Smallest principal moment of a ``fullinertia`` MuJoCo compiles, in kg m^2
#: (measured on MuJoCo 3.x and 4.2: 1e-14 compiles, 9.99e-15 is refused as
#: "inertia must have positive eigenvalues"). :func:`mujoco_model` raises
#: smaller moments to it: a change of at most 1e-14 kg m^2 per moment, below
#: the rounding of any real link's inertia in M(q).
MINIMUM_INERTIA = 1e-14
#: How far below the sum of the two others :func:`mujoco_model` puts a
#: principal moment that reaches it, as a fraction of that sum: MuJoCo's
#: own eigenvalues of the matrix are a rounding (~1e-15) away from ours, so
#: a moment set to the sum exactly is refused about one time in three.
TRIANGLE_MARGIN = 1e-12
#: Relative tolerance of "a whole number of physics steps per control period".
MULTIPLE_TOLERANCE = 1e-9


def _mujoco() -> Any:
    """The ``mujoco`` module, or a ConfigurationError naming the extra."""
    require("mujoco", "mujoco", "robust_ctrl.mujoco")
    import mujoco

    return mujoco


def _joint_kind(model: pin.Model, j: int) -> tuple[str, FloatArray]:
    """(``"hinge"``, ``"continuous"`` or ``"slide"``, unit axis (3,)) of joint j.

    Read off the joint's motion subspace S (6 x 1, linear then angular,
    constant for these joints), which every Pinocchio joint computes, rather
    than off an ``axis`` attribute that some of their Python bindings lack.

    Raises:
        UnsupportedModelError: If the joint is not a one-degree-of-freedom
            revolute, continuous (nq = 2) or prismatic joint.
    """
    joint = model.joints[j]
    if joint.nv == 1 and joint.nq in (1, 2):
        data = joint.createData()
        joint.calc(data, pin.neutral(model))
        motion = np.array(data.S).reshape(6)
        linear, angular = motion[:3], motion[3:]
        if not linear.any() and angular.any():
            return ("hinge" if joint.nq == 1 else "continuous"), angular
        if joint.nq == 1 and linear.any() and not angular.any():
            return "slide", linear
    raise UnsupportedModelError(
        f"joint {model.names[j]!r} is a {joint.shortname()}: the MuJoCo twin "
        "converts revolute, continuous and prismatic joints only"
    )


def _quaternion(rotation: FloatArray) -> list[float]:
    """MuJoCo's (w, x, y, z) of a rotation matrix (3, 3)."""
    quaternion = pin.Quaternion(np.asarray(rotation))
    return [quaternion.w, quaternion.x, quaternion.y, quaternion.z]


def mujoco_model(
    robot: RobotModel,
    *,
    coulomb: CoulombMode = "applied",
    timestep: float = DEFAULT_TIMESTEP,
    integrator: MujocoIntegrator = "RK4",
) -> mujoco.MjModel:
    """The MuJoCo twin of ``robot``'s rigid-body dynamics.

    Body ``j`` (named after Pinocchio joint ``j``, as is its joint) sits at
    ``jointPlacements[j]`` in its parent's body and carries ``inertias[j]``:
    mass, centre of mass and rotational inertia about it, in the joint
    frame. Each joint's ``armature`` and ``damping`` are MuJoCo's
    ``armature`` and ``damping`` (viscous, evaluated at every RK4 stage as
    the toolkit evaluates it); gravity is ``model.gravity``. There is no
    geometry, no contact and no joint limit (the toolkit's plant has none).

    A robot whose motor has a lag (``robot.motor.time_constant``) gets one
    actuator per degree of freedom, in the robot's order: a first-order
    filter (``dyntype="filter"``, ``dynprm[0]`` = tau_m; gain 1, so its
    force is its activation, the applied torque tau_a) where the joint has
    a lag, the command itself where it has none; the command is the
    actuator's ``ctrl``. MuJoCo integrates the activation with its
    integrator (RK4: its stages, within 1e-9 N m of the toolkit's exact
    lag at a 1e-4 s step; Euler: to first order in step / tau_m). A
    transport delay or a torque resolution has no MuJoCo actuator: a motor
    with either is refused.

    MuJoCo cannot take every inertia :class:`RobotModel` accepts; the twin
    changes those by amounts below any physical meaning, with the principal
    axes kept: a principal moment below :data:`MINIMUM_INERTIA` is raised to
    it, and principal moments that break the triangle inequality by less
    than RobotModel's slack (``TRIANGLE_TOLERANCE``, 1e-5 of their sum: a
    thin disk written with six digits), or meet it within
    :data:`TRIANGLE_MARGIN`, have the largest lowered to that much below
    the sum of the other two (MuJoCo requires the inequality on its own
    eigenvalues). Any other model
    MuJoCo's compiler refuses is an :class:`UnsupportedModelError` naming
    the body.

    Args:
        robot: The robot (e.g. a problem's ``true``), a :class:`RobotModel`
            (wrap a bare ``pinocchio.Model`` as ``RobotModel(model)``).
        coulomb: ``"applied"``: ``dof_frictionloss`` is 0 and the loop adds
            ``h sgn(dq)`` to ``qfrc_applied``, held per step (as
            :func:`run_in_mujoco` does); ``"frictionloss"``: ``h`` is MuJoCo's
            ``frictionloss``, its own (constraint) friction model.
        timestep: MuJoCo's ``opt.timestep``, in s; > 0.
        integrator: One of :data:`INTEGRATORS`. MuJoCo's implicit damping
            of ``"Euler"`` is disabled, so that it is the toolkit's
            semi-implicit Euler.

    Returns:
        The compiled model; :class:`TwinCoordinates` maps its coordinates
        to the robot's.

    Raises:
        ArgumentTypeError: (a TypeError) If ``robot`` is not a
            :class:`RobotModel`.
        ConfigurationError: If MuJoCo is not installed, ``coulomb`` or
            ``integrator`` is not one of its names or ``timestep`` is not a
            finite number > 0.
        UnsupportedModelError: If a joint is not revolute, continuous or
            prismatic, moves a body without mass (MuJoCo refuses one), its
            motor has a delay or a resolution (named), or MuJoCo's compiler
            refuses the twin otherwise.
    """
    check_type(
        "robot",
        robot,
        RobotModel,
        "robust_ctrl.RobotModel",
        hint=" (wrap a pinocchio.Model as RobotModel(model))",
    )
    mj = _mujoco()
    if coulomb not in COULOMB_MODES:
        raise ConfigurationError(
            f"coulomb must be one of {COULOMB_MODES}, got {coulomb!r}"
        )
    if integrator not in INTEGRATORS:
        raise ConfigurationError(
            f"integrator must be one of {INTEGRATORS}, got {integrator!r}"
        )
    timestep = as_positive("timestep", timestep)
    lags = _motor_lags(robot)
    model = robot.model
    spec = mj.MjSpec()
    spec.modelname = robot.name or model.name or "robot"
    spec.option.timestep = timestep
    spec.option.integrator = getattr(mj.mjtIntegrator, f"mjINT_{integrator.upper()}")
    spec.option.gravity = np.array(model.gravity.linear)
    spec.option.disableflags |= (
        mj.mjtDisableBit.mjDSBL_CONTACT
        | mj.mjtDisableBit.mjDSBL_LIMIT
        | mj.mjtDisableBit.mjDSBL_EULERDAMP
    )
    bodies = {0: spec.worldbody}
    for j in range(1, model.njoints):
        kind, axis = _joint_kind(model, j)
        placement = model.jointPlacements[j]
        inertia = model.inertias[j]
        body = bodies[model.parents[j]].add_body(
            name=model.names[j],
            pos=np.array(placement.translation),
            quat=_quaternion(placement.rotation),
        )
        about = _twin_inertia(np.array(inertia.inertia))
        if inertia.mass < MINIMUM_MASS:
            # Pinocchio folds fixed children into the joint's inertia, so
            # this body has no fixed child that could carry it in MuJoCo (a
            # body with mass has a positive definite inertia: RobotModel
            # checks it)
            raise UnsupportedModelError(
                f"the body of joint {model.names[j]!r} has mass "
                f"{inertia.mass!r} kg: MuJoCo refuses a moving body without "
                "mass, so the twin cannot represent it (give that link its "
                "mass and inertia)"
            )
        # given before compilation, so the compiler sets body_sameframe and
        # body_simple from them (see the module's docstring)
        body.mass = inertia.mass
        body.ipos = np.array(inertia.lever)
        body.fullinertia = [
            about[0, 0],
            about[1, 1],
            about[2, 2],
            about[0, 1],
            about[0, 2],
            about[1, 2],
        ]
        v = model.joints[j].idx_v
        body.add_joint(
            name=model.names[j],
            type=mj.mjtJoint.mjJNT_SLIDE
            if kind == "slide"
            else mj.mjtJoint.mjJNT_HINGE,
            axis=axis,
            limited=mj.mjtLimited.mjLIMITED_FALSE,
            armature=float(model.armature[v]),
            damping=float(model.damping[v]),
            frictionloss=float(model.friction[v]) if coulomb == "frictionloss" else 0.0,
        )
        bodies[j] = body
    for j in range(1, model.njoints if lags is not None else 1):
        assert lags is not None
        lag = float(lags[model.joints[j].idx_v])
        actuator = spec.add_actuator(
            name=model.names[j],
            target=model.names[j],
            trntype=mj.mjtTrn.mjTRN_JOINT,
            dyntype=mj.mjtDyn.mjDYN_FILTER if lag > 0.0 else mj.mjtDyn.mjDYN_NONE,
        )
        actuator.dynprm[0] = lag
        actuator.gainprm[0] = 1.0
        actuator.gear[0] = 1.0
    try:
        return spec.compile()
    except ValueError as error:
        # MuJoCo's own words name its element; say what it means for the twin
        raise UnsupportedModelError(
            f"MuJoCo cannot compile the twin of {robot.name!r}: "
            f"{' '.join(str(error).split())}"
        ) from error


def _twin_inertia(about: FloatArray) -> FloatArray:
    """A rotational inertia (3, 3) MuJoCo compiles, the same where it can.

    Unchanged (the same array) unless a principal moment is below
    :data:`MINIMUM_INERTIA` or the moments break the triangle inequality;
    then rebuilt from the principal axes with those moments mended (see
    :func:`mujoco_model`). A body without mass is left to the caller.
    """
    if not about.any():
        return about
    moments, axes = np.linalg.eigh(about)  # ascending
    mended = np.maximum(moments, MINIMUM_INERTIA)
    # MuJoCo checks A + B >= C on its own eigenvalues, a rounding away
    mended[2] = min(mended[2], (mended[0] + mended[1]) * (1.0 - TRIANGLE_MARGIN))
    if np.array_equal(mended, moments):
        return about
    return (axes * mended) @ axes.T


@dataclass(frozen=True)
class TwinCoordinates:
    """The toolkit's q, v and torque in a twin's ``qpos``, ``qvel``, ``qfrc_*``.

    MuJoCo numbers degrees of freedom in its own depth-first order, and a
    continuous joint's (cos, sin) is one angle in ``qpos``.

    Attributes:
        dofs: MuJoCo's degree of freedom of each of the robot's, shape (nv,):
            ``qvel[dofs]`` is the toolkit's v, ``qfrc_applied[dofs] = tau``
            applies its torque.
        q_plain: Indices in q of the one-coordinate joints' positions.
        qpos_plain: Their indices in ``qpos``.
        q_cos: Indices in q of the continuous joints' cos (sin follows).
        qpos_angle: Their angles' indices in ``qpos``.
        nq: Size of the toolkit's q.
        mj_nq: Size of ``qpos``.
    """

    dofs: IntArray
    q_plain: IntArray
    qpos_plain: IntArray
    q_cos: IntArray
    qpos_angle: IntArray
    nq: int
    mj_nq: int

    @classmethod
    def of(cls, robot: RobotModel, model: mujoco.MjModel) -> TwinCoordinates:
        """The maps between ``robot`` and its twin ``model``, found by joint name.

        Raises:
            ArgumentTypeError: (a TypeError) If ``robot`` is not a
                :class:`RobotModel` or ``model`` not a ``mujoco.MjModel``.
            ConfigurationError: If ``model`` is not :func:`mujoco_model` of
                ``robot`` (a joint missing or the sizes differ).
        """
        mj = _mujoco()
        check_type("robot", robot, RobotModel, "robust_ctrl.RobotModel")
        check_type(
            "model",
            model,
            mj.MjModel,
            "mujoco.MjModel",
            hint=" (build it with mujoco_model(robot))",
        )
        if model.nv != robot.nv:
            raise ConfigurationError(
                f"model must be mujoco_model(robot) of this robot: nv = "
                f"{model.nv}, the robot's is {robot.nv}"
            )
        dofs = np.empty(robot.nv, dtype=np.int64)
        plain: list[tuple[int, int]] = []
        continuous: list[tuple[int, int]] = []
        pinocchio_model = robot.model
        for j in range(1, pinocchio_model.njoints):
            name = pinocchio_model.names[j]
            index = mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, name)
            if index < 0:
                raise ConfigurationError(
                    "model must be mujoco_model(robot) of this robot: it has no "
                    f"joint {name!r}"
                )
            joint = pinocchio_model.joints[j]
            dofs[joint.idx_v] = model.jnt_dofadr[index]
            pair = (joint.idx_q, int(model.jnt_qposadr[index]))
            (continuous if joint.nq == 2 else plain).append(pair)

        def columns(pairs: list[tuple[int, int]]) -> tuple[IntArray, IntArray]:
            array = np.array(pairs, dtype=np.int64).reshape(-1, 2)
            return array[:, 0], array[:, 1]

        return cls(dofs, *columns(plain), *columns(continuous), robot.nq, int(model.nq))

    def qpos(self, q: FloatArray) -> FloatArray:
        """MuJoCo's ``qpos`` of the toolkit's q.

        Args:
            q: Configuration, shape (nq,); (cos, sin) on continuous joints.

        Returns:
            ``qpos``, shape (mj_nq,): angles in rad, positions in m.
        """
        q = as_vector("q", q, self.nq)
        qpos = np.empty(self.mj_nq)
        qpos[self.qpos_plain] = q[self.q_plain]
        qpos[self.qpos_angle] = np.arctan2(q[self.q_cos + 1], q[self.q_cos])
        return qpos

    def q(self, qpos: FloatArray) -> FloatArray:
        """The toolkit's q of MuJoCo's ``qpos``.

        Args:
            qpos: MuJoCo's configuration, shape (mj_nq,).

        Returns:
            q, shape (nq,); (cos, sin) of the angle on continuous joints.
        """
        return self._q(as_vector("qpos", qpos, self.mj_nq))

    def _q(self, qpos: FloatArray) -> FloatArray:
        """:meth:`q` without the checks, for MuJoCo's own ``qpos``."""
        q = np.empty(self.nq)
        q[self.q_plain] = qpos[self.qpos_plain]
        angle = qpos[self.qpos_angle]
        q[self.q_cos], q[self.q_cos + 1] = np.cos(angle), np.sin(angle)
        return q


@dataclass(frozen=True)
class MujocoLog:
    """A closed loop run in MuJoCo, at the control instants (T of them).

    Attributes:
        t: Times, shape (T,), in s.
        q: Configurations, shape (T, nq), in the toolkit's convention.
        dq: Velocities, shape (T, nv), in rad / s (m / s).
        tau: The law's torques (after the problem's clipping), shape
            (T, nv), in N m (N).
        q_ref: Desired configurations, shape (T, nq).
        e: Tracking errors ``q_ref ⊖ q``, shape (T, nv), in rad (m).
        model: The MuJoCo model the run integrated.
        wall_time: Seconds the loop took (the online law's work included).
        step_time: Seconds of it spent stepping MuJoCo (``mj_step`` and
            setting ``qfrc_applied``).
    """

    t: FloatArray
    q: FloatArray
    dq: FloatArray
    tau: FloatArray
    q_ref: FloatArray
    e: FloatArray
    model: Any
    wall_time: float
    step_time: float


def _motor_lags(robot: RobotModel) -> FloatArray | None:
    """The lag time constants of ``robot``'s motor, (nv,) in s; None without one.

    Raises:
        UnsupportedModelError: If the motor has a delay or a resolution,
            which no MuJoCo actuator models (the field named).
    """
    motor = robot.motor
    if motor is None or motor.is_ideal:
        return None
    for field, what in (("delay", "a transport delay"), ("resolution", "a resolution")):
        values = getattr(motor, field)
        if np.any(values != 0.0):
            index = int(np.flatnonzero(values)[0])
            raise UnsupportedModelError(
                f"robot.motor.{field} is {values[index]!r} on "
                f"{robot.dof_names[index]!r}: the MuJoCo twin has no actuator "
                f"with {what} (it models a motor's lag only)"
            )
    assert motor.time_constant is not None
    return motor.time_constant


def _whole(name: str, value: float, unit: str, length: float) -> int:
    """How many ``length`` long ``unit`` steps make ``value``, both in s.

    Raises:
        ConfigurationError: (naming ``name`` and ``unit``) If ``value`` is
            not a whole number >= 1 of ``length``, to
            :data:`MULTIPLE_TOLERANCE`.
    """
    count = round(value / length)
    if count < 1 or abs(count * length - value) > MULTIPLE_TOLERANCE * value:
        raise ConfigurationError(
            f"{name} = {value!r} s must be a whole number of {unit} = {length!r} s"
        )
    return count


def run_in_mujoco(
    problem: TrackingProblem,
    law: str | Controller,
    duration: float | None = None,
    *,
    timestep: float | None = None,
    integrator: MujocoIntegrator | None = None,
    coulomb: CoulombMode = "applied",
) -> MujocoLog:
    """Run a law of ``problem`` in the MuJoCo twin of its true robot.

    The law is ``problem.online(law, clip=problem.effort_limits)`` (the
    problem's gains, control period, and the clipping of its runs), called
    at the instants ``k T`` with MuJoCo's state; its torque is held over
    the ``T / timestep`` MuJoCo steps of the period, with Coulomb friction
    ``h sgn(dq)`` (or the problem's smooth model) taken at the start of each
    step (``coulomb="applied"``). Started from
    the problem's initial state. With the problem's RK4 and physics step it
    follows :meth:`TrackingProblem.run` to rounding; noise and delay of the
    problem's sensor are not applied (as by :meth:`TrackingProblem.online`).
    A true robot whose motor has a lag drives the twin's filter actuators
    (:func:`mujoco_model`), started at rest with the first command as the
    toolkit's motor is; one with a motor delay or resolution is refused.

    Args:
        problem: The problem; its ``disturbance`` must be None.
        law: A controller key (its designed gains) or an instance.
        duration: Simulated time, in s; a whole number of control periods;
            the problem's when None.
        timestep: MuJoCo's step, in s; dividing the control period; the
            problem's ``physics_step`` when None (refused for a problem whose
            step is ``"auto"``: MuJoCo's fixed step cannot repeat it).
        integrator: One of :data:`INTEGRATORS`; the problem's own
            (:data:`TOOLKIT_INTEGRATOR`) when None.
        coulomb: ``"applied"`` (the toolkit's friction) or
            ``"frictionloss"`` (MuJoCo's); see :func:`mujoco_model`.

    Returns:
        The run's log.

    Raises:
        ArgumentTypeError: (a TypeError) If ``problem`` is not a
            :class:`~robust_ctrl.closed_loop.problem.TrackingProblem`.
        ConfigurationError: If MuJoCo is not installed, the problem has a
            disturbance or holds the Coulomb sign per RK4 stage (MuJoCo
            holds ``qfrc_applied`` over a step), ``duration`` or ``timestep``
            do not divide as stated, or an option is not one of its names.
        SimulationDiverged: If a speed exceeds the problem's
            ``divergence_speed`` (or is not finite) after a period, or MuJoCo
            met a bad acceleration (it would reset its state and go on); its
            ``log`` holds the instants before.
        InfeasibleReferenceError: As :meth:`TrackingProblem.online`.
    """
    from robust_ctrl.closed_loop.problem import TrackingProblem

    check_type(
        "problem",
        problem,
        TrackingProblem,
        "robust_ctrl.TrackingProblem",
        hint=" (build it with TrackingProblem.for_robot(robot))",
    )
    mj = _mujoco()
    if problem.disturbance is not None:
        raise ConfigurationError(
            "problem.disturbance must be None: the MuJoCo twin applies none"
        )
    if problem.coulomb_sign != "per_step":
        raise ConfigurationError(
            "problem.coulomb_sign must be 'per_step' (MuJoCo holds qfrc_applied "
            f"over each step), got {problem.coulomb_sign!r}; use "
            "dataclasses.replace(problem, coulomb_sign='per_step')"
        )
    period = problem.control_period
    duration = (
        problem.duration if duration is None else as_positive("duration", duration)
    )
    periods = _whole("duration", duration, "control_period", period)
    if timestep is None and problem.options.auto_step:
        raise ConfigurationError(
            "problem integrates with physics_step='auto' (substeps chosen per "
            "run and period), which MuJoCo's fixed step cannot repeat: build the "
            "problem with a fixed physics_step (e.g. 1e-4) to compare the two to "
            "rounding, or pass timestep= to compare them to the auto step's "
            "tolerance"
        )
    timestep = (
        problem.physics_step if timestep is None else as_positive("timestep", timestep)
    )
    substeps = _whole("control_period", period, "timestep", timestep)
    if integrator is None:
        integrator = TOOLKIT_INTEGRATOR[problem.integrator]
    robot = problem.true
    # the clipping of problem.run, so that the two can be compared
    online = problem.online(law, clip=problem.effort_limits)
    model = mujoco_model(
        robot, coulomb=coulomb, timestep=timestep, integrator=integrator
    )
    data = mj.MjData(model)
    twin = TwinCoordinates.of(robot, model)
    dofs = twin.dofs
    friction = JointFriction.from_model(robot, problem.coulomb_model)
    held = robot.coulomb if coulomb == "applied" else np.zeros(robot.nv)
    start = problem.reference.sample(0.0)
    q0 = start.q if problem.q0 is None else problem.q0
    dq0 = start.dq if problem.dq0 is None else problem.dq0
    data.qpos[:] = twin.qpos(q0)
    data.qvel[dofs] = as_vector("dq0", dq0, robot.nv)
    t = np.arange(periods + 1) * period
    q = np.empty((periods + 1, robot.nq))
    dq = np.empty((periods + 1, robot.nv))
    tau = np.empty((periods + 1, robot.nv))
    bad = mj.mjtWarning.mjWARN_BADQACC
    speed = problem.options.divergence_speed
    stepping = 0.0
    begin = time.perf_counter()

    def logged(rows: int) -> MujocoLog:
        """The log of the first ``rows`` control instants."""
        wall = time.perf_counter() - begin
        q_ref = problem.reference.sample_many(t[:rows])[0]
        e = np.array(
            [
                pin.difference(robot.model, a, b)
                for a, b in zip(q[:rows], q_ref, strict=True)
            ]
        ).reshape(rows, robot.nv)
        return MujocoLog(
            t[:rows], q[:rows], dq[:rows], tau[:rows], q_ref, e, model, wall, stepping
        )

    # a lagged motor's filters (mujoco_model): the command is their ctrl,
    # started at rest with the first command (as the toolkit's motor)
    actuated = model.nu > 0
    filters = np.flatnonzero(model.actuator_actadr >= 0)
    for k in range(periods + 1):
        q[k] = twin._q(data.qpos)
        dq[k] = data.qvel[dofs]
        tau[k] = online(t[k], q[k], dq[k])
        if k == periods:
            break
        started = time.perf_counter()
        if actuated:
            data.ctrl[:] = tau[k]
            if k == 0:
                data.act[model.actuator_actadr[filters]] = tau[0][filters]
        command = 0.0 if actuated else tau[k]
        for _ in range(substeps):
            # the Coulomb sign of the step's start, held over its RK4 stages
            direction = friction.coulomb_direction(data.qvel[dofs])
            data.qfrc_applied[dofs] = command - held * direction
            mj.mj_step(model, data)
        stepping += time.perf_counter() - started
        # as the toolkit's simulator: NaN fails the comparison too
        velocity = data.qvel[dofs]
        fine = np.abs(velocity) <= speed
        if data.warning[bad].number > 0 or not fine.all():
            joint = int(np.flatnonzero(~fine)[0]) if not fine.all() else -1
            where = (
                f"on {robot.dof_names[joint]!r} (index {joint}, "
                f"dq = {velocity[joint]:.3g}, limit {speed:g})"
                if joint >= 0
                else "(MuJoCo met a bad acceleration and reset its state)"
            )
            raise SimulationDiverged(
                f"MuJoCo run diverged at t = {t[k + 1]:.6g} s {where}",
                float(t[k + 1]),
                joint,
                logged(k + 1),
            )
    return logged(periods + 1)
