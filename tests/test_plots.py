import numpy as np
import pinocchio as pin
import pytest

from robust_ctrl.controllers.registry import label
from robust_ctrl.engine.log import SimulationLog
from robust_ctrl.errors import ConfigurationError
from robust_ctrl.model.units import dof_units
from robust_ctrl.paper.iae_table import run_benchmark, save_figures
from robust_ctrl.paper.scenario import PaperScenario
from robust_ctrl.robots.scara import load_scara
from robust_ctrl.visualization.plots import (
    adaptive_state_figure,
    campaign_figure,
    iae_bars,
    link_figure,
    lyapunov_figure,
    sliding_variable_figure,
)

KEYS = ("smc_sgn", "adaptive_additive")


@pytest.fixture(scope="module")
def logs():
    problem = PaperScenario(duration=0.2).problem()
    return {key: problem.run(key) for key in KEYS}


@pytest.fixture(scope="module")
def scara():
    return load_scara()


def _synthetic_log(t, q, series):
    """A log of one dof whose e, tau, S and rho_hat all equal ``series``."""
    column = series[:, None]
    zeros = np.zeros_like(column)
    return SimulationLog(
        t=t,
        q=q,
        dq=zeros,
        q_ref=q,
        dq_ref=zeros,
        ddq_ref=zeros,
        e=column,
        de=zeros,
        tau=column,
        S=column,
        controller_state=column,
        gamma=np.ones(1),
    )


def _translates(model, joint_id):
    """Whether each axis of a joint moves its body without turning it.

    Read from the joint's motion subspace (the columns of its Jacobian in
    its own frame: linear part, then angular), not from its type's name.
    """
    data = model.createData()
    q = pin.neutral(model)
    pin.forwardKinematics(model, data, q)
    jacobian = pin.computeJointJacobian(model, data, q, joint_id)
    joint = model.joints[joint_id]
    columns = jacobian[:, joint.idx_v : joint.idx_v + joint.nv]
    return [bool(np.allclose(c[3:], 0.0)) for c in columns.T]


def _model(*joints):
    model = pin.Model()
    parent = 0
    for name, joint in joints:
        parent = model.addJoint(parent, joint, pin.SE3.Identity(), name)
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    return model


def test_dof_units_follow_the_motion_of_each_joint(scara):
    composite = pin.JointModelComposite()
    composite.addJoint(pin.JointModelRX())
    composite.addJoint(pin.JointModelPY())
    model = _model(
        ("turn", pin.JointModelRZ()),
        ("slide", pin.JointModelPX()),
        ("wheel", pin.JointModelRUBZ()),
        ("ball", pin.JointModelSpherical()),
        ("both", composite),
        ("screw", pin.JointModelHZ(0.01)),
    )
    units = dof_units(model)
    assert len(units) == model.nv == 9
    translating = [
        axis for j in range(1, model.njoints) for axis in _translates(model, j)
    ]
    for dof, (unit, linear) in enumerate(zip(units, translating, strict=True)):
        expected = ("m", "m/s", "N") if linear else ("rad", "rad/s", "N m")
        assert (unit.position, unit.velocity, unit.effort) == expected, dof
    assert units[2].kind == "continuous"  # two q entries, one angle
    # the SCARA's quill slides: its dof is in m, N; the other three turn
    assert (
        [u.linear for u in dof_units(scara.model)]
        == [
            axis
            for j in range(1, scara.model.njoints)
            for axis in _translates(scara.model, j)
        ]
        == [False, False, True, False]
    )
    assert units[1].metric("IAE") == "m s" and units[0].metric("energy") == "(N m)² s"
    with pytest.raises(ConfigurationError, match="metric must be one of"):
        units[0].metric("overshoot")


