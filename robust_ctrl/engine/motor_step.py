"""A joint motor inside the physics: the torque a joint gets over each period.

The model is :mod:`robust_ctrl.model.motor`'s: the command tau_c (held over
each control period, already clipped to the effort limits) is rounded to
the resolution r, delayed by d and lagged by tau_m,

    u(t) = r round(sat(tau_c(t - d)) / r),   tau_m d(tau_a)/dt = u - tau_a.

Rounding commutes with the delay, so each command is rounded once, when it
is issued, and queued. With d = m T + f (m whole periods, 0 <= f < T) joint
i applies, inside the period [t_k, t_k + T), the command of period k - m - 1
until t_k + f and that of period k - m from then on: the period falls into
pieces at the distinct f of the joints (:attr:`MotorTiming.starts`), inside
which every u is constant. No step passes the start of a piece: a fixed
step that would is split there, an automatic substep lands on it.

The lag is solved exactly, not integrated: under a constant u,

    tau_a(t) = u + (tau_a(t0) - u) exp(-(t - t0) / tau_m),

so the step evaluates each stage's torque at the stage's own time and
carries tau_a from substep to substep at its exact value. The lag's state
therefore adds no integration error of its own (what the issue asks of
"the lag's state in the error control" holds with a zero error), and where
the applied torque varies inside a substep the arm's error estimate sees it
through the stages (Dormand-Prince's seven, RK4's four), as it sees any
time-varying input. A joint without a lag (tau_m = 0) takes u at once.

State of a run: tau_a and the rounded commands in flight. It starts at
rest with the first command: before t = 0 the motor is taken to have
applied the first command for ever (tau_a(0) = u(0), every queued command
the first one). A run starts from a state the robot holds (the reference's
start), for which the first command is the torque that holds it; a zero
history would drop the arm under gravity for the delay, and start the lag
with a step from 0 that no real start has.

The log's ``tau_applied`` row k is the mean of tau_a over [t_k, t_k + T)
(exact: the integral of the closed form), the last row the mean over the
period the last command would start; ``tau`` stays the command.
:class:`MotorTiming` and :class:`MotorState` are the reference arithmetic;
the compiled ``Stepper`` repeats them operation for operation.
"""

from __future__ import annotations

import math

import numpy as np

from robust_ctrl._validation import FloatArray
from robust_ctrl.model.motor import JointMotor

#: Instants within this fraction of the period of one another are one.
SNAP = 1e-9


class MotorTiming:
    """What a plant's motor does inside every control period (constants).

    Args:
        motor: The plant's motor; not ideal.
        period: Control period T, in s.
    """

    def __init__(self, motor: JointMotor, period: float) -> None:
        assert motor.time_constant is not None and motor.delay is not None
        assert motor.resolution is not None
        self.period = period
        self.nv = motor.nv
        #: tau_m, and 1 / tau_m (inf where no lag), shape (nv,).
        self.lag = motor.time_constant.copy()
        with np.errstate(divide="ignore"):
            self.rate = np.where(self.lag > 0.0, 1.0 / self.lag, np.inf)
        self.lagged = np.flatnonzero(self.lag > 0.0)
        self.resolution = motor.resolution.copy()
        self.rounds = bool(np.any(self.resolution > 0.0))
        # a delay within SNAP of a whole number of periods is that number
        whole = np.floor(motor.delay / period + SNAP)
        switch = motor.delay - whole * period
        #: Whole periods m, shape (nv,), and the offset f in [0, T) at which
        #: the newer command takes over, in s.
        self.whole = whole.astype(np.int64)
        self.switch = np.where(switch <= SNAP * period, 0.0, switch)
        #: Commands each run keeps: the newer and the older of the oldest joint.
        self.depth = int(self.whole.max()) + 2
        ends = np.unique(np.append(self.switch[self.switch > 0.0], period))
        #: Each piece's start and end offsets in the period, in s.
        self.starts = np.concatenate(([0.0], ends[:-1]))
        self.ends = ends
        #: Each piece's share of the period (1.0 exactly for one piece).
        self.weights = (ends - self.starts) / period
        #: Per piece, the joints that take the newer command, (pieces, nv).
        self.newer = self.switch[None, :] <= self.starts[:, None]

    def fixed_steps(
        self, substeps: int
    ) -> tuple[FloatArray, FloatArray, np.ndarray, FloatArray, FloatArray, FloatArray]:
        """The fixed steps of a period, split where a piece starts.

        Args:
            substeps: Fixed steps per period, >= 1.

        Returns:
            Offsets (S,) and lengths (S,) in s, piece indices (S,), and per
            step the lag factors exp(-L / (2 tau_m)), exp(-L / tau_m) and
            tau_m (1 - exp(-L / tau_m)), each (S, nv) (0 without a lag).
        """
        period = self.period
        h = period / substeps
        offsets: list[float] = []
        lengths: list[float] = []
        for i in range(substeps):
            a = i * h
            cuts = [
                float(s)
                for s in self.starts[1:]
                if a + SNAP * period < s < a + h - SNAP * period
            ]
            if not cuts:
                offsets.append(a)
                lengths.append(h)
                continue
            points = [a, *cuts]
            offsets.extend(points)
            lengths.extend(np.diff([*points, a + h]).tolist())
        offsets_array, lengths_array = np.array(offsets), np.array(lengths)
        # a piece that starts within SNAP of a grid point starts on it
        piece = np.searchsorted(self.starts, offsets_array + SNAP * period, "right") - 1
        with np.errstate(invalid="ignore"):
            half = np.where(
                self.lag > 0.0, np.exp(-(0.5 * lengths_array[:, None]) * self.rate), 0.0
            )
            full = np.where(
                self.lag > 0.0, np.exp(-lengths_array[:, None] * self.rate), 0.0
            )
            gain = np.where(
                self.lag > 0.0,
                self.lag * -np.expm1(-lengths_array[:, None] * self.rate),
                0.0,
            )
        return offsets_array, lengths_array, piece, half, full, gain

    def stage_factors(self, h: float, nodes: tuple[float, ...]) -> FloatArray:
        """exp(-c h / tau_m) at each node c, and tau_m (1 - exp(-h / tau_m)).

        libm's exp and expm1 (``math``), as the compiled step calls them.

        Args:
            h: The substep, in s.
            nodes: The stage nodes c (fractions of h).

        Returns:
            Shape (len(nodes) + 1, nv); rows of joints without a lag are 0.
        """
        out = np.zeros((len(nodes) + 1, self.nv))
        for i in self.lagged:
            rate = float(self.rate[i])
            for n, c in enumerate(nodes):
                out[n, i] = math.exp(-(c * h) * rate)
            out[len(nodes), i] = float(self.lag[i]) * -math.expm1(-h * rate)
        return out


