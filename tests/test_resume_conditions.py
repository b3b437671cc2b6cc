"""Every condition that changes a campaign row is recorded, and a resume checks it.

The list is derived from the options themselves: each field of the run
options (:class:`RunOptions`) and of the study (:class:`TrackingProblem`)
is either recorded (changing it changes its condition column, which a
resume compares) or exempt with a reason (changing it leaves every number
of a row as it was, shown by running the row both ways). Then the table's
rows are validated on resume, with one line and nothing written.
"""

import csv
import dataclasses
import io
import math

import numpy as np
import pytest

from robust_ctrl.analysis.report import DesignReport
from robust_ctrl.campaign.draw import (
    NOT_CONDITIONS,
    Task,
    draw_conditions,
    lean_problem,
    run_task,
    study_conditions,
)
from robust_ctrl.campaign.montecarlo import run_campaign
from robust_ctrl.campaign.table import (
    CONDITION_COLUMNS,
    MAX_FIELD,
    ROW_METRICS,
    STR_COLUMNS,
)
from robust_ctrl.closed_loop.problem import TrackingProblem
from robust_ctrl.controllers.section6 import PAPER_GAMMA, paper_reference
from robust_ctrl.design.basis import DesignBasis
from robust_ctrl.engine.options import RunOptions
from robust_ctrl.engine.sensor import Sensor
from robust_ctrl.engine.spec import TrackingSpec
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.disturbance import SinusoidalDisturbance
from robust_ctrl.model.model_data import MODEL_DATA
from robust_ctrl.model.uncertainty import UncertaintyDistribution, scale_links
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.reference.joint_space import Sinusoid

DURATION = 0.05
CONTROLLERS = ("smc_sat", "computed_torque")
DISTRIBUTION = UncertaintyDistribution(initial_error=0.01)

#: Each recorded field, the condition column it changes, and a study that
#: differs from the base in that field alone.
RECORDED = {
    "control_period": ("control_period", {"control_period": 2e-4}),
    "physics_step": ("physics_step", {"physics_step": 5e-5}),
    "step_tolerance": (
        "step_tolerance_q",
        {"physics_step": "auto", "step_tolerance": (1e-9, 1e-7)},
    ),
    "max_substeps": ("max_substeps", {"physics_step": "auto", "max_substeps": 7}),
    "integrator": ("integrator", {"integrator": "semi_implicit_euler"}),
    "coulomb_sign": ("coulomb_sign", {"coulomb_sign": "per_stage"}),
    "sensor": ("sensor", {"sensor": Sensor(encoder_resolution=1e-4)}),
    "delay": ("delay", {"delay": 1}),
    "divergence_speed": ("divergence_speed", {"divergence_speed": 50.0}),
    "settle_time": ("settle_time", {"settle_time": 0.01}),
    "duration": ("duration", {"duration": 0.1}),
    "coulomb_model": ("coulomb_model", {"coulomb_model": "smooth"}),
    "effort_limits": ("effort_limits", {"effort_limits": True}),
    "q0": ("initial_state", {"q0": paper_reference().sample(0.0).q + 0.01}),
    "dq0": ("initial_state", {"dq0": np.full(4, 0.01)}),
    "spec": ("spec", {"spec": TrackingSpec(max_error=0.01)}),
    "reference": ("reference", "reference"),
    "nominal": ("model", "nominal"),
    "allow_infeasible": ("feasibility", "allow_infeasible"),
}
#: Fields whose own auto-step twin must be compared with an auto-step base.
AUTO_STEP = {"step_tolerance", "max_substeps"}


def _base():
    return PaperScenario(duration=DURATION).problem()


def _study_fields():
    run = {f.name for f in dataclasses.fields(RunOptions)}
    study = {f.name for f in dataclasses.fields(TrackingProblem)}
    return run | study