def test_link_figure_labels_the_prismatic_joint_in_m_and_n(logs, scara):
    joint = 2  # the quill: prismatic per the motion test above
    figure = link_figure(logs, joint, robot=scara, zoom=False)
    position, error, torque = figure.axes
    assert position.get_ylabel() == "position (m)"
    assert error.get_ylabel() == "error (m)"
    assert torque.get_ylabel() == "force (N)"
    assert torque.get_xlabel() == "time (s)"
    assert "joint3 (prismatic)" in position.get_title(loc="left")
    assert "joint3" in figure.get_suptitle()
    # the reference, from q_ref, is a wide band under every run: a run that
    # tracks it exactly is drawn on top of it, not hidden beneath
    reference = position.lines[-1]
    np.testing.assert_array_equal(
        reference.get_ydata(), logs["smc_sgn"].q_ref[:, joint]
    )
    for line in position.lines[:-1]:
        assert reference.get_zorder() < line.get_zorder()
        assert reference.get_linewidth() > 2 * line.get_linewidth()
    legend = [t.get_text() for t in figure.legends[0].get_texts()]
    assert legend[-1] == "reference q_d"
    for key in KEYS:
        assert any(text.startswith(label(key)) for text in legend), (key, legend)
    with pytest.raises(ConfigurationError, match="disagrees with dof 'joint3'"):
        link_figure(logs, joint, "rad", robot=scara)
    revolute = link_figure(logs, 0, robot=scara, zoom=False)
    assert revolute.axes[2].get_ylabel() == "torque (N m)"


def test_sgn_torque_is_drawn_as_its_moving_average_over_the_raw_trace(logs, scara):
    torque = link_figure(logs, 0, robot=scara).axes[-1]
    tau = logs["smc_sgn"].tau[:, 0]
    assert np.ptp(tau) > 15.0  # the +-10 N m switching of sgn
    raw = [line for line in torque.lines if line.get_alpha() is not None]
    np.testing.assert_array_equal(raw[0].get_ydata(), tau)  # all of it, faint
    assert raw[0].get_alpha() < 0.5
    mean = next(line for line in torque.lines if "moving average" in line.get_label())
    assert mean.get_label().startswith(label("smc_sgn"))
    n = tau.size - mean.get_ydata().size + 1
    np.testing.assert_allclose(
        mean.get_ydata(), np.convolve(tau, np.ones(n) / n, mode="valid"), atol=1e-9
    )
    assert np.std(mean.get_ydata()) < 0.3 * np.std(tau)  # the band is averaged out


def test_errors_are_signed_and_linear_zoomed_where_peaks_span_decades(logs, scara):
    for joint in range(4):
        figure = link_figure(logs, joint, robot=scara)
        peaks = [np.abs(log.e[:, joint]).max() for log in logs.values()]
        spans = max(peaks) > 100 * min(peaks)
        assert len(figure.axes) == (4 if spans else 3), joint
        panels = figure.axes[1:3] if spans else figure.axes[1:2]
        for panel in panels:
            assert panel.get_yscale() == "linear"
            runs = [line for line in panel.lines if len(line.get_ydata()) > 2]
            for key, line in zip(KEYS, runs, strict=True):
                # the error itself, sign included (not |e|)
                np.testing.assert_array_equal(line.get_ydata(), logs[key].e[:, joint])
        if spans:
            low, high = figure.axes[2].get_ylim()
            assert low < -min(peaks) and high > min(peaks)  # the small run fits
            assert high < 0.1 * max(peaks)  # ... magnified at least 10 times
            assert "the same errors" in figure.axes[2].get_title(loc="left")
    # SMC (sgn) and the adaptive law differ by decades on joint 3 at 0.2 s
    assert len(link_figure(logs, 2, robot=scara).axes) == 4
    assert len(link_figure(logs, 2, robot=scara, zoom=False).axes) == 3


def test_a_chattering_band_does_not_set_the_torque_axis(logs, scara):
    torque = link_figure(logs, 0, robot=scara).axes[-1]
    tau = logs["smc_sgn"].tau[:, 0]
    mean = next(line for line in torque.lines if "moving average" in line.get_label())
    # the axis holds the averages and the smooth run, not the raw +-k band
    drawn = np.concatenate([mean.get_ydata(), logs["adaptive_additive"].tau[:, 0]])
    low, high = torque.get_ylim()
    assert low <= drawn.min() and high >= drawn.max()
    assert high - low < 1.2 * np.ptp(drawn)
    assert tau.max() > high  # the raw band reaches beyond: clipped
    # the legend gives the band the axis clips, in the effort's unit
    assert f"[{tau.min():.3g}, {tau.max():.3g}] N m" in mean.get_label()


