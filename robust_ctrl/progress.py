"""A progress bar on stderr that ticks as units of work finish (tqdm).

The benchmark and the readings both run batches the simulator reports no
progress within, so their bars tick per finished batch; a robustness study's
bar also shows, after it, the worst a search has found so far.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Protocol


class Advance(Protocol):
    """What a bar yields: ``advance(n)``, or ``advance(n, status)``."""

    def __call__(self, n: int, status: str | None = None) -> object:
        """Count ``n`` more units done; show ``status`` after the bar if given."""
        ...


@contextmanager
def progress_bar(
    total: int, unit: str, desc: str, shown: bool = True
) -> Iterator[Advance]:
    """A bar of ``total`` units on stderr, closed on exit (also on an error).

    Args:
        total: Units of work the bar counts to, e.g. runs.
        unit: Name of one unit, e.g. ``"run"``.
        desc: Label in front of the bar, e.g. ``"benchmark"``.
        shown: Draw the bar; when False nothing is imported or drawn.

    Returns:
        A context manager yielding ``advance(n, status=None)``, to call with
        the units each finished step did (0 to only show a new status, e.g.
        ``"smc_sat: worst 0.82 after 48 members"``).
    """
    if not shown:
        yield lambda n, status=None: None
        return
    from tqdm import tqdm

    bar = tqdm(total=total, unit=unit, desc=desc, file=sys.stderr)

    def advance(n: int, status: str | None = None) -> None:
        if status is not None:
            bar.set_postfix_str(status, refresh=False)
        bar.update(n)
        if n == 0:
            bar.refresh()

    try:
        yield advance
    finally:
        bar.close()