def _infeasible(allow):
    """A study whose reference leaves the SCARA's joint limits."""
    base = _base()
    reference = Sinusoid(offset=[0.0] * 4, amplitude=[20.0] * 4, frequency=1.0)
    basis = DesignBasis.build(
        base.nominal,
        reference,
        base.design.basis.uncertainty,
        base.control_period,
        PAPER_GAMMA,
        DURATION,
    )
    design = DesignReport.given(
        basis,
        {n: base.design.parameters(n) for n in CONTROLLERS},
        "the paper's gains",
        base.physics_step,
    )
    return dataclasses.replace(
        base,
        reference=reference,
        design=design,
        q0=None,
        dq0=None,
        allow_infeasible=allow,
    )


def _changed(field):
    _, change = RECORDED[field]
    base = _base()
    if field in AUTO_STEP:
        return dataclasses.replace(base, physics_step="auto"), dataclasses.replace(
            base, **change
        )
    if change == "reference":
        reference = Sinusoid(
            offset=[-0.2, 0.3, -0.3, 0.1], amplitude=[0.1] * 4, frequency=1.01
        )
        return base, dataclasses.replace(base, reference=reference)
    if change == "nominal":
        heavier = scale_links(base.nominal, np.full(4, 1.01), np.ones(4), np.ones(4))
        return base, dataclasses.replace(base, nominal=heavier)
    if change == "allow_infeasible":
        return _infeasible(False), _infeasible(True)
    return base, dataclasses.replace(base, **change)


def test_every_field_of_the_run_options_and_the_study_is_recorded_or_exempt():
    fields = _study_fields()
    recorded, exempt = set(RECORDED), set(NOT_CONDITIONS)
    assert not recorded & exempt
    assert fields == recorded | exempt, (
        f"not accounted for: {sorted(fields - recorded - exempt)}; "
        f"no such field: {sorted((recorded | exempt) - fields)}"
    )
    assert {column for column, _ in RECORDED.values()} <= set(CONDITION_COLUMNS)
    assert all(reason for reason in NOT_CONDITIONS.values())


@pytest.mark.parametrize("field", list(RECORDED))
def test_a_recorded_field_changes_its_condition_column(field):
    column, _ = RECORDED[field]
    before, after = _changed(field)
    old = study_conditions(before, CONTROLLERS)["smc_sat"]
    new = study_conditions(after, CONTROLLERS)["smc_sat"]
    assert old[column] != new[column]


def _numbers(rows):
    """Every number of the rows (the columns a field could change)."""
    return [
        {
            c: v
            for c, v in row.items()
            if c not in STR_COLUMNS and c not in ("compiled",)
        }
        for row in rows
    ]


def _field(problem, name):
    holder = problem.options if name in RunOptions.__dataclass_fields__ else problem
    return getattr(holder, name)


def _rows(base):
    draws = draw_conditions(DISTRIBUTION, base.nominal, 2, 3)
    return run_task(lean_problem(base), DISTRIBUTION, Task(tuple(draws)), CONTROLLERS)


EXEMPT_CHANGES = {
    "true": lambda b: dataclasses.replace(
        b, true=scale_links(b.nominal, np.full(4, 1.3), np.ones(4), np.ones(4))
    ),
    "disturbance": lambda b: dataclasses.replace(
        b,
        disturbance=SinusoidalDisturbance(np.full(4, 5.0), np.ones(4), np.zeros(4)),
    ),
    "engine": lambda b: dataclasses.replace(b, engine="python"),
    "threads": lambda b: dataclasses.replace(b, threads=2),
    "record": lambda b: dataclasses.replace(b, record="metrics"),
    "record_every": lambda b: dataclasses.replace(b, record_every=5),
    "check_period": lambda b: dataclasses.replace(b, check_period=False),
    # the same gains, designed for another declared set
    "design": lambda b: dataclasses.replace(
        b,
        design=PaperScenario(duration=DURATION, uncertainty_level=0.3).problem().design,
    ),
}


