"""What a gain design may know, sampled along the reference.

A design sees the nominal model (armature included: it comes from a
datasheet), the declared uncertainty set, the reference and the control
rate — never the true plant. Everything it needs is computed here once:

* the joint-space inertia over the set: with every link's mass factor at
  1 - m and no payload the arm is lightest, at 1 + m with the full payload
  heaviest, in the Loewner order (each link's and the payload's spatial
  inertia enters M(q) as a positive semi-definite term that grows with its
  factor), so the two vertices bound M(q) for every member of the set;
* the worst case over the set of the torque the reference needs (|rho| of
  eq. 21) and of the mismatch between true and nominal inverse dynamics
  (what SMC's switching term must dominate): inverse dynamics is affine in
  each link's mass factor and in the payload mass, so its extremes over the
  box are sums of per-parameter extremes, exact at each sample;
* the stiction, torque resolution and armature the set declares
  (:data:`~robust_ctrl.model.model_data.MODEL_DATA`): the friction a law's
  nominal Coulomb compensation misses reaches the static level Fs (while
  sticking, and on the Stribeck curve from Fs down to h), a motor's rounding
  misses up to half its resolution, an armature off its nominal value adds
  (a - a_o) ddq; the largest motor lag and delay of the set are kept for the
  design's checks;
* the coupling factors that turn a per-joint gain budget into a bound on the
  zero-order-hold loop, computed with the full M^-1 (not its diagonal);
* where the reference leaves the joints' position and velocity limits,
  sampled finely (a limit is a property of the problem, like a torque).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robust_ctrl._validation import FloatArray, as_positive, check_type
from robust_ctrl.engine.metrics import worst_excess
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.dynamics import RigidBodyDynamics
from robust_ctrl.model.limits import JointLimits
from robust_ctrl.model.model_data import model_values
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.model.uncertainty import (
    UncertaintyDistribution,
    add_payload,
    scale_links,
)
from robust_ctrl.reference.base import Reference

#: T lambda_max of a designed loop, T the control period and lambda the
#: fastest mode of M^-1 K (K every velocity gain, boundary layers included).
#: Zero-order hold is stable for T lambda < 2; at T lambda <= 1 every held
#: mode decays without changing sign (1 - T lambda >= 0), so a boundary layer
#: settles instead of chattering.
ZOH_TARGET = 1.0
#: Stability limit of T lambda under zero-order hold (forward-Euler bound).
ZOH_LIMIT = 2.0
#: Safety factor of robust gains over their worst-case bound on the set.
BOUND_MARGIN = 1.5
#: Share of a joint's gain budget a law with a boundary layer leaves to its
#: linear (PD) part; the layer gain k / phi gets the rest.
LINEAR_SHARE = 0.5
#: Default closed-loop bandwidth, in rad / s: the double pole of the PD laws
#: and of computed torque, the sliding-surface slope of SMC. 50 rad/s is
#: within what a 1 kHz servo loop holds on an arm with geared actuators.
DEFAULT_BANDWIDTH = 50.0
#: Reference samples the design checks, over the run's duration.
DESIGN_SAMPLES = 64
#: Reference samples the position and velocity limits are checked at.
LIMIT_SAMPLES = 4097
#: Largest physics step under a held torque, in s.
MAX_PHYSICS_STEP = 1e-4
#: Largest h lambda of the plant's own velocity modes (M^-1 V, viscous
#: friction) that a physics step h may take: RK4 is accurate far inside
#: its stability limit of about 2.8.
PHYSICS_RESOLUTION = 0.05


def _doubled(robot: RobotModel, joint: int, part: str) -> RobotModel:
    """A copy with one body's mass (com kept) or rotational inertia doubled."""
    copy = robot.copy()
    body = copy.model.inertias[joint]
    if part == "mass":
        copy.model.inertias[joint] = pin.Inertia(
            2.0 * body.mass, body.lever, body.inertia
        )
    else:
        copy.model.inertias[joint] = pin.Inertia(
            body.mass, body.lever, 2.0 * body.inertia
        )
    return copy


