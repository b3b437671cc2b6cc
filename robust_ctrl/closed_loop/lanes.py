"""How the runs of a batch compute: in law groups, or one by one in lanes.

A :class:`LawGroup` is the runs of one law that compute in one call (a
:class:`~robust_ctrl.controllers.base.LawBatch`); a :data:`Lane` is a run
whose law computes alone (no batch, or a batch that gave up).
"""

from __future__ import annotations

from collections.abc import Callable

from robust_ctrl._validation import FloatArray, IntArray
from robust_ctrl.controllers.base import (
    BatchState,
    Controller,
    LawBatch,
    TrackingState,
    law_batch,
)
from robust_ctrl.engine.physics import (
    rows_of,
)
from robust_ctrl.reference.base import ReferencePoint

#: An unbatched run in the hot loop: its index, its law's bound compute and
#: advance, its state log (None when stateless) and the law.
Lane = tuple[
    int,
    Callable[[TrackingState], FloatArray],
    Callable[[TrackingState, float], None],
    FloatArray | None,
    Controller,
]


class LawGroup:
    """The runs of one law that compute in one call (a :class:`LawBatch`).

    Attributes:
        runs: The batch's run indices, in order.
        law: Their :class:`LawBatch`.
        rows: ``runs`` as an index into the logs' run axis (a slice where
            evenly spaced, so no copy is taken).
        states: Logged law states of the chunk, shape (C + 1, B0, k), for
            the B0 runs the group started with (None for a stateless law).
        slots: Where the current runs sit among those B0.
    """

    def __init__(
        self, runs: list[int], law: LawBatch, states: FloatArray | None
    ) -> None:
        self.runs, self.law, self.rows = runs, law, rows_of(runs)
        self.states = states
        # a run's column in ``states``, and its controller
        self.slot = {b: i for i, b in enumerate(runs)}
        self.controllers = dict(zip(runs, law.controllers, strict=True))
        self.slots: slice | IntArray = slice(None)

    def without(self, b: int) -> None:
        """Drop run ``b`` (stopped): the rest go on in a rebuilt batch.

        Every controller first takes its state from the batch, so the
        rebuilt batch starts where this one was and the stopped run's
        controller keeps where it stopped.
        """
        self.law.write_back()
        self.runs = [r for r in self.runs if r != b]
        if self.runs:
            law = law_batch([self.controllers[r] for r in self.runs])
            assert law is not None  # the same controllers batched before
            self.law = law
            self.rows = rows_of(self.runs)
            self.slots = rows_of([self.slot[r] for r in self.runs])

    def true_state(
        self,
        Q: FloatArray,
        V: FloatArray,
        t: float,
        r: ReferencePoint,
        E: FloatArray,
        DE: FloatArray,
    ) -> BatchState:
        """The group's rows of the period's true states."""
        rows = self.rows
        return BatchState(t, Q[rows], V[rows], r, E[rows], DE[rows])
