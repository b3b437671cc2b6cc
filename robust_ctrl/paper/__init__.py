"""The paper's Section 6: its scenario, its readings, its IAE table.

:class:`PaperScenario` and Table 3 (:mod:`.scenario`), the paper's readings
side by side with its claims as computed verdicts (:mod:`.readings`) and the
benchmark that prints Table 3 beside ours (:mod:`.iae_table`). The paper's
reference and duration live beside Section 6's gains, in
:mod:`robust_ctrl.controllers.section6`, which the laws read.
"""

from robust_ctrl.controllers.section6 import PAPER_DURATION, paper_reference
from robust_ctrl.paper.iae_table import format_report, run_benchmark
from robust_ctrl.paper.readings import ALL_READINGS, format_readings, run_readings
from robust_ctrl.paper.scenario import TABLE_3, PaperScenario

__all__ = [
    "ALL_READINGS",
    "PAPER_DURATION",
    "TABLE_3",
    "PaperScenario",
    "format_readings",
    "format_report",
    "paper_reference",
    "run_benchmark",
    "run_readings",
]
