"""A progress bar on stderr that ticks as units of work finish (tqdm).

The benchmark and the readings both run batches the simulator reports no
progress within, so their bars tick per finished batch.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager


@contextmanager
def progress_bar(
    total: int, unit: str, desc: str, shown: bool = True
) -> Iterator[Callable[[int], object]]:
    """A bar of ``total`` units on stderr, closed on exit (also on an error).

    Args:
        total: Units of work the bar counts to, e.g. runs.
        unit: Name of one unit, e.g. ``"run"``.
        desc: Label in front of the bar, e.g. ``"benchmark"``.
        shown: Draw the bar; when False nothing is imported or drawn.

    Returns:
        A context manager yielding ``advance(n)``, to call with the units
        each finished step did.
    """
    if not shown:
        yield lambda n: None
        return
    from tqdm import tqdm

    bar = tqdm(total=total, unit=unit, desc=desc, file=sys.stderr)
    try:
        yield bar.update
    finally:
        bar.close()
