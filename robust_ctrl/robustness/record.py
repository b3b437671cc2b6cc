"""The members a robustness study has evaluated, on disk: what a resume replays.

Every run of a study (each worst-case search's members, each Monte Carlo
baseline's draws) is a campaign row (:mod:`robust_ctrl.campaign.table`),
written as it finishes to the append log of a campaign table, with two
more columns that key it: ``search`` (``alpha=0.5``: the worst-case search
of the margin step at that alpha; ``monte_carlo``: the baseline) and
``plan`` (the seed, budget and box every search of the study shares). With
the row's ``controller`` (the law) and ``draw`` (the member's place in its
search) that is the key a resumed study looks a member up by; the member's
drawn parameters, which the row holds, must then be the ones asked for.

A search asks for its members as a deterministic function of its seed and
of the values of the members before them, so a resumed study asks for the
same members in the same order, finds the evaluated ones here, and runs
only the rest: its result is an uninterrupted study's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from robust_ctrl.campaign.draw import Draw, draw_parameters, study_conditions
from robust_ctrl.campaign.table import (
    Row,
    TableFile,
    campaign_columns,
    open_output,
    stored_conditions_differ,
)
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.uncertainty import UncertaintyDistribution

#: The columns a study's rows add to a campaign's: which search, which plan.
KEY_COLUMNS = ("search", "plan")


def search_columns(nv: int, n_links: int) -> list[str]:
    """A study table's columns: a campaign table's, keyed (:data:`KEY_COLUMNS`)."""
    columns = campaign_columns(nv, n_links)
    at = columns.index("controller") + 1
    return [*columns[:at], *KEY_COLUMNS, *columns[at:]]


class SearchRecord:
    """A study's evaluated members: looked up by key, appended as they finish.

    Build it with :meth:`open`.

    Args:
        table: The output, its lock held and its log started.
        stored: The rows found on disk, by (law, search, draw).
        plan: This study's ``plan`` column.
    """

    def __init__(
        self, table: TableFile, stored: Mapping[tuple[str, str, int], Row], plan: str
    ) -> None:
        self.table = table
        self.stored = dict(stored)
        self.plan = plan
        self.path = table.path
        #: The rows of this study, in the order it asked for them.
        self.rows: list[Row] = []

    @classmethod
    def open(
        cls,
        out: str | Path,
        base: TrackingProblem,
        controllers: Sequence[str],
        plan: str,
        *,
        overwrite: bool = False,
        resume: bool = False,
        varies: Sequence[str] = (),
    ) -> SearchRecord:
        """Check and open a study's output before any run.

        Args:
            out: The table, ``.csv`` or ``.parquet``.
            base: The study (its spec the one the rows are judged by).
            controllers: The study's laws.
            plan: What every search of the study shares (seed, budget, box).
            overwrite: Replace an existing ``out``.
            resume: Continue the study an existing ``out`` (and its log)
                holds.
            varies: Condition columns that differ from member to member
                (``reference``, for a search over the reference): not
                compared with the study's, but member by member at
                :meth:`lookup`.

        Returns:
            The record, its log started with the stored rows.

        Raises:
            ConfigurationError: As :func:`~robust_ctrl.campaign.table.open_output`;
                with ``resume``, if a stored row is malformed, of another
                table format, of another law, plan or condition (named, with
                both values) — all before anything is written.
        """
        nominal = base.nominal
        table = open_output(
            out,
            search_columns(nominal.nv, len(nominal.joint_names)),
            overwrite,
            resume,
        )
        try:
            stored: dict[tuple[str, str, int], Row] = {}
            if resume:
                conditions = study_conditions(base, controllers)
                for row in table.read():
                    law = str(row["controller"])
                    if law not in conditions:
                        raise ConfigurationError(
                            f"out: {str(table.path)!r} holds law {law!r}, not "
                            f"among this study's {list(controllers)}; pass "
                            "overwrite=True (--overwrite)"
                        )
                    if row["plan"] != plan:
                        raise ConfigurationError(
                            f"out: {str(table.path)!r} holds another study: its "
                            f"rows have plan {row['plan']!r}, this study "
                            f"{plan!r}; resume with the same seed, budget and "
                            "box, or pass overwrite=True (--overwrite)"
                        )
                    shared = {
                        k: v for k, v in conditions[law].items() if k not in varies
                    }
                    differ = stored_conditions_differ(table.path, row, shared)
                    if differ is not None:
                        raise ConfigurationError(differ)
                    # the last copy wins, as in a campaign's log
                    stored[(law, str(row["search"]), int(str(row["draw"])))] = row
            table.start(list(stored.values()))
        except BaseException:
            table.release()
            raise
        return cls(table, stored, plan)

    def lookup(
        self,
        law: str,
        search: str,
        draw: Draw,
        distribution: UncertaintyDistribution,
        reference: str | None = None,
    ) -> Row | None:
        """The stored row of a member; None if it was not evaluated.

        Args:
            law: Controller key.
            search: The search's label.
            draw: The member asked for.
            distribution: The box it is drawn from.
            reference: The member's own reference fingerprint
                (:func:`~robust_ctrl.campaign.draw.reference_fingerprint`)
                when the reference varies by member; None: the study's.

        Raises:
            ConfigurationError: If the stored member is not ``draw`` (its
                drawn parameters or its reference differ: another box or
                start).
        """
        row = self.stored.get((law, search, draw.index))
        if row is None:
            return None
        asked = draw_parameters(draw, distribution)
        if reference is not None:
            asked["reference"] = reference
        for column, value in asked.items():
            if row[column] != value:
                raise ConfigurationError(
                    f"out: {str(self.path)!r} was searched differently: member "
                    f"{draw.index} of the {law} search {search} has {column} = "
                    f"{row[column]!r}, this study asks for {value!r}; pass "
                    "overwrite=True (--overwrite)"
                )
        return row

    def append(self, rows: Sequence[Row], search: str) -> None:
        """Write new rows of ``search`` to the log (flushed) as they come."""
        keyed = [{**row, "search": search, "plan": self.plan} for row in rows]
        self.table.append(keyed)
        for row in keyed:
            self.stored[(str(row["controller"]), search, int(str(row["draw"])))] = row

    def keep(self, law: str, search: str, draws: Sequence[int]) -> dict[int, Row]:
        """Add the stored rows of ``draws`` to the study's, in this order.

        Called once a batch is complete, so that the table is in the order
        the study asked for its members, whatever order they finished in.

        Returns:
            The rows kept, by draw.
        """
        kept = {index: self.stored[(law, search, index)] for index in draws}
        self.rows += kept.values()
        return kept

    def finish(self, complete: bool) -> None:
        """Write the table and let go of the output.

        Args:
            complete: Whether the study ended: the table is then its rows in
                the order it asked for them (an uninterrupted study's, byte
                for byte). Otherwise every stored row and every new one are
                kept, for a later resume.
        """
        if complete:
            self.table.finish(self.rows)
            return
        self.table.finish(list(self.stored.values()))
