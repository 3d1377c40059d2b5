import numpy as np
import pytest

import mjrisk


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


MAZE_NAMES = list(mjrisk.MAPS)
VEHICLES = ["point", "dubins"]
