"""How long the native engine's OpenMP threads spin before they sleep.

Imported first by the package, before anything loads Pinocchio, which loads
GNU libgomp: libgomp reads its settings once, when it is loaded. A batch on
two threads with a law called back in Python, or measured, meets them at a
barrier every control period (an all-compiled one every 1024 periods, see
robust_ctrl.native's ControlLoop::walk); libgomp's default
spin (300 000 iterations) then has a thread that waits burn its core, which on
a machine busier than its cores takes the core the other thread needs. The
paper benchmark (10 runs, 60 000 periods, 2 threads, 2 cores) measured on
17 December 2026: 7.1 s quiet and 40 s beside three busy processes with the
default; 6.9 s and 23 s with a spin of 20 000; 8.3 s and 22 s with
``OMP_WAIT_POLICY=passive``. So 20 000 is the default here, unless the user
set either variable (theirs is kept) or libgomp was loaded before
``import robust_ctrl`` (then this has no effect).
"""

from __future__ import annotations

import os

#: libgomp's spin count before a waiting thread sleeps, set where the user set none.
SPIN_COUNT = "20000"

if "GOMP_SPINCOUNT" not in os.environ and "OMP_WAIT_POLICY" not in os.environ:
    os.environ["GOMP_SPINCOUNT"] = SPIN_COUNT