def test_only_a_trace_that_chatters_is_smoothed():
    t = np.linspace(0.0, 1.0, 3001)
    smooth = np.sin(2 * np.pi * t)
    chattering = smooth + 0.5 * (-1.0) ** np.arange(t.size)
    for series, smoothed in ((smooth, False), (chattering, True)):
        axis = sliding_variable_figure(_synthetic_log(t, smooth[:, None], series)).axes[
            0
        ]
        labels = [str(line.get_label()) for line in axis.lines]
        assert any("moving average" in text for text in labels) is smoothed
        assert ("moving average" in axis.get_title(loc="left")) is smoothed


def test_log_axis_exactly_when_the_iae_spans_decades(scara):
    wide = {"smc_sgn": [4e-4, 1e-3, 8e-5, 2e-2], "pd": [0.2, 0.2, 1.1, 0.15]}
    axis = iae_bars(wide, robot=scara).axes[0]
    assert axis.get_yscale() == "log"
    low, high = axis.get_ylim()
    assert 0.0 < low <= 8e-5 and high >= 1.1  # every bar is inside
    assert "m s" in axis.get_ylabel() and "rad s" in axis.get_ylabel()
    narrow = {"smc_sat": [0.01, 0.02, 0.015, 0.012], "pd_smc": [0.02, 0.01, 0.03, 0.02]}
    figure = iae_bars(narrow, robot=scara)
    assert figure.axes[0].get_yscale() == "linear"
    ticks = [t.get_text() for t in figure.axes[0].get_xticklabels()]
    assert ticks == [label("smc_sat"), label("pd_smc")]
    legend = [t.get_text() for t in figure.legends[0].get_texts()]
    assert legend[2] == "joint3 (prismatic, m s)"


def test_iae_bars_draws_the_paper_hatched_after_ours():
    figure = iae_bars(
        {"adaptive_additive": [0.09, 0.07, 0.18, 0.06]},
        paper={"paper: proposed": [0.0122, 0.0176, 0.0031, 0.0017]},
    )
    axis = figure.axes[0]
    assert len(axis.containers) == 4  # one per joint
    heights = [bar.get_height() for bar in axis.containers[2]]
    assert heights == [0.18, 0.0031]
    assert axis.containers[2].patches[1].get_hatch() == "//"
    assert not axis.containers[2].patches[0].get_hatch()


def test_state_figures_use_velocity_and_effort_units(logs, scara):
    log = logs["adaptive_additive"]
    s_axes = sliding_variable_figure(log, robot=scara).axes
    assert [a.get_ylabel() for a in s_axes] == [
        "S (rad/s)",
        "S (rad/s)",
        "S (m/s)",
        "S (rad/s)",
    ]
    np.testing.assert_array_equal(s_axes[3].lines[0].get_ydata(), log.S[:, 3])
    r_axes = adaptive_state_figure(
        log, robot=scara, controller="adaptive_additive"
    ).figure
    assert [a.get_ylabel() for a in r_axes.axes] == [
        "ρ̂ (N m)",
        "ρ̂ (N m)",
        "ρ̂ (N)",
        "ρ̂ (N m)",
    ]
    assert label("adaptive_additive") in r_axes.get_suptitle()
    np.testing.assert_array_equal(
        r_axes.axes[0].lines[0].get_ydata(), log.controller_state[:, 0]
    )
    with pytest.raises(ValueError, match="is this a run of an adaptive law"):
        adaptive_state_figure(logs["smc_sgn"])


def test_lyapunov_axis_starts_near_the_first_positive_value():
    t = np.linspace(0.0, 1.0, 101)
    smc = np.concatenate([[0.0], 2.5e-5 + 1e-6 * np.sin(t[1:])])  # V(0) = 0
    adaptive = 20.0 * np.exp(-3.0 * t)
    figure = lyapunov_figure(t, {"smc_sgn": smc, "adaptive_additive": adaptive})
    axis = figure.axes[0]
    assert axis.get_yscale() == "log"
    low, high = axis.get_ylim()
    smallest = smc[1:].min()
    assert smallest / 10.0 < low < smallest and high > 20.0
    assert axis.lines[0].get_xdata()[0] == t[1]  # drawn from its first V > 0
    legend = [t.get_text() for t in figure.legends[0].get_texts()]
    assert legend[0].startswith(label("smc_sgn")) and "V = 0 before" in legend[0]
    zero = lyapunov_figure(t, {"flat": np.zeros_like(t)})
    assert "not drawn" in zero.legends[0].get_texts()[0].get_text()


