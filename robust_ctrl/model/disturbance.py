"""External disturbances tau_d(t, q, dq) of eq. (1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robust_ctrl._validation import FloatArray, as_gain, as_vector


@dataclass(frozen=True)
class SinusoidalDisturbance:
    """tau_d = A ⊙ sin(w t + phi), per joint, independent of the state.

    Picklable (a plain dataclass), so campaigns can ship it to workers.

    Attributes:
        amplitude: A, shape (nv,), in N m; >= 0.
        frequency: w, shape (nv,), in rad / s; >= 0.
        phase: phi, shape (nv,), in rad.
    """

    amplitude: FloatArray
    frequency: FloatArray
    phase: FloatArray

    def __post_init__(self) -> None:
        nv = np.asarray(self.amplitude).shape[0]
        object.__setattr__(
            self, "amplitude", as_gain("amplitude", self.amplitude, nv, allow_zero=True)
        )
        object.__setattr__(
            self, "frequency", as_gain("frequency", self.frequency, nv, allow_zero=True)
        )
        object.__setattr__(self, "phase", as_vector("phase", self.phase, nv))

    def __call__(self, t: float, q: FloatArray, dq: FloatArray) -> FloatArray:
        """tau_d at time t (s), shape (nv,), in N m."""
        return self.amplitude * np.sin(self.frequency * t + self.phase)
