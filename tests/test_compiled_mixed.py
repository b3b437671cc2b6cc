"""The compiled loop beyond the built-in laws: mixed batches, sensed, delayed, tanh.

Each case runs the same batch on the Python engine (numpy laws, numpy
physics: the reference) and on the native engine, and checks the native
run against it, and what each outcome says ran (``engine``, ``compiled``).
"""

import warnings

import numpy as np
import pytest

from robust_ctrl.campaign.montecarlo import run_campaign
from robust_ctrl.campaign.table import campaign_columns
from robust_ctrl.closed_loop.inputs import instants_of
from robust_ctrl.closed_loop.simulation import simulate_many
from robust_ctrl.controllers.base import Controller
from robust_ctrl.controllers.pd_smc import PDSlidingModeController
from robust_ctrl.controllers.smc import SlidingModeController
from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.engine.sensor import Sensor
from robust_ctrl.errors import CompiledLoopNotice, ControllerFailed
from robust_ctrl.model.plant import Plant
from robust_ctrl.model.uncertainty import UncertaintyDistribution
from robust_ctrl.native.extension import law_rows, native_available
from robust_ctrl.paper.scenario import PaperScenario

pytestmark = pytest.mark.skipif(
    not native_available(), reason="the compiled engine was not built"
)

#: The built-in laws of the mixed batch (every registered key but PID).
BUILT_IN = (
    "smc_sgn",
    "smc_sat",
    "pd_smc",
    "adaptive_additive",
    "adaptive_switching",
    "pd",
    "computed_torque",
)


class TanhPD(Controller):
    """A user's own law, no batch and so no compiled twin: PD plus k tanh(S)."""

    def __init__(self, nv, fail_at=None):
        self.nv = nv
        self.gamma = np.full(nv, 5.0)
        self.fail_at = fail_at

    def compute(self, x):
        if self.fail_at is not None and x.t >= self.fail_at:
            raise RuntimeError("the user's law gave up")
        S = self.gamma * x.e + x.de
        return 300.0 * x.e + 60.0 * x.de + 2.0 * np.tanh(S / 0.05)

    def velocity_gain(self, x):
        return np.diag(np.full(self.nv, 60.0))


@pytest.fixture(scope="module")
def paper():
    return PaperScenario(duration=0.1).problem()