def test_campaign_figure_labels_units_and_scales_per_joint(scara):
    rng = np.random.default_rng(0)
    values = {
        "smc_sgn": rng.uniform(1e-5, 2e-5, (6, 4)),
        "computed_torque": rng.uniform(1e-2, 2e-2, (6, 4)),
    }
    values["computed_torque"][:, 1] = rng.uniform(1.5e-5, 2.5e-5, 6)
    figure = campaign_figure(values, robot=scara, conditions="6 draws")
    axes = figure.axes
    assert [a.get_yscale() for a in axes] == ["log", "linear", "log", "log"]
    assert axes[2].get_ylabel().startswith("IAE (m s)")
    assert axes[0].get_ylabel().startswith("IAE (rad s)")
    assert [t.get_text() for t in axes[0].get_xticklabels()] == [
        label("smc_sgn"),
        label("computed_torque"),
    ]
    assert axes[2].get_title() == "joint3 (prismatic)"
    assert "6 draws" in figure.get_suptitle()


def test_continuous_joint_position_is_its_unwrapped_angle():
    model = _model(("wheel", pin.JointModelRUBZ()))
    t = np.linspace(0.0, 1.0, 200)
    angle = np.linspace(0.0, 10.0, t.size)  # beyond pi: wraps in (cos, sin)
    q = np.column_stack([np.cos(angle), np.sin(angle)])
    log = _synthetic_log(t, q, 0.01 * np.sin(t))
    figure = link_figure({"run": log}, 0, robot=model)
    np.testing.assert_allclose(figure.axes[0].lines[-1].get_ydata(), angle, atol=1e-12)
    assert figure.axes[0].get_ylabel() == "position (rad)"
    assert "wheel (continuous)" in figure.axes[0].get_title(loc="left")
    with pytest.raises(ConfigurationError, match="pass robot="):
        link_figure({"run": log}, 0)


def test_save_figures_writes_figure_7_and_one_per_joint(tmp_path):
    result = run_benchmark(PaperScenario(duration=0.05), KEYS, keep_logs=True)
    written = save_figures(result, tmp_path)
    assert [p.name for p in written] == [
        "fig7_iae.png",
        "fig3_link1.png",
        "fig4_link2.png",
        "fig5_link3.png",
        "fig6_link4.png",
    ]
    for path in written:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_plot_input_is_refused(logs, scara):
    with pytest.raises(ValueError, match="at least one run"):
        link_figure({}, 0)
    with pytest.raises(ValueError, match=r"joint must be in \[0, 4\)"):
        link_figure(logs, 4)
    with pytest.raises(ValueError, match="is empty"):
        link_figure({"x": logs["smc_sgn"].truncated(0)}, 0)
    with pytest.raises(ConfigurationError, match="unit must be 'rad' or 'm'"):
        link_figure(logs, 0, "deg")
    with pytest.raises(ConfigurationError, match="zoom must be True, False or None"):
        link_figure(logs, 0, zoom="log")
    with pytest.raises(ConfigurationError, match="dof_names must have 4 names"):
        link_figure(logs, 0, dof_names=["a"])
    with pytest.raises(ConfigurationError, match="robot has nv = 4"):
        campaign_figure({"pd": np.ones((2, 3))}, robot=scara)
    with pytest.raises(ValueError, match="sliding variable must have shape"):
        sliding_variable_figure(logs["smc_sgn"].truncated(0))
    with pytest.raises(ValueError, match="same shape"):
        iae_bars({"a": [1.0, 2.0], "b": [1.0]})
    with pytest.raises(ValueError, match="at least one curve"):
        lyapunov_figure(np.zeros(3), {})
    with pytest.raises(ValueError, match="shape \\(runs, nv\\)"):
        campaign_figure({"pd": np.ones(3)})
