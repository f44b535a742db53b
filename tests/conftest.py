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
