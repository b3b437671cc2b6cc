"""Every size cap of the toolkit, in one place.

A cap bounds a number a user chooses (a count, a duration, a magnitude) so
that what it sizes (memory, work, a derived count) stays finite and within a
machine. The library refuses a size above its cap where the size is created,
and the command line states the same cap in its options' ranges; an error
names the cap (``MAX_KNOTS = 1048576``) so that a user can find it here.
The list, with units and reasons, is also in ``docs/caps.md``.

This module imports nothing of robust_ctrl's: every floor may read it.
"""

from __future__ import annotations

import math
import os

# --- sizes that scale memory -------------------------------------------------

#: Most knots a task-space reference solves its inverse kinematics at (a
#: count). Each knot keeps q, dq, ddq and a quintic's six coefficients, about
#: 80 nv bytes (0.5 GB for 6 joints at the cap), and costs one Newton solve
#: (70 to 95 us measured on the SCARA and a UR5: under 2 min at the cap).
#: 2**20 knots are 87 min of path at the default 5 ms spacing, far beyond
#: any run of the paper's 6 s; a path longer than its run is solved over
#: the run only (``horizon=``).
MAX_KNOTS = 2**20
#: Most runs of one worst-case search (a count, ``budget=``): each evaluated
#: member's metrics are kept until the search ends.
MAX_BUDGET = 100_000
#: Most Monte Carlo draws of one campaign (a count, ``runs=``, ``--runs``):
#: every draw, and every row of the table, is held in memory.
MAX_DRAWS = 100_000
#: Most bytes the arrays of one full log may take (1 GiB, a 6-DOF run of
#: 40 min at 1 kHz): a recorded log is refused above it before it is
#: allocated, and a saved one before it is read, so that any log the
#: toolkit records it can load again.
MAX_LOG_BYTES = 2**30
#: Most joints in a robot model (a count, of every ``<joint>`` of a URDF,
#: fixed ones included): counted in the safe XML pass before any parser
#: sees the file, since Pinocchio's parser recurses once per link and
#: overflows its stack on a chain of some thousands. Manipulators have 6
#: to 50, humanoids and hands some hundreds.
MAX_JOINTS = 1024
#: Most draws simulated together in one batch of a campaign (a count,
#: ``--task-size``): 128 draws x 8 laws is 1024 runs in lockstep, whose
#: chunk buffers (4096 instants) take about 400 MB.
MAX_TASK_SIZE = 128
#: Largest process pool (a count, ``--workers``): more processes than this
#: only contend for the cores and each holds a copy of the model.
MAX_WORKERS = 4 * (os.cpu_count() or 1)
#: Most characters of one cell of a campaign table (a count): a message is
#: cut there when written, and a stored cell past it (no table this version
#: writes) is refused on resume, so that a hostile partial cannot make a
#: resume hold megabytes per row.
MAX_FIELD = 16_384

# --- ranges of the command line's numbers --------------------------------------

#: Longest run, in s (11.6 days): a sanity bound, far beyond any study of the
#: paper's 6 s, that keeps every derived count finite.
MAX_DURATION = 1e6
#: Largest drawn payload, in kg (the SCARA's links weigh 3 to 15 kg).
MAX_PAYLOAD = 1e3
#: Largest drawn disturbance amplitude, in N m (N for a prismatic joint).
MAX_DISTURBANCE = 1e4
#: Largest encoder noise deviation and initial error, in rad: beyond half a
#: turn an angle's error means nothing more.
MAX_ANGLE = math.pi
#: Longest wait for a Dask scheduler, in s (one hour).
MAX_SCHEDULER_TIMEOUT = 3600.0
#: Largest rotor armature, in kg m^2: a sanity bound (geared rotors reflect
#: 1e-3 to 10 kg m^2).
MAX_ARMATURE = 1e4
#: Largest joint-space reference frequency, in rad / s (1.6 kHz, beyond any
#: actuator's bandwidth).
MAX_FREQUENCY = 1e4
#: Largest switching gain a benchmark takes, in N m: a sanity bound, 10^3
#: times the paper's largest torque.
MAX_GAIN = 1e6
