"""A native batch on two threads, its runs walked apart: each as it is alone."""

import warnings

import numpy as np
import pytest

from robust_ctrl.closed_loop.simulation import simulate_many
from robust_ctrl.controllers.pd import PDController
from robust_ctrl.errors import ControlPeriodWarning, SimulationDiverged
from robust_ctrl.model.plant import Plant
from robust_ctrl.native.extension import native_available
from robust_ctrl.paper.scenario import PaperScenario


@pytest.fixture(scope="module")
def paper():
    return PaperScenario(duration=0.05).problem()


@pytest.mark.skipif(not native_available(), reason="the compiled engine was not built")
@pytest.mark.parametrize("step", [None, "auto"], ids=["rk4", "auto"])
@pytest.mark.parametrize("limit", [None, 50.0], ids=["unlimited", "clipped"])
def test_runs_walked_apart_on_two_threads_stop_where_they_stop_alone(
    paper, step, limit
):
    # two threads walk whole runs through a chunk without meeting per row;
    # an event undoes the walk and the rows are walked again in lock. Two
    # PD runs too stiff for the step (kp 2e6, 2.5e6) diverge at rows far
    # apart inside the first chunk, while stateful and stateless laws go on:
    # every run must be what it is alone, to the bit
    plant = Plant.from_model(paper.true, effort_limit=limit)
    options = paper.options.replace(physics_step=step or paper.options.physics_step)
    q0 = paper.reference.sample(0.0).q + np.array([0.0, 1e-3, 0.0, 0.0])
    laws = [
        lambda: paper.controller("pid"),
        lambda: PDController(4, kp=2e6),
        lambda: paper.controller("adaptive_additive"),
        lambda: PDController(4, kp=2.5e6),
        lambda: paper.controller("smc_sgn"),
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ControlPeriodWarning)
        together = simulate_many(
            plant,
            [make() for make in laws],
            paper.reference,
            0.05,
            q0=q0,
            options=options.replace(engine="native", threads=2),
        )
        alone = [
            simulate_many(
                plant,
                [make()],
                paper.reference,
                0.05,
                q0=q0,
                options=options.replace(engine="native", threads=1),
            )[0]
            for make in laws
        ]
    assert [type(o) for o in together] == [type(o) for o in alone]
    if limit is None:  # clipped, the stiff runs stay bounded: no event
        assert isinstance(together[1], SimulationDiverged)
        assert isinstance(together[3], SimulationDiverged)
        assert together[1].time != together[3].time
    for mine, theirs in zip(together, alone):
        mine = getattr(mine, "log", mine)
        theirs = getattr(theirs, "log", theirs)
        for field in ("q", "dq", "tau", "controller_state"):
            np.testing.assert_array_equal(getattr(mine, field), getattr(theirs, field))
