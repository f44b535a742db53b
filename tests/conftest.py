"""Shared fixtures: small planners on gallery domains, built once per session."""

from __future__ import annotations

import numpy as np
import pytest

import divroute
from divroute import gallery


@pytest.fixture(scope="session")
def disk_planner():
    return divroute.build("disk", vertices=8000, coords=12)


@pytest.fixture(scope="session", params=gallery.names())
def gallery_planner(request):
    return divroute.build(request.param, vertices=6000, coords=16)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


#: Parametrized cases that take 4-30 s each (continuous descent in long corridors and among
#: many holes); marked ``slow`` at collection so that ``-m "not slow"`` is a quick run.
SLOW_CASES = {"test_every_path_arrives_inside_with_right_endpoints": (
    "spiral-hellinger-descent", "office-hellinger-descent", "office-kl-descent",
    "spiral-kl-descent", "holes5-hellinger-descent")}


def pytest_collection_modifyitems(items):
    for item in items:
        ids = SLOW_CASES.get(getattr(item, "originalname", ""), ())
        if hasattr(item, "callspec") and item.callspec.id in ids:
            item.add_marker(pytest.mark.slow)
