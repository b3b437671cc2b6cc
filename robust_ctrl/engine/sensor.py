"""Joint sensors: seeded noise, encoder quantization, velocity estimation."""

from __future__ import annotations

from dataclasses import dataclass
from numbers import Integral
from typing import Literal, get_args

import numpy as np
from numpy.typing import ArrayLike

from robust_ctrl._validation import FloatArray, as_gain, as_positive
from robust_ctrl.errors import ArgumentTypeError, ConfigurationError
from robust_ctrl.model.plant import ForwardDynamics

VelocitySource = Literal["measured", "filtered_difference"]
#: Cut-off of the velocity filter when none is given, in Hz.
DEFAULT_CUTOFF_HZ = 200.0


@dataclass(frozen=True)
class Sensor:
    """How the controller measures q and dq.

    Attributes:
        position_noise: Standard deviation of white noise on q, in rad (m);
            scalar or shape (nv,); >= 0.
        velocity_noise: Standard deviation of white noise on a measured dq,
            in rad / s; >= 0. Only with ``velocity="measured"``.
        encoder_resolution: Quantization step of q, in rad (m); 0 for none.
            Only for Euclidean configuration spaces (``nq == nv``); the
            simulator refuses a step larger than the reference's motion on
            its joint over the run.
        velocity: ``"measured"`` (a tachometer: dq plus noise) or
            ``"filtered_difference"`` (backward difference of the measured
            position, low-passed at ``cutoff_hz``, as on most real arms).
        cutoff_hz: Cut-off of the first-order velocity filter, in Hz; > 0.
            Only with ``velocity="filtered_difference"``.
        seed: Seed of the noise generator (one Generator per run, drawn again
            at every :meth:`start`, so a rerun is identical); a whole number
            >= 0, or None for fresh entropy at every start (a rerun differs).

    Raises:
        TypeError: If ``seed`` is not a whole number or None.
        ConfigurationError: On a value out of range, or an option the chosen
            velocity source does not use (named in the message).
    """

    position_noise: ArrayLike = 0.0
    velocity_noise: ArrayLike = 0.0
    encoder_resolution: ArrayLike = 0.0
    velocity: VelocitySource = "measured"
    cutoff_hz: float = DEFAULT_CUTOFF_HZ
    seed: int | None = 0

    def __post_init__(self) -> None:
        if self.seed is not None:
            if isinstance(self.seed, bool) or not isinstance(self.seed, Integral):
                raise ArgumentTypeError(
                    f"seed must be a whole number >= 0 or None, got {self.seed!r} "
                    f"({type(self.seed).__name__})"
                )
            if self.seed < 0:
                raise ConfigurationError(
                    f"seed must be a whole number >= 0 or None, got {self.seed}"
                )
        if self.velocity not in get_args(VelocitySource):
            raise ConfigurationError(
                "velocity must be 'measured' or 'filtered_difference', "
                f"got {self.velocity!r}"
            )
        for name in ("position_noise", "velocity_noise", "encoder_resolution"):
            try:
                values = np.asarray(getattr(self, name), dtype=float)
                fine = values.ndim <= 1 and bool(np.all(np.isfinite(values)))
                fine = fine and not np.any(values < 0)
            except (TypeError, ValueError):
                fine = False
            if not fine:
                raise ConfigurationError(
                    f"{name} must be a finite scalar or vector (nv,) >= 0, "
                    f"got {getattr(self, name)!r}"
                )
        as_positive("cutoff_hz", self.cutoff_hz)
        # options that the chosen velocity source never reads
        if self.velocity == "filtered_difference" and np.any(
            np.asarray(self.velocity_noise, dtype=float) > 0.0
        ):
            raise ConfigurationError(
                "velocity_noise applies to velocity='measured' only: with "
                "'filtered_difference' the velocity is estimated from the "
                "(noisy) positions; set position_noise instead"
            )
        if self.velocity == "measured" and self.cutoff_hz != DEFAULT_CUTOFF_HZ:
            raise ConfigurationError(
                "cutoff_hz applies to velocity='filtered_difference' only; "
                "with 'measured' no filter runs"
            )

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
            raise ConfigurationError(
                "encoder_resolution needs nq == nv (Euclidean joints); this "
                f"plant has nq = {dynamics.nq}, nv = {nv}"
            )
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
