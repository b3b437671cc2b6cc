"""The sign function of the paper's laws and friction: sgn with sgn(0) = 0."""

from __future__ import annotations

import numpy as np

from robust_ctrl._validation import FloatArray


def sgn(x: FloatArray) -> FloatArray:
    """The sign of each element: -1, 0 or 1, zero for zero; any shape.

    The one sign of the package's Python arithmetic (switching eq. 25,
    Coulomb friction eq. 61): on the surface (S = 0) or at rest (dq = 0) the
    term it multiplies vanishes; NaN stays NaN. The compiled twin is
    ``sign_of`` in ``native/common.hpp``, with the same values.

    Args:
        x: Values, any shape.

    Returns:
        Signs, the shape of ``x``.
    """
    return np.sign(x)
