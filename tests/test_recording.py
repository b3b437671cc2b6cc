"""Recording: metrics-only runs in bounded memory, thinned logs, chunked runs."""

import tracemalloc
import warnings

import numpy as np
import pytest

from robust_ctrl.closed_loop import batch
from robust_ctrl.closed_loop.batch import CHUNK
from robust_ctrl.closed_loop.simulation import simulate, simulate_many
from robust_ctrl.controllers.pd import PDController
from robust_ctrl.engine.log import RunSummary, SimulationLog
from robust_ctrl.engine.metrics import TrackingMetrics
from robust_ctrl.errors import ConfigurationError, ControllerFailed, SimulationDiverged
from robust_ctrl.model.plant import Plant
from robust_ctrl.paper import paper_reference
from robust_ctrl.paper.scenario import PaperScenario

#: 1 s at 1e-4 s: 10001 instants, so the runs cross two chunk boundaries.
DURATION = 1.0
LAWS = ("adaptive_additive", "pd_smc")


@pytest.fixture(scope="module")
def problem():
    return PaperScenario(duration=DURATION, check_period=False).problem()


@pytest.fixture(scope="module")
def full(problem):
    return problem.run_many(LAWS)


def test_runs_cross_chunk_boundaries(full):
    assert full[0].t.shape[0] == 10001 > 2 * CHUNK


def test_metrics_only_equals_metrics_of_the_full_log(problem, full):
    summaries = problem.run_many(LAWS, record="metrics")
    for log, summary in zip(full, summaries, strict=True):
        assert isinstance(log, SimulationLog)
        assert isinstance(summary, RunSummary)
        expected = TrackingMetrics.from_log(log.t, log.e, log.tau)
        assert summary.metrics is not None
        for name in ("iae", "ise", "itae", "rms", "max_error", "energy", "tv"):
            np.testing.assert_allclose(
                getattr(summary.metrics, name),
                getattr(expected, name),
                rtol=1e-12,
                atol=0,
                err_msg=name,
            )
        assert np.array_equal(summary.metrics.peak_torque, expected.peak_torque)
        # the final state is the same arithmetic: bit for bit
        assert np.array_equal(summary.q, log.q[-1])
        assert np.array_equal(summary.dq, log.dq[-1])
        assert np.array_equal(summary.controller_state, log.controller_state[-1])
        assert summary.t_end == log.t[-1]
        assert summary.instants == log.t.shape[0]
    assert summaries[0].controller_state.shape == (4,)  # rho_hat


def test_record_every_keeps_every_kth_instant_and_the_last(problem, full):
    every = 7  # 10000 % 7 != 0, so the last instant is an extra row
    thinned = problem.run_many(LAWS, record_every=every)
    for log, thin in zip(full, thinned, strict=True):
        rows = np.r_[np.arange(0, log.t.shape[0], every), log.t.shape[0] - 1]
        for name in ("t", "q", "dq", "q_ref", "e", "de", "tau", "S"):
            assert np.array_equal(getattr(thin, name), getattr(log, name)[rows]), name
        assert np.array_equal(thin.controller_state, log.controller_state[rows])


def test_a_diverged_metrics_run_carries_the_summary_up_to_the_failure(
    scara, monkeypatch
):
    # from rest, the PD loop speeds the arm past 0.15 rad/s as it catches up,
    # about 200 instants in: three chunks of 64
    monkeypatch.setattr(batch, "CHUNK", 64)
    plant = Plant.from_model(scara)
    args = (plant, [PDController(4)], paper_reference(), 0.1)
    options = {"dq0": np.zeros(4), "divergence_speed": 0.15, "check_period": False}
    (full,) = simulate_many(*args, **options)
    (summary,) = simulate_many(*args, record="metrics", **options)
    assert isinstance(full, SimulationDiverged)
    assert isinstance(summary, SimulationDiverged)
    assert 3 * 64 * 1e-4 < summary.time == full.time < 0.1
    assert isinstance(summary.log, RunSummary)
    assert summary.log.instants == full.log.t.shape[0]
    assert np.array_equal(summary.log.q, full.log.q[-1])
    assert summary.log.metrics is not None
    np.testing.assert_allclose(
        summary.log.metrics.iae, full.log.metrics.iae, rtol=1e-12
    )


def peak_traced_bytes(scara, duration, record):
    plant = Plant.from_model(scara)
    tracemalloc.start()
    try:
        simulate(
            plant,
            PDController(4),
            paper_reference(),
            duration,
            check_period=False,
            record=record,
            engine="python",
        )
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_metrics_only_memory_does_not_grow_with_the_duration(scara, monkeypatch):
    # small chunks, so that both runs rotate their buffers many times and
    # tracing (slow) stays short
    monkeypatch.setattr(batch, "CHUNK", 64)
    short = peak_traced_bytes(scara, 0.05, "metrics")
    long = peak_traced_bytes(scara, 0.2, "metrics")
    # the 1500 more instants of a full log take 1500 * 37 * 8 = 444 kB
    assert long - short < 20_000
    grown = peak_traced_bytes(scara, 0.2, "full") - peak_traced_bytes(
        scara, 0.05, "full"
    )
    assert grown == pytest.approx(1500 * 37 * 8, rel=0.05)


def test_a_log_larger_than_memory_is_refused_before_any_work():
    problem = PaperScenario(duration=1e6).problem()
    tracemalloc.start()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no period check runs before the refusal
            with pytest.raises(ConfigurationError) as raised:
                problem.run_many(["pd", "smc_sat"])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    # the full log would be about 2e4 GiB; nothing of its size was allocated
    assert peak < 50e6, peak
    message = str(raised.value)
    assert "GiB" in message
    assert "record='metrics'" in message
    assert "record_every" in message


def test_a_thinned_log_of_a_failed_run_ends_at_its_last_instant(scara, monkeypatch):
    # the controller fails at instant 128, the first of the third chunk of
    # 64: its last instant, 127, lies in a chunk already handed over
    monkeypatch.setattr(batch, "CHUNK", 64)
    plant, reference = Plant.from_model(scara), paper_reference()
    (healthy,) = simulate_many(plant, [PDController(4)], reference, 0.02)
    (failed,) = simulate_many(
        plant, [RaisesAt(128e-4 - 1e-9)], reference, 0.02, record_every=7
    )
    assert isinstance(failed, ControllerFailed)
    rows = np.r_[np.arange(0, 128, 7), 127]
    for name in ("t", "q", "tau", "e", "S"):
        assert np.array_equal(getattr(failed.log, name), getattr(healthy, name)[rows])


class RaisesAt(PDController):
    """A PD law whose ``compute`` raises from ``t_raise`` on."""

    def __init__(self, t_raise):
        super().__init__(4)
        self.t_raise = t_raise

    def compute(self, x):
        if x.t >= self.t_raise:
            raise RuntimeError("lost the encoder")
        return super().compute(x)
