"""Compiled fixed-step physics (robust_ctrl/_stepper.cpp)."""

from collections.abc import Sequence

from robust_ctrl._validation import FloatArray

#: JointModel.shortname() of every joint type the engine rebuilds.
JOINT_TYPES: list[str]

class Stepper:
    def __init__(
        self,
        kinds: Sequence[str],
        parents: Sequence[int],
        axes: Sequence[FloatArray],
        rotations: Sequence[FloatArray],
        translations: Sequence[FloatArray],
        masses: Sequence[float],
        levers: Sequence[FloatArray],
        inertias: Sequence[FloatArray],
        gravity_linear: FloatArray,
        gravity_angular: FloatArray,
        armature: FloatArray,
        viscous: FloatArray,
        coulomb: FloatArray,
        smoothing_velocity: float,
        rk4: bool,
        hold_sign: bool,
        euclidean: bool,
        step: float,
        substeps: int,
        threads: int,
        log_q: FloatArray,
        log_dq: FloatArray,
        log_tau: FloatArray,
    ) -> None: ...
    @property
    def nq(self) -> int: ...
    @property
    def nv(self) -> int: ...
    @property
    def threads(self) -> int: ...
    def aba(self, q: FloatArray, v: FloatArray, tau: FloatArray) -> FloatArray: ...
    def advance(self, k: int, t: float) -> float: ...
