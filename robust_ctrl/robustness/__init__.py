"""How robust is a design: verdicts, worst cases and margins.

* :class:`TrackingSpec` / :class:`Verdict` (:mod:`robust_ctrl.engine.spec`): what a
  run must achieve, and the judgement of a run against it;
* :class:`UncertaintyBox` (:mod:`.box`): the declared uncertainty as a box
  of named parameters, scaled by alpha;
* :func:`worst_case` (:mod:`.search`): the member of the box that breaks a
  law the most, found by vertices, a Latin hypercube, then pattern searches
  and CMA-ES runs of growing population (:func:`maximise`, :mod:`.phases`,
  which runs on a plain function of the unit box too:
  :class:`FunctionObjective`), each generation or poll one batch of runs,
  with the runs it took and what the last quarter of its budget added (a
  Ctrl-C raises :class:`~robust_ctrl.errors.SearchInterrupted` with the
  worst so far);
* :class:`ReferenceBox` (:mod:`.reference_box`): the reference's amplitude
  and frequency (a task-space circle's radius, angular speed and centre) as
  coordinates a search moves in beside the plant's
  (``worst_case(..., reference_box=...)``), each candidate checked for
  feasibility before it runs;
* :func:`robustness_margin` (:mod:`.margin`): the largest alpha for which the
  worst case found still meets the spec, beside the sufficient margin the
  continuous-time theory gives;
* :func:`motor_margin` (:mod:`.motor_margin`): the largest motor lag (or
  delay) at which a law designed for the ideal motor still meets the spec,
  by doubling then bisection, with the chattering at the margin lag;
* :func:`verify` (:mod:`.verify`): design, then verify, redesigning while
  the spec fails.
"""

from robust_ctrl.engine.spec import TrackingSpec, Verdict, default_spec
from robust_ctrl.robustness.box import UncertaintyBox
from robust_ctrl.robustness.evaluator import Evaluation
from robust_ctrl.robustness.margin import Margin, robustness_margin, sufficient_margin
from robust_ctrl.robustness.motor_margin import (
    MotorMargin,
    lag_chattering,
    motor_margin,
    with_motor_value,
)
from robust_ctrl.robustness.phases import FunctionObjective, maximise
from robust_ctrl.robustness.reference_box import ReferenceBox
from robust_ctrl.robustness.search import WorstCase, worst_case
from robust_ctrl.robustness.verify import Verification, verify

__all__ = [
    "Evaluation",
    "FunctionObjective",
    "Margin",
    "MotorMargin",
    "ReferenceBox",
    "TrackingSpec",
    "UncertaintyBox",
    "Verdict",
    "Verification",
    "WorstCase",
    "default_spec",
    "lag_chattering",
    "maximise",
    "motor_margin",
    "robustness_margin",
    "sufficient_margin",
    "verify",
    "with_motor_value",
    "worst_case",
]
