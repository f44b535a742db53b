"""Domains and sites at the edges of what routing takes (a QA sweep on cluttered and unusual
domains found these): three sites, sites closer than the mesh's spacing, coordinates near
the ends of float64's range."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
import shapely.affinity

import divroute
from divroute.errors import ParameterError
from divroute.sitegraph import delaunay_edges


@pytest.mark.parametrize("points, edges", [
    ([[0.0, 0.0], [2.0, 0.0], [1.0, 1.0]], [[0, 1], [0, 2], [1, 2]]),
    ([[0.0, 0.0], [2.0, 0.0], [1.0, 0.0]], [[0, 2], [1, 2]]),  # collinear: along the line
    ([[5.0, 5.0], [1.0, 1.0], [3.0, 3.0]], [[0, 2], [1, 2]]),
])
def test_delaunay_edges_of_three_sites(points, edges):
    """Qhull needs four points: three make their triangle, or the path along their line
    (a raw QhullError escaped before)."""
    got = delaunay_edges(np.array(points), lambda P, Q: np.ones(len(P), dtype=bool))
    assert sorted(map(list, got)) == edges


@pytest.fixture(scope="module")
def square():
    return divroute.build(shapely.Polygon([(0, 0), (1, 0), (1, 1), (0, 1)],
                                          [[(0.3, 0.3), (0.7, 0.3), (0.7, 0.7), (0.3, 0.7)]]),
                          vertices=3000)


@pytest.mark.parametrize("initial", ["delaunay", "voronoi"])
def test_three_site_graph_is_greedy(square, initial):
    square.build_graph(3, initial=initial)
    assert square.graph.m == 3 and square.check_greedy()["ok"]


def test_sites_on_one_mesh_vertex_are_named(square):
    """Two sites closer than the mesh's spacing share the vertex their geodesics start at:
    refused up front with both named (a NoPathError 'not joined by the graph' came before,
    in a connected domain)."""
    with pytest.raises(ParameterError, match=r"sites 0 \(0\.1, 0\.1\) and 1 \(0\.1, 0\.100001\), "
                                             r"1e-06 apart, fall on the same mesh vertex"):
        square.build_graph([[0.1, 0.1], [0.1, 0.100001], [0.9, 0.9]])
    square.build_graph([[0.1, 0.1], [0.1, 0.2], [0.9, 0.9]])  # apart: fine
    assert square.check_greedy()["ok"]


@pytest.mark.parametrize("scale", [1e80, 1e-100])
def test_routes_at_extreme_scales(scale):
    """The coarse triangulation that paths are pulled taut in gets the loops scaled by a
    power of two (Triangle's exact predicates overflowed beyond about 1e77): every method
    gives the unit domain's lengths, scaled."""
    base = shapely.Polygon([(0, 0), (1, 0), (1, 1), (0, 1)],
                           [[(0.2, 0.2), (0.4, 0.2), (0.4, 0.8), (0.2, 0.8)]])
    want = divroute.build(base, vertices=2000).route((0.1, 0.5), (0.9, 0.5), method="optimal")
    p = divroute.build(shapely.affinity.scale(base, scale, scale, origin=(0, 0)), vertices=2000,
                       sites=20)
    for method in ("mesh", "descent", "graph", "optimal"):
        r = p.route((0.1 * scale, 0.5 * scale), (0.9 * scale, 0.5 * scale), method=method)
        assert r.reached
        assert r.length / scale == pytest.approx(want.length, rel=1e-9)
