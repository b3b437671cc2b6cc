"""Gain sets: the paper's Section 6 values, or defaults scaled to any robot."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robust_ctrl._validation import FloatArray, as_gain, as_positive, as_vector
from robust_ctrl.bounds import rho_along_reference
from robust_ctrl.controllers.adaptive_pd_smc import PAPER_ADAPTATION_RATE, PAPER_RHO0
from robust_ctrl.controllers.computed_torque import DEFAULT_CT_KD, DEFAULT_CT_KP
from robust_ctrl.controllers.pd import PAPER_GAMMA, PAPER_KD, PAPER_KP
from robust_ctrl.controllers.pd_smc import DEFAULT_PD_SMC_GAIN
from robust_ctrl.controllers.smc import DEFAULT_SMC_GAIN
from robust_ctrl.controllers.switching import PAPER_BOUNDARY_LAYER
from robust_ctrl.dynamics import RigidBodyDynamics
from robust_ctrl.model import RobotModel
from robust_ctrl.plant import Plant
from robust_ctrl.reference import Reference

#: Velocity-loop bandwidth of scaled gains, kd_i / M_ii, in 1 / s. The paper's
#: SCARA gains give 5 to 3000 / s across its joints; 20 / s keeps every joint
#: of a scaled robot at one bandwidth, well inside zero-order-hold limits.
DEFAULT_BANDWIDTH = 20.0
#: Safety factor over the estimated |rho| bound for scaled robust gains.
BOUND_MARGIN = 1.5
#: Relative model error that scaled SMC gains are sized for (the paper's 15 %).
SCALED_UNCERTAINTY = 0.15
#: Smallest robust gain, in N m: a joint whose bound is 0 still switches.
MIN_ROBUST_GAIN = 1e-3


@dataclass(frozen=True)
class Gains:
    """Every gain the benchmark controllers take, per degree of freedom.

    All arrays have shape (nv,); SI units as in each controller's docstring.

    Attributes:
        gamma: Sliding-surface slope (eq. 13), in 1 / s.
        kp: Proportional gain, in N m / rad; ``kp = gamma kd`` (eq. 36).
        kd: Derivative gain, in N m s / rad.
        smc_k: SMC switching gain, in N m.
        pd_smc_k: PD-SMC switching gain, in N m.
        phi: Boundary-layer width, in rad / s.
        adaptation_rate: L of the adaptive law.
        rho0: Initial adaptive estimate, in N m.
        pid_ki: PID integral gain, in N m / (rad s).
        ct_kp: Computed-torque stiffness, in 1 / s^2.
        ct_kd: Computed-torque damping, in 1 / s.
    """

    gamma: FloatArray
    kp: FloatArray
    kd: FloatArray
    smc_k: FloatArray
    pd_smc_k: FloatArray
    phi: FloatArray
    adaptation_rate: FloatArray
    rho0: FloatArray
    pid_ki: FloatArray
    ct_kp: FloatArray
    ct_kd: FloatArray

    @property
    def nv(self) -> int:
        """Number of degrees of freedom."""
        return int(self.kp.shape[0])

    @classmethod
    def uniform(cls, nv: int, rho0: FloatArray | None = None) -> Gains:
        """Section 6's scalar gains on ``nv`` joints (rho0 zeros unless given)."""
        full = np.full
        return cls(
            gamma=full(nv, PAPER_GAMMA),
            kp=full(nv, PAPER_KP),
            kd=full(nv, PAPER_KD),
            smc_k=full(nv, DEFAULT_SMC_GAIN),
            pd_smc_k=full(nv, DEFAULT_PD_SMC_GAIN),
            phi=full(nv, PAPER_BOUNDARY_LAYER),
            adaptation_rate=full(nv, PAPER_ADAPTATION_RATE),
            rho0=np.zeros(nv) if rho0 is None else as_vector("rho0", rho0, nv),
            pid_ki=full(nv, PAPER_GAMMA * PAPER_ADAPTATION_RATE),
            ct_kp=full(nv, DEFAULT_CT_KP),
            ct_kd=full(nv, DEFAULT_CT_KD),
        )

    @classmethod
    def paper(cls) -> Gains:
        """Section 6 on the 4-DOF SCARA, with rho_hat(0) = (0.01, 0.01, 0.06, 0.02)."""
        return cls.uniform(4, np.array(PAPER_RHO0))

    @classmethod
    def scaled_to(
        cls,
        robot: RobotModel,
        reference: Reference,
        bandwidth: float = DEFAULT_BANDWIDTH,
        samples: int = 50,
    ) -> Gains:
        """Gains for any robot, scaled by its inertia and the bound of rho.

        kd_i = bandwidth M_ii(q_o), kp = gamma kd (eq. 36, gamma = 5 as in
        Section 6), L = (100 / 60) kd (Section 6's ratio L / kd), PD-SMC
        k = 1.5 max|rho| and SMC k = 1.5 (0.15 max|rho|), with rho estimated
        on this (nominal) model along the reference (Theorem 1 needs such a
        bound; on a real arm it would be measured). Computed torque keeps a
        double pole at -gamma.

        Args:
            robot: Nominal robot.
            reference: The trajectory to track (bounds are taken along it).
            bandwidth: kd_i / M_ii, in 1 / s; > 0.
            samples: Number of reference samples over one period of 2 pi s.

        Returns:
            The gain set.
        """
        bandwidth = as_positive("bandwidth", bandwidth)
        nv = robot.nv
        inertia = np.diag(RigidBodyDynamics(robot).mass_matrix(reference.origin))
        kd = bandwidth * inertia
        times = np.linspace(0.0, 2.0 * np.pi, samples)
        rho = np.abs(rho_along_reference(Plant.from_model(robot), reference, times))
        bound = rho.max(axis=0)
        uniform = cls.uniform(nv)
        gamma = uniform.gamma
        rate = kd * (PAPER_ADAPTATION_RATE / PAPER_KD)
        return cls(
            gamma=gamma,
            kp=gamma * kd,
            kd=kd,
            smc_k=np.maximum(
                BOUND_MARGIN * SCALED_UNCERTAINTY * bound, MIN_ROBUST_GAIN
            ),
            pd_smc_k=np.maximum(BOUND_MARGIN * bound, MIN_ROBUST_GAIN),
            phi=uniform.phi,
            adaptation_rate=rate,
            rho0=np.zeros(nv),
            pid_ki=gamma * rate,
            ct_kp=gamma**2,
            ct_kd=2.0 * gamma,
        )

    def __post_init__(self) -> None:
        nv = np.asarray(self.kp).shape[0]
        for name in (
            "gamma",
            "kp",
            "kd",
            "smc_k",
            "pd_smc_k",
            "phi",
            "adaptation_rate",
            "ct_kp",
            "ct_kd",
        ):
            object.__setattr__(self, name, as_gain(name, getattr(self, name), nv))
        object.__setattr__(
            self, "pid_ki", as_gain("pid_ki", self.pid_ki, nv, allow_zero=True)
        )
        object.__setattr__(self, "rho0", as_vector("rho0", self.rho0, nv))
