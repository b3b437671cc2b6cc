"""Joint sensors: seeded noise, encoder quantization, velocity estimation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, as_gain, as_positive
from robust_ctrl.plant import ForwardDynamics

VelocitySource = Literal["measured", "filtered_difference"]


@dataclass(frozen=True)
class Sensor:
    """How the controller measures q and dq.

    Attributes:
        position_noise: Standard deviation of white noise on q, in rad (m);
            scalar or shape (nv,); >= 0.
        velocity_noise: Standard deviation of white noise on a measured dq,
            in rad / s; >= 0.
        encoder_resolution: Quantization step of q, in rad (m); 0 for none.
            Only for Euclidean configuration spaces (``nq == nv``).
        velocity: ``"measured"`` (a tachometer: dq plus noise) or
            ``"filtered_difference"`` (backward difference of the measured
            position, low-passed at ``cutoff_hz``, as on most real arms).
        cutoff_hz: Cut-off of the first-order velocity filter, in Hz; > 0.
        seed: Seed of the noise generator (one Generator per run, drawn again
            at every :meth:`start`, so a rerun is identical).
    """

    position_noise: ArrayLike = 0.0
    velocity_noise: ArrayLike = 0.0
    encoder_resolution: ArrayLike = 0.0
    velocity: VelocitySource = "measured"
    cutoff_hz: float = 200.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.velocity not in ("measured", "filtered_difference"):
            raise ValueError(
                "velocity must be 'measured' or 'filtered_difference', "
                f"got {self.velocity!r}"
            )
        as_positive("cutoff_hz", self.cutoff_hz)

    def start(self, dynamics: ForwardDynamics, period: float) -> SensorState:
        """A fresh measurement pipeline for one run.

        Args:
            dynamics: The plant's configuration space (for ``integrate``).
            period: Control (sampling) period, in s.

        Returns:
            The stateful measurement pipeline.
        """
        return SensorState(self, dynamics, period)


class SensorState:
    """A running :class:`Sensor` (filter memory and noise generator)."""

    def __init__(self, sensor: Sensor, dynamics: ForwardDynamics, period: float):
        nv = dynamics.nv
        self.dynamics = dynamics
        self.period = period
        self.position_noise = as_gain(
            "position_noise", sensor.position_noise, nv, allow_zero=True
        )
        self.velocity_noise = as_gain(
            "velocity_noise", sensor.velocity_noise, nv, allow_zero=True
        )
        self.resolution = as_gain(
            "encoder_resolution", sensor.encoder_resolution, nv, allow_zero=True
        )
        if np.any(self.resolution > 0.0) and dynamics.nq != nv:
            raise ValueError("encoder_resolution needs nq == nv (Euclidean joints)")
        self.difference = sensor.velocity == "filtered_difference"
        self.smoothing = float(np.exp(-2.0 * np.pi * sensor.cutoff_hz * period))
        self.rng = np.random.default_rng(sensor.seed)
        self.previous_q: FloatArray | None = None
        self.velocity_estimate = np.zeros(nv)

    def measure(self, q: FloatArray, dq: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Measured (q, dq) of the true (q, dq); advances the filter by one period."""
        q_measured = q
        if np.any(self.position_noise > 0.0):
            noise = self.position_noise * self.rng.standard_normal(dq.shape[0])
            q_measured = self.dynamics.integrate(q, noise)
        quantized = self.resolution > 0.0
        if np.any(quantized):
            q_measured = q_measured.copy()
            q_measured[quantized] = (
                np.round(q_measured[quantized] / self.resolution[quantized])
                * self.resolution[quantized]
            )
        if not self.difference:
            dq_measured = dq + self.velocity_noise * self.rng.standard_normal(
                dq.shape[0]
            )
            return q_measured, dq_measured
        if self.previous_q is None:
            self.velocity_estimate = dq.copy()
        else:
            raw = self.dynamics.difference(self.previous_q, q_measured) / self.period
            self.velocity_estimate = (
                self.smoothing * self.velocity_estimate + (1.0 - self.smoothing) * raw
            )
        self.previous_q = q_measured
        return q_measured, self.velocity_estimate.copy()
