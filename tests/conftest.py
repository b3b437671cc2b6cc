import numpy as np
import pytest

from robust_ctrl.robots.scara import load_scara


@pytest.fixture(scope="session")
def scara():
    return load_scara()


@pytest.fixture
def rng():
    return np.random.default_rng(20170301)


def random_states(rng, n, nq=4):
    """Configurations over the SCARA's range and velocities of a few rad/s."""
    q = rng.uniform([-2.6, -2.6, -0.42, -6.0], [2.6, 2.6, 0.0, 6.0], size=(n, nq))
    dq = rng.uniform(-3.0, 3.0, size=(n, nq))
    return q, dq
