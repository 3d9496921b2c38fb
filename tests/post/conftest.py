"""Fixtures for the post-processing tests: a small bed of medium sand settled by fesed's DEM."""
from __future__ import annotations

import numpy as np
import pytest
from post_beds import settle_bed


@pytest.fixture(scope="session")
def settled_bed():
    """dict: x [m] (N, 3), radius [m], mass [kg], lo, hi [m], periodic, contacts (fesed.dem.Contacts), dem."""
    dem = settle_bed()
    return {"x": np.array(dem.x), "radius": np.array(dem.radius), "mass": np.array(dem.mass),
            "lo": dem.lo.copy(), "hi": dem.hi.copy(), "periodic": dem.periodic.copy(),
            "contacts": dem.contacts(), "dem": dem}
