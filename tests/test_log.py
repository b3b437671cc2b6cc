"""SimulationLog as data: metrics, table, exact save and load."""

import dataclasses
import importlib.util

import numpy as np
import pytest

from robust_ctrl.closed_loop.simulation import simulate
from robust_ctrl.controllers.adaptive_pd_smc import PAPER_RHO0, AdaptivePDSMC
from robust_ctrl.engine.log import SERIES, SimulationLog
from robust_ctrl.engine.metrics import integral_absolute_error
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.plant import Plant
from robust_ctrl.paper import paper_reference

DURATION = 0.05


@pytest.fixture(scope="module")
def log(scara):
    plant = Plant.from_model(scara)
    run = simulate(
        plant,
        AdaptivePDSMC(4, rho0=PAPER_RHO0),
        paper_reference(),
        DURATION,
        dq0=np.zeros(4),
    )
    assert isinstance(run, SimulationLog)
    return run


def test_the_simulator_names_the_dofs(log, scara):
    assert log.dof_names == tuple(scara.dof_names)


def test_metrics_property_is_the_trapezoid_of_the_log(log):
    # IAE by an independent sum of trapezoids over the samples (eq. 71)
    expected = np.sum(
        0.5 * (np.abs(log.e[1:]) + np.abs(log.e[:-1])) * np.diff(log.t)[:, None],
        axis=0,
    )
    np.testing.assert_allclose(log.metrics.iae, expected, rtol=1e-12)
    np.testing.assert_allclose(
        log.metrics.iae, integral_absolute_error(log.t, log.e), rtol=0
    )
    assert log.t_end == pytest.approx(DURATION, rel=1e-12)


def test_save_and_load_round_trip_exactly(log, tmp_path):
    path = tmp_path / "run.npz"
    log.save(path)
    loaded = SimulationLog.load(path)
    for field in dataclasses.fields(SimulationLog):
        ours, theirs = getattr(log, field.name), getattr(loaded, field.name)
        if field.name in ("dof_names", "settle_time", "engine", "compiled", "substeps"):
            assert ours == theirs
        elif ours is None:  # tau_applied of a run without a motor
            assert theirs is None, field.name
        elif field.name == "limits":
            for name, array in ours.arrays().items():
                stored = theirs.arrays()[name]
                assert np.array_equal(array, stored), name
                assert array.dtype == stored.dtype, name
        else:
            assert np.array_equal(ours, theirs), field.name
            assert ours.dtype == theirs.dtype and ours.shape == theirs.shape


def test_the_engine_and_path_that_ran_round_trip(log, tmp_path):
    # the fixture's run says what ran; so does its saved log, and a log
    # that does not know (built by hand) stays unknown
    assert log.engine in ("native", "python") and isinstance(log.compiled, bool)
    for engine, compiled in (("python", False), ("native", True), (None, None)):
        marked = dataclasses.replace(log, engine=engine, compiled=compiled)
        marked.save(tmp_path / "marked.npz")
        loaded = SimulationLog.load(tmp_path / "marked.npz")
        assert (loaded.engine, loaded.compiled) == (engine, compiled)


def test_a_log_without_names_round_trips(log, tmp_path):
    anonymous = dataclasses.replace(log, dof_names=None)
    anonymous.save(tmp_path / "anonymous.npz")
    assert SimulationLog.load(tmp_path / "anonymous.npz").dof_names is None


def test_loading_what_is_not_a_log_says_so(tmp_path):
    text = tmp_path / "notes.npz"
    text.write_text("not an archive")
    with pytest.raises(ConfigurationError, match="not a log saved"):
        SimulationLog.load(text)
    other = tmp_path / "other.npz"
    np.savez(other, t=np.zeros(3))
    with pytest.raises(ConfigurationError, match="lacks q, dq"):
        SimulationLog.load(other)
    with pytest.raises(ConfigurationError, match="no file"):
        SimulationLog.load(tmp_path / "missing.npz")


def test_saving_into_a_missing_folder_is_refused(log, tmp_path):
    with pytest.raises(ConfigurationError, match="does not exist"):
        log.save(tmp_path / "missing" / "run.npz")