class MotorState:
    """The motor state of a set of runs of one plant: tau_a and the queue.

    Args:
        timing: The plant's :class:`MotorTiming`.
        shape: (nv,) for one run, (B, nv) for B runs stepped together.
    """

    def __init__(self, timing: MotorTiming, shape: tuple[int, ...]) -> None:
        self.timing = timing
        #: The torque applied now, tau_a.
        self.applied = np.zeros(shape)
        #: Rounded commands, newest first, shape (*shape, depth).
        self.queue = np.zeros((*shape, timing.depth))
        self.started = False
        self._index = np.broadcast_to(timing.whole[:, None], (*shape, 1))

    def rounded(self, command: FloatArray) -> FloatArray:
        """The command rounded to each joint's resolution (unchanged where 0)."""
        timing = self.timing
        if not timing.rounds:
            return command
        r = timing.resolution
        step = np.where(r > 0.0, r, 1.0)
        return np.where(r > 0.0, r * np.rint(command / step), command)

    def inputs(self, queue: FloatArray) -> list[FloatArray]:
        """Each piece's u from a queue (newest first), ``[(*shape)] * pieces``."""
        newer = np.take_along_axis(queue, self._index, -1)[..., 0]
        older = np.take_along_axis(queue, self._index + 1, -1)[..., 0]
        return [np.where(mask, newer, older) for mask in self.timing.newer]

    def take(self, command: FloatArray) -> list[FloatArray]:
        """Queue this period's command; each piece's u over the period.

        The first command fills the queue and sets tau_a (the run at rest).
        """
        rounded = self.rounded(command)
        if not self.started:
            self.queue[...] = rounded[..., None]
            self.applied = rounded.copy()
            self.started = True
        else:
            self.queue[..., 1:] = self.queue[..., :-1].copy()
            self.queue[..., 0] = rounded
        return self.inputs(self.queue)

    def enter(self, u: FloatArray) -> None:
        """A piece begins under u: a joint without a lag takes it at once."""
        self.applied = np.where(self.timing.lag > 0.0, self.applied, u)

    def piece_mean(self, inputs: list[FloatArray]) -> FloatArray:
        """The sum over pieces of u times the piece's share of the period."""
        weights = self.timing.weights
        mean = inputs[0] * weights[0]
        for u, w in zip(inputs[1:], weights[1:], strict=True):
            mean = mean + u * w
        return mean

    def tail(self, command: FloatArray) -> FloatArray:
        """The mean tau_a over the period ``command`` would start; state kept.

        For the log's last row, whose period the run does not simulate (the
        motor does not depend on the arm): each piece's lag solved whole.
        """
        timing = self.timing
        rounded = self.rounded(command)
        applied: FloatArray
        if self.started:
            queue = np.concatenate((rounded[..., None], self.queue[..., :-1]), -1)
            applied = self.applied
        else:
            queue = np.repeat(rounded[..., None], timing.depth, -1)
            applied = rounded
        inputs = self.inputs(queue)
        lagsum = np.zeros_like(applied)
        for u, start, end in zip(inputs, timing.starts, timing.ends, strict=True):
            applied = np.where(timing.lag > 0.0, applied, u)
            factors = timing.stage_factors(float(end - start), (1.0,))
            gap = applied - u
            lagsum = lagsum + gap * factors[1]
            applied = u + gap * factors[0]
        return self.piece_mean(inputs) + lagsum / timing.period
