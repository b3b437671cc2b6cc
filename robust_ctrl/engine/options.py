"""How a closed-loop run is carried out: the one declaration of its options.

:class:`RunOptions` holds every choice the simulator makes that is not the
plant, the controller, the reference or the duration: control and physics
periods, integrator, Coulomb sign, engine, sensor, delay, checks and what is
recorded. It is validated once, when built, so a bad option fails before any
work; the command line sets it through :mod:`robust_ctrl.cli.run_options`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, Protocol, get_args, runtime_checkable

from robust_ctrl._validation import as_count, as_positive
from robust_ctrl.engine.metrics import settle_time_of
from robust_ctrl.errors import ConfigurationError

Integrator = Literal["rk4", "semi_implicit_euler"]
CoulombSign = Literal["per_stage", "per_step"]
Engine = Literal["auto", "native", "python"]
Recording = Literal["full", "metrics"]

#: Control and physics period of the benchmark, in s. The paper states none
#: ([open]). With Section 6's gains joint 4's loop has kd (M^-1)_44 of about
#: 3100 / s, so zero-order hold is stable only below about 6e-4 s; 1e-4 s
#: leaves a factor 6.
DEFAULT_PERIOD = 1e-4
#: Coulomb sign held from the start of each physics step rather than taken at
#: every RK4 stage. sgn(dq) is discontinuous, so RK4's stages straddle its jump
#: whenever dq crosses zero within a step; with the sign taken per stage the
#: plant's friction over a step is not h sgn(dq_k), which a sampled-data
#: controller sees, and even computed torque with the exact model, started at
#: rest at q = 0, keeps errors of tenths of a radian (per step: 1e-6 rad),
#: and PD-SMC's joint-4 IAE grows 17x in the paper's scenario. Held per step is also
#: what MuJoCo's RK4 does with qfrc_applied, which the speed benchmark uses.
DEFAULT_COULOMB_SIGN: CoulombSign = "per_step"

#: Default absolute error per control period of ``physics_step="auto"``:
#: (q in rad or m, dq in rad / s or m / s).
DEFAULT_STEP_TOLERANCE = (1e-10, 1e-8)
#: Default most substeps per control period of ``physics_step="auto"``.
DEFAULT_MAX_SUBSTEPS = 1000
#: |dq| beyond which a run is declared diverged, in rad / s (m / s).
DEFAULT_DIVERGENCE_SPEED = 1e3
#: Relative tolerance of "a whole multiple" between periods and durations.
MULTIPLE_TOLERANCE = 1e-9

#: Most physics steps per control period (the compiled engine counts them
#: in a C int).
MAX_SUBSTEPS = 2**31 - 1

#: Most threads of a native batch step.
MAX_THREADS = 1024


@runtime_checkable
class SensorModel(Protocol):
    """A :class:`robust_ctrl.engine.sensor.Sensor`, as :attr:`RunOptions.sensor` holds.

    Declared here by what the simulator and the campaigns use of it (a
    dataclass whose fields a campaign replaces and a scenario records, that
    starts one measurement pipeline per run), so that the options do not
    import the sensor, its plant and their dynamics.
    """

    __dataclass_fields__: ClassVar[dict[str, Any]]

    def start(self, dynamics: Any, period: float) -> Any:
        """A fresh measurement pipeline for one run of period ``period`` (s)."""
        ...


def _one_of(name: str, value: Any, kind: Any) -> None:
    allowed = get_args(kind)
    if value not in allowed:
        names = ", ".join(repr(a) for a in allowed)
        raise ConfigurationError(f"{name} must be one of {names}, got {value!r}")


@dataclass(frozen=True)
class RunOptions:
    """How a closed loop is simulated; validated when built.

    Attributes:
        control_period: Zero-order-hold period T, in s; finite, > 0.
        physics_step: Integration step h, in s; ``control_period`` when None.
            ``control_period`` must be a whole multiple of it, at most
            :data:`MAX_SUBSTEPS` times. ``"auto"``: each run chooses its
            substeps within every control period by Dormand-Prince 5(4) to
            meet ``step_tolerance`` (:mod:`robust_ctrl.engine.auto_step`), landing
            on the control instants.
        step_tolerance: With ``physics_step="auto"``, the absolute error
            allowed per control period: one number for q and dq, or a pair
            (q_tol in rad or m, dq_tol in rad / s or m / s), each finite and
            > 0; stored as the pair. Default (1e-10, 1e-8).
        max_substeps: With ``physics_step="auto"``, most substeps per
            control period, in [1, :data:`MAX_SUBSTEPS`] (default 1000);
            periods where it binds are counted
            (:class:`~robust_ctrl.engine.log.SubstepCounts`).
        integrator: ``"rk4"`` (classic fixed-step Runge-Kutta) or
            ``"semi_implicit_euler"``; with ``physics_step="auto"`` it must
            be ``"rk4"`` (the automatic step is Runge-Kutta too, of orders
            5 and 4).
        coulomb_sign: ``"per_stage"``: sgn(dq) at every RK4 stage;
            ``"per_step"``: held from the start of each physics step (see
            :data:`DEFAULT_COULOMB_SIGN` for why that is the default); the
            automatic step holds it per substep and needs ``"per_step"``.
        engine: Physics engine (:func:`robust_ctrl.engine.physics.make_physics`):
            ``"auto"`` (compiled where it can run the plant, else Python),
            ``"native"`` or ``"python"``; the two compute the same arithmetic.
        threads: Threads the native engine spreads a batch's runs over, a
            whole number in [1, :data:`MAX_THREADS`]. When None, a batch of
            B runs takes min(B, the cores this process may run on
            (``os.sched_getaffinity``, else ``os.cpu_count()``)): a batch
            simulated in the user's own process uses its cores. Campaign
            workers take 1: each worker process is already one core. Runs
            are independent, so results do not depend on it.
        sensor: Measurement model (one noise stream per run, same seed);
            exact measurement when None.
        delay: Whole control periods between measurement and actuation; >= 0.
        check_period: Warn when ``control_period`` exceeds the estimated
            zero-order-hold stability limit along the reference.
        divergence_speed: |dq| that counts as divergence, in rad / s; > 0.
        record: ``"full"``: the run's log at every recorded instant;
            ``"metrics"``: only its metrics and final state, in memory that
            does not grow with the duration.
        record_every: With ``record="full"``, keep every k-th control
            instant (and always the last); >= 1, and 1 with
            ``record="metrics"``.
        settle_time: From when a run's settled error (max |e| at
            t >= settle_time, :class:`~robust_ctrl.engine.metrics.TrackingMetrics`)
            is measured, in s; finite, >= 0; half the duration when None.

    Raises:
        ConfigurationError: On an option out of its range or set of names;
            the message names the option and what it expects.
    """

    control_period: float = DEFAULT_PERIOD
    physics_step: float | Literal["auto"] | None = None
    # one number is also taken, for both (normalized to the pair when built)
    step_tolerance: tuple[float, float] = DEFAULT_STEP_TOLERANCE
    max_substeps: int = DEFAULT_MAX_SUBSTEPS
    integrator: Integrator = "rk4"
    coulomb_sign: CoulombSign = DEFAULT_COULOMB_SIGN
    engine: Engine = "auto"
    threads: int | None = None
    sensor: SensorModel | None = None
    delay: int = 0
    check_period: bool = True
    divergence_speed: float = DEFAULT_DIVERGENCE_SPEED
    record: Recording = "full"
    record_every: int = 1
    settle_time: float | None = None

    def __post_init__(self) -> None:
        def normalize(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        period = as_positive("control_period", self.control_period)
        normalize("control_period", period)
        self._check_auto_step()
        if self.physics_step is not None and self.physics_step != "auto":
            step = as_positive("physics_step", self.physics_step)
            normalize("physics_step", step)
            ratio = period / step
            if not ratio <= MAX_SUBSTEPS:
                raise ConfigurationError(
                    f"control_period ({period} s) / physics_step ({step} s) "
                    f"must be at most {MAX_SUBSTEPS} physics steps per period, "
                    f"got {ratio:.3g}"
                )
            substeps = round(ratio)
            if substeps < 1 or abs(substeps * step - period) > (
                MULTIPLE_TOLERANCE * period
            ):
                raise ConfigurationError(
                    f"control_period ({period} s) must be a whole multiple of "
                    f"physics_step ({step} s)"
                )
        _one_of("integrator", self.integrator, Integrator)
        _one_of("coulomb_sign", self.coulomb_sign, CoulombSign)
        _one_of("engine", self.engine, Engine)
        if self.threads is not None:
            threads = as_count("threads", self.threads, 1)
            if threads > MAX_THREADS:
                raise ConfigurationError(
                    f"threads must be a whole number in [1, {MAX_THREADS}] or "
                    f"None, got {threads}"
                )
            normalize("threads", threads)
        if self.sensor is not None and not isinstance(self.sensor, SensorModel):
            raise ConfigurationError(
                f"sensor must be a robust_ctrl.engine.sensor.Sensor or None, got "
                f"{type(self.sensor).__name__}"
            )
        normalize("delay", as_count("delay", self.delay, 0))
        if not isinstance(self.check_period, bool):
            raise ConfigurationError(
                f"check_period must be True or False, got {self.check_period!r}"
            )
        normalize(
            "divergence_speed",
            as_positive("divergence_speed", self.divergence_speed),
        )
        _one_of("record", self.record, Recording)
        normalize("record_every", as_count("record_every", self.record_every, 1))
        if self.settle_time is not None:
            settle = float(self.settle_time)
            if not math.isfinite(settle) or settle < 0.0:
                raise ConfigurationError(
                    f"settle_time must be finite and >= 0 s (or None: half the "
                    f"duration), got {self.settle_time!r}"
                )
            normalize("settle_time", settle)
        if self.record_every != 1 and self.record != "full":
            raise ConfigurationError(
                f"record_every ({self.record_every}) applies to record='full' "
                f"only; with record={self.record!r} nothing is logged per instant"
            )

    def _check_auto_step(self) -> None:
        """Normalize the tolerance; check the automatic step's options."""
        tolerance: object = self.step_tolerance
        pair = (
            tolerance
            if isinstance(tolerance, tuple | list) and len(tolerance) == 2
            else None
        )
        if pair is None and isinstance(tolerance, tuple | list):
            raise ConfigurationError(
                f"step_tolerance must be a number or a pair (q_tol, dq_tol), got "
                f"{len(tolerance)} values"
            )
        values = (tolerance, tolerance) if pair is None else tuple(pair)
        q_tol, dq_tol = (
            as_positive(name, value)
            for name, value in zip(
                ("step_tolerance (q)", "step_tolerance (dq)"), values, strict=True
            )
        )
        object.__setattr__(self, "step_tolerance", (q_tol, dq_tol))
        substeps = as_count("max_substeps", self.max_substeps, 1)
        if substeps > MAX_SUBSTEPS:
            raise ConfigurationError(
                f"max_substeps must be a whole number in [1, {MAX_SUBSTEPS}], got "
                f"{substeps}"
            )
        object.__setattr__(self, "max_substeps", substeps)
        if isinstance(self.physics_step, str) and self.physics_step != "auto":
            raise ConfigurationError(
                f"physics_step must be a step in s > 0, 'auto' or None, got "
                f"{self.physics_step!r}"
            )
        if self.physics_step != "auto":
            return
        if self.integrator != "rk4":
            raise ConfigurationError(
                f"integrator must be 'rk4' with physics_step='auto' (Dormand-Prince "
                f"5(4) chooses the substeps), got {self.integrator!r}"
            )
        if self.coulomb_sign != "per_step":
            raise ConfigurationError(
                f"coulomb_sign must be 'per_step' with physics_step='auto' (the sign "
                f"is held per substep), got {self.coulomb_sign!r}"
            )

    @property
    def auto_step(self) -> bool:
        """Whether the substeps are chosen per period (``physics_step="auto"``)."""
        return self.physics_step == "auto"

    def settle_time_of(self, duration: float) -> float:
        """The settle time of a run of ``duration`` s (half of it by default)."""
        return settle_time_of(duration, self.settle_time)

    @property
    def step(self) -> float:
        """The integration step taken, in s.

        The longest one, the control period, with ``physics_step="auto"``.
        """
        if self.physics_step is None or self.physics_step == "auto":
            return self.control_period
        return float(self.physics_step)

    @property
    def substeps(self) -> int:
        """Physics steps per control period, >= 1 (the fewest when automatic)."""
        return round(self.control_period / self.step)

    def replace(self, **changes: Any) -> RunOptions:
        """These options with ``changes`` applied, validated again.

        Raises:
            ConfigurationError: On a name that is not an option (the message
                lists the options) or a value out of range.
        """
        unknown = sorted(set(changes) - set(field_names()))
        if unknown:
            raise ConfigurationError(
                f"unknown run option {', '.join(map(repr, unknown))}; the "
                f"options are {', '.join(field_names())}"
            )
        return dataclasses.replace(self, **changes)