def test_dataframe_has_one_row_per_instant_and_named_columns(log):
    frame = log.to_dataframe()
    assert len(frame) == log.t.shape[0]
    names = log.dof_names
    assert names is not None
    for series in SERIES[1:-1]:
        for j, name in enumerate(names):
            column = frame[f"{series}[{name}]"].to_numpy()
            assert np.array_equal(column, getattr(log, series)[:, j])
    for i in range(log.controller_state.shape[1]):
        column = frame[f"controller_state[{i}]"].to_numpy()
        assert np.array_equal(column, log.controller_state[:, i])
    assert np.array_equal(frame["t"].to_numpy(), log.t)
    assert frame.attrs["gamma"] == log.gamma.tolist()
    width = 1 + 2 * 4 + 7 * 4 + log.controller_state.shape[1]
    assert frame.shape == (log.t.shape[0], width)


def test_dataframe_without_pandas_names_the_extra(log, monkeypatch):
    real = importlib.util.find_spec

    def without_pandas(name, *args):
        return None if name == "pandas" else real(name, *args)

    monkeypatch.setattr(importlib.util, "find_spec", without_pandas)
    with pytest.raises(ConfigurationError, match=r"robust_ctrl\[data\]"):
        log.to_dataframe()


# --- untrusted files: refused from their headers, before any allocation ------


def _npy(shape, descr="<f8", data=b""):
    """A .npy member: its header declares ``shape``, ``data`` follows."""
    import io

    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buffer, {"descr": descr, "fortran_order": False, "shape": shape}
    )
    return buffer.getvalue() + data


def _forged(log, tmp_path, member, content, declared_size=None):
    """``log`` saved, with one member replaced (and its recorded size, if told)."""
    import zipfile

    saved = tmp_path / "saved.npz"
    log.save(saved)
    forged = tmp_path / f"forged-{member}.npz"
    with (
        zipfile.ZipFile(saved) as source,
        zipfile.ZipFile(forged, "w", zipfile.ZIP_DEFLATED) as target,
    ):
        for info in source.infolist():
            if info.filename != f"{member}.npy":
                target.writestr(info.filename, source.read(info))
        target.writestr(f"{member}.npy", content)
        if declared_size is not None:
            # the central directory, which readers trust, lies about the size
            target.getinfo(f"{member}.npy").file_size = declared_size
    return forged


def _refused_quickly(path, *fragments):
    import time

    start = time.perf_counter()
    with pytest.raises(ConfigurationError) as caught:
        SimulationLog.load(path)
    took = time.perf_counter() - start
    message = str(caught.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message
    return took


def test_a_small_archive_declaring_gigabytes_is_refused_in_milliseconds(log, tmp_path):
    # 4 MB of data behind a header declaring (2**27, 4) float64: 4 GiB
    shape = (2**27, 4)
    huge = _forged(log, tmp_path, "q", _npy(shape, data=bytes(4 << 20)))
    took = _refused_quickly(huge, "its q array", f"{2**27 * 4 * 8} bytes")
    # a declared (2**40,) likewise, not a MemoryError
    endless = _forged(log, tmp_path, "t", _npy((2**40,)))
    took = max(took, _refused_quickly(endless, "its t array", str(2**40 * 8)))
    # a recorded size that matches the header: the stated limit refuses it
    lying = _forged(log, tmp_path, "q", _npy(shape), declared_size=2**33)
    took = max(took, _refused_quickly(lying, "MAX_LOG_BYTES"))
    print(f"slowest refusal {took * 1e3:.1f} ms")
    assert took < 0.5


def test_arrays_that_do_not_fit_together_are_refused_naming_them(log, tmp_path):
    rows, nv = log.dq.shape
    short = _forged(
        log, tmp_path, "tau", _npy((rows - 1, nv), data=bytes(8 * (rows - 1) * nv))
    )
    _refused_quickly(short, "its tau array has shape", f"{rows} rows of t")
    names = np.array(["a", "b"])
    wrong_names = _forged(
        log, tmp_path, "dof_names", _npy((2,), names.dtype.str, names.tobytes())
    )
    _refused_quickly(wrong_names, "its dof_names array has shape (2,)", f"nv = {nv}")
    gamma = _forged(log, tmp_path, "gamma", _npy((nv,), "<i8", bytes(8 * nv)))
    _refused_quickly(gamma, "its gamma array is int64", "floats")
    flat = _forged(log, tmp_path, "q", _npy((rows,), data=bytes(8 * rows)))
    _refused_quickly(flat, "its q array", "2 dimensions")
    # and the untouched log still loads
    assert SimulationLog.load(tmp_path / "saved.npz").t.shape == (rows,)