@pytest.mark.parametrize("field", sorted(set(NOT_CONDITIONS) - {"options"}))
def test_an_exempt_field_changes_no_number_of_a_row(field):
    base = _base()
    other = EXEMPT_CHANGES[field](base)
    changed, was = _field(other, field), _field(base, field)
    assert changed is not was and not (isinstance(was, str | int) and changed == was)
    assert study_conditions(other, CONTROLLERS) == study_conditions(base, CONTROLLERS)
    assert _numbers(_rows(other)) == _numbers(_rows(base))


def test_options_is_the_record_of_its_fields():
    # "options" is exempt as a field: each of its own fields is listed above
    assert {f.name for f in dataclasses.fields(RunOptions)} <= set(RECORDED) | set(
        NOT_CONDITIONS
    )
    assert "options" in NOT_CONDITIONS


def test_allow_infeasible_changes_the_rows_it_is_recorded_for():
    refused = _rows(_infeasible(False))
    allowed = _rows(_infeasible(True))
    assert {r["status"] for r in refused} == {"failed"}
    assert any(r["status"] != "failed" for r in allowed)


# --- resume: the Coulomb model, validated rows, the table format -------------


def _cli(capsys, *arguments):
    from robust_ctrl.cli.main import main

    code = main(list(arguments))
    return code, capsys.readouterr().err.strip().splitlines()


COMMON = (
    "montecarlo",
    "--runs",
    "3",
    "--duration",
    str(DURATION),
    "--controllers",
    *CONTROLLERS,
    "--seed",
    "3",
    "--workers",
    "1",
    "--no-progress",
)


@pytest.fixture(scope="module")
def smooth_partial(tmp_path_factory):
    """A campaign's log as a crash leaves it, written with --coulomb-model smooth."""
    from robust_ctrl.cli.main import main

    folder = tmp_path_factory.mktemp("smooth")
    out = folder / "mc.csv"
    assert main([*COMMON, "--out", str(out), "--coulomb-model", "smooth"]) == 0
    return out.read_bytes()


def _as_partial(tmp_path, data):
    """``data`` as the log of an interrupted campaign on ``mc.csv``."""
    out = tmp_path / "mc.csv"
    log = tmp_path / "mc.csv.partial.csv"
    log.write_bytes(data)
    return out, log


def _unchanged(tmp_path, log, data):
    assert log.read_bytes() == data
    assert sorted(p.name for p in tmp_path.iterdir()) == [log.name]


def test_a_smooth_coulomb_partial_resumed_under_the_default_is_refused(
    smooth_partial, tmp_path, capsys
):
    out, log = _as_partial(tmp_path, smooth_partial)
    code, err = _cli(capsys, *COMMON, "--out", str(out), "--resume")
    assert code == 2
    (line,) = err
    assert "coulomb_model = 'smooth', this study 'sign'" in line
    _unchanged(tmp_path, log, smooth_partial)


def _line(values):
    text = io.StringIO()
    csv.writer(text, lineterminator="\n").writerow(values)
    return text.getvalue()


def _edited(data, edit):
    """The table ``data`` with ``edit(row)`` applied to its first data row."""
    lines = data.decode().splitlines(keepends=True)
    header = next(csv.reader([lines[0]]))
    row = dict(zip(header, next(csv.reader([lines[1]])), strict=True))
    edit(row)
    return "".join([lines[0], _line(row.values()), *lines[2:]]).encode()


def _set(column, value):
    return lambda row: row.__setitem__(column, value)


BAD_ROWS = {
    "an ok row lacking a metric": (_set("iae_2", ""), "no value in column 'iae_2'"),
    "a status outside the vocabulary": (
        _set("status", "bogus"),
        "column 'status' holds 'bogus'",
    ),
    "a 200 kB field": (
        _set("message", "x" * 200_000),
        f"MAX_FIELD = {MAX_FIELD}",
    ),
    "a field past the cap but within csv's": (
        _set("message", "x" * (MAX_FIELD + 1)),
        f"MAX_FIELD = {MAX_FIELD}",
    ),
    "a negative draw": (_set("draw", "-1"), "column 'draw' holds -1"),
    "an older table format": (
        _set("table_format", "4"),
        "a campaign table of format 4, this version writes format 5",
    ),
}