def run(problem, make_laws, engine, **options):
    """Outcomes of the laws ``make_laws()`` on ``engine``, and the notices raised."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        outcomes = simulate_many(
            problem.plant(),
            make_laws(),
            problem.reference,
            problem.duration,
            options=problem.options.replace(engine=engine, **options),
        )
    notices = [str(w.message) for w in caught if w.category is CompiledLoopNotice]
    return outcomes, notices


def assert_same_runs(python, native, tolerance=0.0):
    for a, b in zip(python, native, strict=True):
        assert type(a) is type(b)
        a = a.log if isinstance(a, ControllerFailed) else a
        b = b.log if isinstance(b, ControllerFailed) else b
        for field in ("q", "dq", "tau", "controller_state"):
            if tolerance == 0.0:
                np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
            else:
                np.testing.assert_allclose(
                    getattr(a, field), getattr(b, field), rtol=0.0, atol=tolerance
                )


def test_a_user_law_runs_in_python_and_the_built_in_laws_stay_compiled(paper):
    def laws():
        return [paper.controller(n) for n in BUILT_IN] + [TanhPD(4)]

    python, _ = run(paper, laws, "python")
    before = law_rows()
    native, notices = run(paper, laws, "native")
    after = law_rows()
    assert_same_runs(python, native)
    assert [o.engine for o in python] == ["python"] * 8
    assert [o.compiled for o in python] == [False] * 8
    assert [o.engine for o in native] == ["native"] * 8
    assert [o.compiled for o in native] == [True] * 7 + [False]
    # the built-in twins computed every instant of their runs
    n = instants_of(paper.duration, paper.options.control_period)
    assert after["pd"] - before["pd"] == n + 1
    assert after["smc"] - before["smc"] == 2 * (n + 1)
    # said once, naming the law that runs in Python
    assert len(notices) == 1 and "TanhPD" in notices[0]


def test_a_user_law_that_fails_stops_alone_in_a_compiled_batch(paper):
    def laws():
        return [paper.controller("pd_smc"), TanhPD(4, fail_at=0.05), TanhPD(4)]

    python, _ = run(paper, laws, "python")
    native, _ = run(paper, laws, "native")
    assert isinstance(native[1], ControllerFailed)
    assert "gave up" in str(native[1]) and native[1].time == pytest.approx(0.05)
    assert_same_runs(python, native)
    assert [o.compiled for o in (native[0], native[1].log, native[2])] == [
        True,
        False,
        False,
    ]


@pytest.mark.parametrize(
    "options",
    [
        {"delay": 3},
        {"sensor": Sensor(position_noise=1e-4, velocity_noise=1e-3, seed=7)},
        {
            "sensor": Sensor(
                position_noise=1e-5,
                encoder_resolution=1e-5,
                velocity="filtered_difference",
                cutoff_hz=200.0,
                seed=3,
            ),
            "delay": 2,
        },
    ],
    ids=["delayed", "noisy", "quantised-filtered-delayed"],
)
def test_sensed_and_delayed_batches_run_compiled_to_the_bit(paper, options):
    # the sensors' noise is numpy's, drawn from each run's own stream in
    # Python and handed to the compiled laws: the same bits as numpy's loop
    def laws():
        return [paper.controller(n) for n in BUILT_IN] + [TanhPD(4)]

    python, _ = run(paper, laws, "python", **options)
    native, _ = run(paper, laws, "native", **options)
    assert_same_runs(python, native)
    assert [o.compiled for o in native] == [True] * 7 + [False]


def test_tanh_switching_runs_compiled_within_libm_rounding(paper):
    # libm's tanh (the compiled twins') and numpy's may differ in the last
    # bit; over a 0.1 s closed loop that stays far below 1e-12
    def laws():
        return [
            PDSlidingModeController(4, switching="tanh"),
            SlidingModeController(paper.nominal_model(), switching="tanh"),
        ]

    python, _ = run(paper, laws, "python")
    before = law_rows()
    native, notices = run(paper, laws, "native")
    assert notices == []
    assert [o.compiled for o in native] == [True, True]
    assert law_rows()["pd_smc"] > before["pd_smc"]
    assert_same_runs(python, native, tolerance=1e-12)


def test_a_disturbed_plant_runs_on_the_python_engine_and_says_so(paper):
    disturbed = Plant.from_model(paper.true, disturbance=lambda t, q, dq: 0.0 * dq)
    with pytest.warns(CompiledLoopNotice, match="disturbance"):
        (outcome,) = simulate_many(
            disturbed, [paper.controller("pd")], paper.reference, 0.01
        )
    assert outcome.engine == "python" and outcome.compiled is False


def test_a_saved_log_keeps_what_ran_and_an_old_one_still_loads(paper, tmp_path):
    (log,) = simulate_many(
        paper.plant(), [paper.controller("pd")], paper.reference, 0.01
    )
    log.save(tmp_path / "new.npz")
    loaded = SimulationLog.load(tmp_path / "new.npz")
    assert (loaded.engine, loaded.compiled) == ("native", True)
    # format 2: the same arrays without the two members, marked 2
    with np.load(tmp_path / "new.npz") as archive:
        kept = [k for k in archive.files if k not in ("engine", "compiled")]
        arrays = {k: archive[k] for k in kept}
    arrays["robust_ctrl_simulation_log"] = np.array(2)
    np.savez(tmp_path / "old.npz", **arrays)
    old = SimulationLog.load(tmp_path / "old.npz")
    assert (old.engine, old.compiled) == (None, None)
    np.testing.assert_array_equal(old.q, log.q)


def test_campaign_tables_have_the_engine_and_compiled_columns():
    columns = campaign_columns(4, 4)
    assert columns.index("engine") + 1 == columns.index("compiled")


@pytest.mark.parametrize(
    ("distribution", "engine", "compiled"),
    [
        (UncertaintyDistribution(position_noise=1e-5), "native", 1),
        # a drawn disturbance is a Python callable: the Python engine
        (UncertaintyDistribution(disturbance=2.0), "python", 0),
    ],
    ids=["noisy", "disturbed"],
)
def test_a_campaign_row_says_what_ran(distribution, engine, compiled):
    base = PaperScenario(duration=0.02).problem()
    result = run_campaign(base, distribution, ("pd", "smc_sat"), 2, workers=1)
    assert {(r["engine"], r["compiled"]) for r in result.rows} == {(engine, compiled)}
    # the columns say it; the messages stay the runs' own
    assert not any("Python engine" in str(r["message"]) for r in result.rows)
