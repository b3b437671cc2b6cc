"""Compiled fixed-step physics and closed loop (robust_ctrl/native/*).

The laws' twins are robust_ctrl/controllers/*.hpp; used through
robust_ctrl.native only.
"""

from collections.abc import Callable, Mapping, Sequence

from robust_ctrl._validation import FloatArray

#: JointModel.shortname() of every joint type the engine rebuilds.
JOINT_TYPES: list[str]
#: The key of every law with a compiled twin (law.hpp's registry).
LAWS: list[str]

def law_rows() -> dict[str, int]: ...
def nominal_calls() -> dict[str, int]: ...

class Body:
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
    ) -> None: ...
    @property
    def nq(self) -> int: ...
    @property
    def nv(self) -> int: ...
    def aba(self, q: FloatArray, v: FloatArray, tau: FloatArray) -> FloatArray: ...
    def time_aba(
        self, q: FloatArray, v: FloatArray, tau: FloatArray, repeats: int
    ) -> float: ...
    def time_rnea(
        self, q: FloatArray, v: FloatArray, a: FloatArray, repeats: int
    ) -> float: ...
    def rnea(self, Q: FloatArray, V: FloatArray, A: FloatArray) -> FloatArray: ...

class Motor:
    def __init__(
        self,
        lag: FloatArray,
        rate: FloatArray,
        resolution: FloatArray,
        whole: Sequence[int],
        ends: Sequence[float],
        weights: Sequence[float],
        newer: FloatArray,
        offsets: Sequence[float],
        lengths: Sequence[float],
        piece: Sequence[int],
        half: FloatArray,
        full: FloatArray,
        gain: FloatArray,
    ) -> None: ...
    @property
    def depth(self) -> int: ...

class Stepper:
    def __init__(
        self,
        bodies: Sequence[Body],
        viscous: FloatArray,
        coulomb: FloatArray,
        smoothing_velocity: FloatArray,
        plant_of_run: Sequence[int],
        rk4: bool,
        hold_sign: bool,
        euclidean: bool,
        step: float,
        substeps: int,
        threads: int,
        log_q: FloatArray,
        log_dq: FloatArray,
        log_tau: FloatArray,
        auto_step: bool = False,
        q_tolerance: float = 1.0,
        dq_tolerance: float = 1.0,
        max_substeps: int = 1,
        static_friction: FloatArray = ...,
        stribeck_velocity: FloatArray = ...,
        motors: Sequence[Motor | None] = (),
        log_tau_applied: FloatArray | None = None,
    ) -> None: ...
    @property
    def auto_step(self) -> bool: ...
    def substep_totals(self, run: int) -> list[int]: ...
    def aba_calls(self, run: int) -> int: ...
    @property
    def nq(self) -> int: ...
    @property
    def nv(self) -> int: ...
    @property
    def threads(self) -> int: ...
    @property
    def plants(self) -> int: ...
    def advance(self, k: int, t: float) -> float: ...
    def finish(self, k: int) -> None: ...

class Group: ...

class LawGroup(Group):
    def __init__(
        self,
        kind: str,
        switching: str,
        runs: Sequence[int],
        slots: Sequence[int],
        gains: Mapping[str, FloatArray],
        state: FloatArray | None,
        state_log: FloatArray | None,
        nominal: Body | None,
        flags: Mapping[str, bool],
    ) -> None: ...

class CallbackGroup(Group):
    def __init__(self, compute: Callable[[int], bool]) -> None: ...

class ControlLoop:
    def __init__(
        self,
        stepper: Stepper,
        groups: Sequence[Group],
        limits: FloatArray | None,
        speed: float,
        period: float,
        instants: int,
        measure: Callable[[int], float] | None = None,
        seen_q: FloatArray | None = None,
        seen_dq: FloatArray | None = None,
        seen_reference: FloatArray | None = None,
        errors: FloatArray | None = None,
    ) -> None: ...
    def run(
        self,
        j0: int,
        j1: int,
        base: int,
        q_ref: FloatArray,
        dq_ref: FloatArray,
        ddq_ref: FloatArray,
    ) -> tuple[int, int, float]: ...