@pytest.mark.parametrize("case", list(BAD_ROWS))
def test_a_malformed_partial_is_refused_in_one_line_before_anything_is_written(
    smooth_partial, tmp_path, capsys, case
):
    edit, message = BAD_ROWS[case]
    data = _edited(smooth_partial, edit)
    out, log = _as_partial(tmp_path, data)
    code, err = _cli(
        capsys, *COMMON, "--out", str(out), "--resume", "--coulomb-model", "smooth"
    )
    assert code == 2
    (line,) = err
    assert message in line
    _unchanged(tmp_path, log, data)


#: The columns each table format added (format 5: the model data, per joint).
ADDED_BY_FORMAT = {
    4: {"coulomb_model", "effort_limits", "feasibility", "sensor"}
    | {"reference", "initial_state", "model"},
    5: {f"{name}_{j}" for name in MODEL_DATA for j in range(1, 5)},
}


@pytest.mark.parametrize("older", [3, 4])
def test_a_partial_of_the_older_layout_is_refused_in_one_line(
    smooth_partial, tmp_path, capsys, older
):
    # an older format had none of the columns the later ones added
    lines = smooth_partial.decode().splitlines(keepends=True)
    header = next(csv.reader([lines[0]]))
    added = set().union(*(c for f, c in ADDED_BY_FORMAT.items() if f > older))
    assert added <= set(header)
    keep = [i for i, c in enumerate(header) if c not in added]

    def cut(number, line):
        values = next(csv.reader([line]))
        return _line(
            str(older) if number and header[i] == "table_format" else values[i]
            for i in keep
        )

    data = "".join(cut(n, line) for n, line in enumerate(lines)).encode()
    out, log = _as_partial(tmp_path, data)
    code, err = _cli(
        capsys, *COMMON, "--out", str(out), "--resume", "--coulomb-model", "smooth"
    )
    assert code == 2
    (line,) = err
    assert f"format {older}" in line and "format 5" in line
    _unchanged(tmp_path, log, data)


def test_the_library_refuses_the_same_rows_before_a_run(smooth_partial, tmp_path):
    data = _edited(smooth_partial, _set("status", "bogus"))
    out, log = _as_partial(tmp_path, data)
    ran = []
    with pytest.raises(ConfigurationError, match="'bogus'"):
        run_campaign(
            PaperScenario(duration=DURATION, coulomb_model="smooth").problem(),
            UncertaintyDistribution(),
            CONTROLLERS,
            3,
            seed=3,
            workers=1,
            out=out,
            resume=True,
            on_result=ran.append,
        )
    assert not ran
    _unchanged(tmp_path, log, data)


def test_a_resume_of_a_valid_partial_equals_a_straight_campaign(
    smooth_partial, tmp_path, capsys
):
    # the partial holds every draw: resuming it runs none and rewrites it as is
    out, _ = _as_partial(tmp_path, smooth_partial)
    code, _ = _cli(
        capsys, *COMMON, "--out", str(out), "--resume", "--coulomb-model", "smooth"
    )
    assert code == 0
    assert out.read_bytes() == smooth_partial
    rows = list(csv.DictReader(out.read_text().splitlines()))
    assert all(math.isfinite(float(r[f"{m}_1"])) for r in rows for m in ROW_METRICS)


@pytest.mark.parametrize(
    "command",
    [
        ("montecarlo", "--runs", "1"),
        ("robustness", "--budget", "4", "--steps", "1", "--duration", "0.2"),
    ],
)
def test_a_resume_with_nothing_to_resume_is_refused_before_any_run(
    command, capsys, tmp_path
):
    # a mistyped --out must not start the campaign again from its first draw
    out = tmp_path / "typo.csv"
    code, err = _cli(capsys, *command, "--out", str(out), "--resume")
    assert code == 2
    assert err == [
        f"robust-ctrl: error: --out: nothing to resume at {str(out)!r} (neither "
        "it nor 'typo.csv.partial.csv' exists); drop --resume to start"
    ]
    assert list(tmp_path.iterdir()) == []
