import numpy as np
import pytest

from robust_ctrl.paper import PaperScenario
from robust_ctrl.visualization.plots import (
    adaptive_state_figure,
    iae_bars,
    link_figure,
    lyapunov_figure,
    sliding_variable_figure,
)


@pytest.fixture(scope="module")
def logs():
    problem = PaperScenario(duration=0.2).problem()
    return {"SMC": problem.run("smc_sgn"), "Proposed": problem.run("adaptive_additive")}


def test_link_figure_is_figures_3_to_6(logs):
    figure = link_figure(logs, 2, unit="m")
    position, error, torque = figure.axes
    assert len(position.lines) == 3 and len(error.lines) == 2 and len(torque.lines) == 2
    assert position.get_ylabel() == "position (m)"
    assert torque.get_ylabel() == "torque (N)"
    assert torque.get_xlabel() == "time (s)"
    np.testing.assert_array_equal(
        position.lines[0].get_ydata(), logs["SMC"].q_ref[:, 2]
    )
    np.testing.assert_array_equal(error.lines[1].get_ydata(), logs["Proposed"].e[:, 2])
    np.testing.assert_array_equal(torque.lines[0].get_xdata(), logs["SMC"].t)
    assert [t.get_text() for t in error.get_legend().get_texts()] == ["SMC", "Proposed"]


def test_iae_bars_is_figure_7():
    figure = iae_bars(
        {
            "Proposed": [0.0122, 0.0176, 0.0031, 0.0017],
            "SMC": [0.0142, 0.0197, 0.0052, 0.0030],
        }
    )
    axis = figure.axes[0]
    assert len(axis.containers) == 4  # one per link
    heights = [bar.get_height() for bar in axis.containers[2]]
    assert heights == [0.0031, 0.0052]
    assert [t.get_text() for t in axis.get_xticklabels()] == ["Proposed", "SMC"]


def test_state_and_lyapunov_figures(logs):
    log = logs["Proposed"]
    s_axis = sliding_variable_figure(log).axes[0]
    np.testing.assert_array_equal(s_axis.lines[3].get_ydata(), log.S[:, 3])
    r_axis = adaptive_state_figure(log).axes[0]
    np.testing.assert_array_equal(
        r_axis.lines[0].get_ydata(), log.controller_state[:, 0]
    )
    v_axis = lyapunov_figure(log.t, {"V": np.ones_like(log.t)}).axes[0]
    assert v_axis.get_yscale() == "log"


def test_bad_plot_input_is_refused(logs):
    with pytest.raises(ValueError, match="at least one run"):
        link_figure({}, 0)
    with pytest.raises(ValueError, match=r"joint must be in \[0, 4\)"):
        link_figure(logs, 4)
    with pytest.raises(ValueError, match="is empty"):
        link_figure({"x": logs["SMC"].truncated(0)}, 0)
    with pytest.raises(ValueError, match="sliding variable must have shape"):
        sliding_variable_figure(logs["SMC"].truncated(0))
    with pytest.raises(ValueError, match="same shape"):
        iae_bars({"a": [1.0, 2.0], "b": [1.0]})