def field_names() -> tuple[str, ...]:
    """The names of the run options, in declaration order."""
    return tuple(f.name for f in dataclasses.fields(RunOptions))


class CarriesRunOptions:
    """A study that carries its :class:`RunOptions` as ``options``.

    Its run options read as its own attributes (``scenario.control_period``),
    so that they are declared once, in :class:`RunOptions`.
    """

    options: RunOptions

    @property
    def control_period(self) -> float:
        """Zero-order-hold period, in s (``options.control_period``)."""
        return self.options.control_period

    @property
    def physics_step(self) -> float:
        """Integration step taken, in s (a whole divisor of the period)."""
        return self.options.step

    @property
    def integrator(self) -> Integrator:
        """``"rk4"`` or ``"semi_implicit_euler"`` (``options.integrator``)."""
        return self.options.integrator

    @property
    def coulomb_sign(self) -> CoulombSign:
        """``"per_stage"`` or ``"per_step"`` (``options.coulomb_sign``)."""
        return self.options.coulomb_sign

    @property
    def sensor(self) -> SensorModel | None:
        """Measurement model, or None for exact measurement (``options.sensor``)."""
        return self.options.sensor

    @property
    def engine(self) -> Engine:
        """Physics engine, ``"auto"``, ``"native"`` or ``"python"``."""
        return self.options.engine