def _largest_mode(mass: FloatArray, gain: FloatArray) -> float:
    """Largest eigenvalue of mass^-1 gain, mass SPD and gain symmetric PSD."""
    chol = np.linalg.cholesky(mass)
    half = np.linalg.solve(chol, gain)
    return float(np.linalg.eigvalsh(np.linalg.solve(chol, half.T).T).max())


@dataclass(frozen=True)
class DesignBasis:
    """The per-joint facts every controller design is computed from.

    Build it with :meth:`build`. Arrays are per degree of freedom, shape
    (nv,), unless said otherwise; K = number of reference samples.

    Attributes:
        nominal: The nominal robot (armature included).
        uncertainty: The declared uncertainty set.
        control_period: Zero-order-hold period T, in s.
        bandwidth: Requested closed-loop bandwidth, in rad / s.
        times: Sample times, shape (K,), in s.
        states: Reference samples (q_d, dq_d, ddq_d) per time.
        inertia: Design inertia M^_ii = max of M_ii over samples and set,
            in kg m^2 (kg for prismatic joints).
        inertia_low: Smallest M_ii over samples and set.
        inertia_effective: Smallest 1 / (M^-1)_ii over samples and set: the
            inertia a joint's own torque meets when the others move freely
            (below M_ii on coupled joints), in kg m^2; the shape of the gain
            budget.
        light_inverse: M(q_d)^-1 of the lightest member per sample,
            shape (K, nv, nv).
        nominal_mass: Nominal M_o(q_d) per sample, shape (K, nv, nv).
        mismatch: Worst |true - nominal inverse dynamics| on the reference,
            friction and disturbance included, in N m.
        required_torque: Worst |rho| = |M ddq_d + C dq_d + G + F + tau_d|
            over the set: the torque the reference needs, in N m.
        viscous_max: Largest viscous coefficient over the set, N m s / rad.
        diagonal_coupling: mu = max over samples of lambda_max(M_light^-1
            diag(inertia_effective)) >= 1: a diagonal gain K <= beta
            diag(inertia_effective) keeps the loop's fastest mode below
            beta mu.
        full_coupling: nu = max over samples of lambda_max(M_light^-1 M_o):
            the fastest mode of a gain g M_o is at most g nu.
        plant_mode: Fastest mode of the plant's own viscous damping,
            max lambda_max(M_light^-1 V_max), in 1 / s.
        motion: Peak-to-peak motion of each joint along the reference, in
            rad (m), over :data:`LIMIT_SAMPLES` samples.
        position_excess: Worst excursion of the reference past a position
            limit of the nominal model, in rad (m); 0 where it stays inside.
        position_excess_time: When it is first reached, in s (NaN: none).
        position_reached: The position there, in rad (m) (NaN: none).
        velocity_excess: Worst |dq_d| past the velocity limit, rad / s (m / s).
        velocity_excess_time: When it is first reached, in s (NaN: none).
        motor_lag: Largest motor lag time constant over the set, in s
            (0: none), shape (nv,).
        motor_delay: Largest sub-period motor delay over the set, in s.
    """

    nominal: RobotModel
    uncertainty: UncertaintyDistribution
    control_period: float
    bandwidth: float
    times: FloatArray
    states: tuple[FloatArray, FloatArray, FloatArray]
    inertia: FloatArray
    inertia_low: FloatArray
    inertia_effective: FloatArray
    light_inverse: FloatArray
    nominal_mass: FloatArray
    mismatch: FloatArray
    required_torque: FloatArray
    viscous_max: FloatArray
    diagonal_coupling: float
    full_coupling: float
    plant_mode: float
    motion: FloatArray
    position_excess: FloatArray
    position_excess_time: FloatArray
    position_reached: FloatArray
    velocity_excess: FloatArray
    velocity_excess_time: FloatArray
    motor_lag: FloatArray
    motor_delay: FloatArray

    @classmethod
    def build(
        cls,
        nominal: RobotModel,
        reference: Reference,
        uncertainty: UncertaintyDistribution,
        control_period: float,
        bandwidth: float = DEFAULT_BANDWIDTH,
        duration: float = 2.0 * math.pi,
        samples: int = DESIGN_SAMPLES,
    ) -> DesignBasis:
        """Sample the reference and the declared set.

        Args:
            nominal: Nominal robot; its armature is known to the design.
            reference: The trajectory to track.
            uncertainty: Declared set: every link's mass and rotational
                inertia within (1 +- ``mass``) of nominal (independently, so
                either ``inertia_scaling`` is covered), viscous and Coulomb
                friction within (1 +- ``friction``) or their absolute bounds
                (:meth:`UncertaintyDistribution.friction_bounds`), a payload up to
                ``payload_mass`` on ``payload_frame``, a disturbance up to
                ``disturbance``, the declared stiction, torque resolution and
                armature (noise and initial error do not enter).
            control_period: T, in s; > 0.
            bandwidth: Requested bandwidth, in rad / s; > 0.
            duration: Span of the samples, in s; > 0.
            samples: Number of samples; >= 2.

        Returns:
            The basis.

        Raises:
            ValueError: On a non-positive period, bandwidth or duration, or a
                payload frame the model does not have.
        """
        check_type("nominal", nominal, RobotModel, "robust_ctrl.RobotModel")
        check_type("reference", reference, Reference, "Reference")
        check_type(
            "uncertainty",
            uncertainty,
            UncertaintyDistribution,
            "robust_ctrl.model.UncertaintyDistribution",
        )
        period = as_positive("control_period", control_period)
        bandwidth = as_positive("bandwidth", bandwidth)
        duration = as_positive("duration", duration)
        if samples < 2:
            raise ConfigurationError(f"samples must be >= 2, got {samples}")
        u = uncertainty
        frame = u.payload_frame
        if frame is not None and not nominal.model.existFrame(frame):
            raise ConfigurationError(
                f"uncertainty.payload_frame {frame!r} is not a frame of "
                f"{nominal.name!r}"
            )
        payload = u.payload_mass if frame is not None else 0.0
        links = nominal.joint_names
        times = np.linspace(0.0, duration, samples)
        q_d, dq_d, ddq_d = reference.sample_many(times)

        data = u.data_bounds(nominal)

        def scaled(factor: float, end: int) -> RobotModel:
            robot = scale_links(
                nominal, mass=np.full(len(links), factor), inertia_scaling="with_mass"
            )
            if "armature" in data:
                # M grows with the armature: its ends are the set's ends
                robot = robot.with_armature(data["armature"][end])
            return robot

        light = RigidBodyDynamics(scaled(1.0 - u.mass, 0))
        heavy_robot = scaled(1.0 + u.mass, 1)
        if payload > 0.0 and frame is not None:
            heavy_robot = add_payload(heavy_robot, frame, payload)
        heavy = RigidBodyDynamics(heavy_robot)
        rigid = RigidBodyDynamics(nominal)
        # one model per uncertain parameter at one unit of it: the affine
        # sensitivities of inverse dynamics. Each link's mass (centre of mass
        # kept) and its rotational inertia about the centre of mass vary
        # independently, so the set covers both readings of a mass change
        # (inertia_scaling "none" and "with_mass")
        unit_links = [
            RigidBodyDynamics(_doubled(nominal, joint, part))
            for joint in map(nominal.model.getJointId, links)
            for part in ("mass", "rotational")
        ]
        unit_payload = (
            RigidBodyDynamics(add_payload(nominal, frame, 1.0))
            if payload > 0.0 and frame is not None
            else None
        )
        viscous, coulomb = nominal.viscous, nominal.coulomb
        # the true coefficients' range: (1 +- friction) times the model's, or
        # absolute bounds that need not contain the model's value
        (viscous_lo, viscous_hi), (coulomb_lo, coulomb_hi) = u.friction_bounds(nominal)
        coulomb_mismatch = (
            u.friction * coulomb
            if u.coulomb is None
            else np.maximum(np.abs(coulomb_lo - coulomb), np.abs(coulomb_hi - coulomb))
        )
        # what the Coulomb part may reach: Fs, while sticking and on the
        # Stribeck curve (a law compensates h_o, never the static band)
        coulomb_peak = coulomb_hi
        if u.stiction is not None or nominal.static_friction is not None:
            coulomb_peak = u.static_bounds(nominal)[1]
            coulomb_mismatch = np.maximum(
                coulomb_mismatch, np.abs(coulomb_peak - coulomb)
            )
        motor = {
            name: data[name][1] if name in data else model_values(nominal, name)
            for name in ("motor_lag", "motor_delay", "torque_resolution")
        }
        # the applied torque is the command rounded: off by up to r / 2
        coulomb_mismatch = coulomb_mismatch + 0.5 * motor["torque_resolution"]
        armature = nominal.armature
        nv = nominal.nv
        light_mass = np.empty((samples, nv, nv))
        nominal_mass = np.empty((samples, nv, nv))
        inertia = np.zeros(nv)
        inertia_low = np.full(nv, np.inf)
        mismatch = np.zeros(nv)
        required = np.zeros(nv)
        for k in range(samples):
            q, dq, ddq = q_d[k], dq_d[k], ddq_d[k]
            m_light = light_mass[k] = light.mass_matrix(q)
            nominal_mass[k] = rigid.mass_matrix(q)
            inertia = np.maximum(inertia, np.diag(heavy.mass_matrix(q)))
            inertia_low = np.minimum(inertia_low, np.diag(m_light))
            base = rigid.inverse_dynamics(q, dq, ddq)
            low, high = np.zeros(nv), np.zeros(nv)
            for dynamics in unit_links:
                s = dynamics.inverse_dynamics(q, dq, ddq) - base
                low -= np.abs(s) * u.mass
                high += np.abs(s) * u.mass
            if unit_payload is not None:
                s = (unit_payload.inverse_dynamics(q, dq, ddq) - base) * payload
                low += np.minimum(s, 0.0)
                high += np.maximum(s, 0.0)
            if "armature" in data:
                # (a - a_o) ddq_d is affine in a: its extremes are at lo and hi
                below = (data["armature"][0] - armature) * ddq
                above = (data["armature"][1] - armature) * ddq
                low += np.minimum(below, above)
                high += np.maximum(below, above)
            if u.viscous is None:
                viscous_spread = u.friction * np.abs(viscous * dq)
                low -= viscous_spread
                high += viscous_spread
            else:
                # (v - v_o) dq_d is affine in v: its extremes are at lo and hi
                below = (viscous_lo - viscous) * dq
                above = (viscous_hi - viscous) * dq
                low += np.minimum(below, above)
                high += np.maximum(below, above)
            # the Coulomb sign flips wherever dq_d crosses 0: count it whole
            coulomb_total = coulomb_peak + u.disturbance
            centre = base + viscous * dq
            required = np.maximum(
                required,
                np.maximum(np.abs(centre + low), np.abs(centre + high)) + coulomb_total,
            )
            mismatch = np.maximum(
                mismatch,
                np.maximum(np.abs(low), np.abs(high))
                + coulomb_mismatch
                + u.disturbance,
            )
        viscous_max = viscous_hi
        light_inverse = np.linalg.inv(light_mass)
        effective = 1.0 / np.max(np.diagonal(light_inverse, axis1=1, axis2=2), axis=0)
        mu = max(
            _largest_mode(light_mass[k], np.diag(effective)) for k in range(samples)
        )
        nu = max(_largest_mode(light_mass[k], nominal_mass[k]) for k in range(samples))
        plant_mode = max(
            _largest_mode(light_mass[k], np.diag(viscous_max)) for k in range(samples)
        )
        fine = np.linspace(0.0, duration, LIMIT_SAMPLES)
        q_fine, dq_fine, _ = reference.sample_many(fine)
        limits = JointLimits.from_model(nominal.model)
        beyond = limits.position_excess(q_fine)
        position_excess, position_time = worst_excess(fine, beyond)
        worst_row = np.argmax(beyond, axis=0)
        has = limits.position_index >= 0
        reached = np.full(nominal.nv, np.nan)
        reached[has] = q_fine[worst_row[has], limits.position_index[has]]
        reached[position_excess <= 0.0] = np.nan
        velocity_excess, velocity_time = worst_excess(
            fine, limits.velocity_excess(dq_fine)
        )
        displacement = np.array(
            [pin.difference(nominal.model, q_fine[0], q) for q in q_fine]
        )
        return cls(
            nominal=nominal,
            uncertainty=uncertainty,
            control_period=period,
            bandwidth=bandwidth,
            times=times,
            states=(q_d, dq_d, ddq_d),
            inertia=inertia,
            inertia_low=inertia_low,
            inertia_effective=effective,
            light_inverse=light_inverse,
            nominal_mass=nominal_mass,
            mismatch=mismatch,
            required_torque=required,
            viscous_max=viscous_max,
            diagonal_coupling=mu,
            full_coupling=nu,
            plant_mode=plant_mode,
            motion=displacement.max(axis=0) - displacement.min(axis=0),
            position_excess=position_excess,
            position_excess_time=position_time,
            position_reached=reached,
            velocity_excess=velocity_excess,
            velocity_excess_time=velocity_time,
            motor_lag=motor["motor_lag"],
            motor_delay=motor["motor_delay"],
        )

    @property
    def nv(self) -> int:
        """Number of degrees of freedom."""
        return self.nominal.nv

    def rebuilt(
        self, reference: Reference, uncertainty: UncertaintyDistribution
    ) -> DesignBasis:
        """This basis for another declared set (same arm, rate, samples).

        Args:
            reference: The reference it was built from (a basis keeps only
                its samples).
            uncertainty: The new declared set.
        """
        return DesignBasis.build(
            self.nominal,
            reference,
            uncertainty,
            self.control_period,
            self.bandwidth,
            float(self.times[-1]),
            len(self.times),
        )

    def gain_budget(self, full_mode: float = 0.0) -> FloatArray:
        """Largest diagonal velocity gain per joint the rate allows, N m s / rad.

        A diagonal gain K_i <= beta M_eff,i - V_max,i keeps T lambda_max(M^-1
        (K + V)) <= :data:`ZOH_TARGET` for every member of the set, with
        beta = (ZOH_TARGET / T - full_mode) / mu (eigenvalues of sums of
        M^-1-congruent PSD gains add at most; the lightest member has the
        largest M^-1 in the Loewner order).

        Args:
            full_mode: Fastest mode already taken by a law's full-matrix gain
                (e.g. SMC's gamma M_o), in 1 / s.

        Returns:
            The budget, shape (nv,); <= 0 where nothing is left.
        """
        beta = (ZOH_TARGET / self.control_period - full_mode) / self.diagonal_coupling
        return beta * self.inertia_effective - self.viscous_max

    def physics_step(self) -> float:
        """A physics step that resolves the plant under a held torque, in s.

        The control period divided by a whole number of substeps, at most
        :data:`MAX_PHYSICS_STEP` and with h times the plant's fastest viscous
        mode at most :data:`PHYSICS_RESOLUTION`.
        """
        period = self.control_period
        substeps = max(
            1,
            math.ceil(period / MAX_PHYSICS_STEP * (1.0 - 1e-9)),
            math.ceil(period * self.plant_mode / PHYSICS_RESOLUTION),
        )
        return period / substeps
