"""Numerics a QA sweep found wanting: a custom f's derivative at the tiny ratios of narrow
corridors, chi2's float32 field for a target deep in one, the harmonic baseline's reasons
where its potential underflows, and one Divergence per custom function."""

from __future__ import annotations

import numpy as np
import pytest

import divroute
from divroute.divergence import KL, custom, get_divergence
from divroute.methods.walks import mesh_engine
from divroute.query import Query, Workspace

#: Ratios phi(z) / y as a descent meets them: 1e-261 was seen in a 1-cell corridor.
TINY = np.array([1e-300, 1e-261, 1e-20, 1e-13, 1e-12, 1e-6, 0.5, 1.0, 7.0, 1e6])


def neglog(x):
    return -np.log(x)


def soft_kl(x):
    return x * np.log(x) - x + 1.0


@pytest.fixture(scope="module")
def corridor():
    """60 x 1: coordinates of the far segments fall to 1e-70 at the other end."""
    return divroute.build(divroute.Domain([(0, 0), (60, 0), (60, 1), (0, 1)]), vertices=4000,
                          coords=12)


def test_custom_derivative_is_exact_at_tiny_ratios():
    np.testing.assert_allclose(custom(neglog).derivative(TINY), KL.derivative(TINY),
                               rtol=1e-12)
    soft = custom(soft_kl, f0=1.0)  # f(0) = 1: differences of f lose f' to cancellation
    np.testing.assert_allclose(soft.derivative(TINY), np.log(TINY), rtol=1e-9, atol=1e-12)


def test_custom_derivative_without_complex_numbers_stays_finite():
    def kinked(x):  # abs gives no complex derivative: central differences, inside (0, inf)
        return np.abs(x - 1.0) ** 1.5

    d = custom(kinked)
    assert not d.complex_step
    got = d.derivative(TINY[:6])
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, -1.5 * (1.0 - TINY[:6]) ** 0.5, rtol=1e-4)


def test_custom_kl_descends_as_the_builtin_in_a_corridor(corridor):
    engine = mesh_engine(corridor)
    rng = np.random.default_rng(0)
    custom_kl = get_divergence(neglog)
    for _ in range(8):
        s = (rng.uniform(0.5, 59.5), rng.uniform(0.2, 0.8))
        g = (rng.uniform(0.5, 59.5), rng.uniform(0.2, 0.8))
        a, b = (engine.route_descent_reference(
            Query.locate(corridor.mesh, corridor.coordinates, s, g, div),
            Workspace(corridor.n_vertices)) for div in (KL, custom_kl))
        assert a.info["escapes"] == b.info["escapes"] and a.evaluated == b.evaluated
        np.testing.assert_allclose(b.points, a.points, atol=1e-9)


def test_chi2_field_of_a_target_deep_in_a_corridor(corridor):
    target = (59.5, 0.5)
    assert corridor.coordinates_at(target).min() < 1e-60
    exact = corridor.distance_field(target, divergence="chi2", exact=True)
    field = corridor.distance_field(target, divergence="chi2")
    big = np.isfinite(exact) & (exact > 1e-3)
    np.testing.assert_allclose(field[big], exact[big], rtol=1e-6)
    # A target near the middle keeps the float32 product (float32 resolution).
    mid = corridor.distance_field((30.0, 0.5), divergence="chi2")
    ref = corridor.distance_field((30.0, 0.5), divergence="chi2", exact=True)
    ok = np.isfinite(ref) & (ref > 1e-3)
    np.testing.assert_allclose(mid[ok], ref[ok], rtol=1e-3)


def test_a_function_passed_with_every_query_is_one_divergence(corridor):
    assert get_divergence(neglog) is get_divergence(neglog)
    fields = [corridor.field_evaluator(neglog) for _ in range(5)]
    assert all(f is fields[0] for f in fields)
    for _ in range(3):
        corridor.route((1.0, 0.5), (20.0, 0.5), method="mesh", divergence=neglog)
    assert corridor.field_evaluator(neglog) is fields[0]


def test_harmonic_says_when_its_potential_underflows():
    long = divroute.build(divroute.Domain([(0, 0), (300, 0), (300, 1), (0, 1)]),
                          vertices=5000, coords=8)
    for kw in ({}, {"log_space": False}):
        r = long.route((299.5, 0.5), (0.5, 0.5), method="harmonic", **kw)
        assert not r.reached
        assert "Green's function underflows to 0 there" in r.info["reason"], kw
    r = long.route((299.5, 0.5), (0.5, 0.5), method="harmonic", variant="fresh")
    assert not r.reached and "in log space too" in r.info["reason"]
    assert "log_space=True avoids it" not in r.info["reason"]
