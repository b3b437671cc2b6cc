"""Monte Carlo campaigns: one draw's core, the pool, the table, the scheduler.

:mod:`.draw` (what one draw is and how its runs become rows, shared with the
worst-case search), :mod:`.montecarlo` (:func:`run_campaign`,
:func:`read_campaign`), :mod:`.failure` (a failure rate's exact interval,
and the rule that stops a campaign once it is shown below a target),
:mod:`.pool` (process pools that survive their workers), :mod:`.table`
(the table on disk, CSV or Parquet) and :mod:`.scheduler` (Dask scheduler
addresses).
"""

from robust_ctrl.campaign.draw import Draw, problem_for, run_task
from robust_ctrl.campaign.failure import (
    FailureRate,
    FailureTarget,
    TargetOutcome,
    failure_rate,
)
from robust_ctrl.campaign.montecarlo import (
    CampaignResult,
    RunStatistics,
    read_campaign,
    run_campaign,
)
from robust_ctrl.campaign.scheduler import connect_scheduler
from robust_ctrl.campaign.table import read_table

__all__ = [
    "CampaignResult",
    "Draw",
    "FailureRate",
    "FailureTarget",
    "RunStatistics",
    "TargetOutcome",
    "connect_scheduler",
    "failure_rate",
    "problem_for",
    "read_campaign",
    "read_table",
    "run_campaign",
    "run_task",
]
