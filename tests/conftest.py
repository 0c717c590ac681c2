import numpy as np
import pytest

from ropeclean_drake.kinematics import Geometry


@pytest.fixture(scope="session")
def geom():
    return Geometry.default()


def workspace_grid(geom, n=21):
    for x1 in np.linspace(geom.x1_min, geom.x1_max, n):
        for x2 in np.linspace(-geom.x2_max, geom.x2_max, n):
            yield float(x1), float(x2)
