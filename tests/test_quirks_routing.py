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


def _two_holes(gap):
    def rect(x0, y0, x1, y1):
        return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]

    return divroute.Domain(rect(0, 0, 1, 1), [rect(0.2, 0.2, 0.5, 0.8),
                                             rect(0.5 + gap, 0.2, 0.8, 0.8)])


def test_a_gap_far_below_the_spacing_is_refused_before_meshing():
    """Holes 1e-7 apart ran Triangle for over 4 minutes at vertices=5000 (a QA sweep): the
    estimate from the narrowest gap refuses it up front, naming the gap and where."""
    import time

    from divroute.errors import ResourceLimitError

    t = time.perf_counter()
    with pytest.raises(ResourceLimitError, match=r"the free space narrows to 1e-07 at "
                       r"\(0\.5, 0\.[2-8]\d*\) \(between hole 0 and hole 1\).*needs about "
                       r"[\d,]+ vertices .*vertices=2,000 asked; refused above 200,000"):
        divroute.build(_two_holes(1e-7), vertices=2000)
    assert time.perf_counter() - t < 10


def test_narrow_gap_estimate_against_triangle():
    """The estimate is within a factor of 3 of what Triangle makes where a gap forces the
    mesh (gap 3e-4 at vertices=2000: about 7x the target), and adds nothing to a domain
    with no gap below the spacing."""
    from divroute import mesh as mesh_module
    from divroute.errors import DivrouteWarning

    with pytest.warns(DivrouteWarning, match="features narrower than its spacing"):
        p = divroute.build(_two_holes(3e-4), vertices=2000, coords=8)

    def estimate(dom, k):
        h = mesh_module.mesh_spacing(dom.area, k)
        loops = mesh_module.simplified_loops(dom, h)
        Qs, _ = mesh_module._resample_loops(loops.loops, h, [np.zeros(0)] * len(loops.loops))
        sizes = np.array([len(q) for q in Qs])
        ends = np.cumsum(sizes)
        nxt = np.arange(ends[-1]) + 1
        nxt[ends - 1] = ends - sizes
        return mesh_module.narrow_gap_estimate(np.concatenate(Qs), nxt,
                                     np.repeat(np.arange(len(Qs)), sizes), h)

    extra, gap, _, _ = estimate(_two_holes(3e-4), 2000)
    assert gap == pytest.approx(3e-4)
    assert (2000 + extra) / 3 < p.n_vertices < 3 * (2000 + extra)
    assert p.n_vertices > 4 * 2000  # the gap did force the mesh
    assert estimate(_two_holes(0.05), 2000)[0] == 0


@pytest.fixture(scope="module")
def notched():
    """A unit square whose bottom edge has two V notches 4e-5 wide and 5e-5 deep: pockets
    narrower than the mesher's simplification (1 % of the spacing, 1.3e-4 here)."""
    outer = [(0, 0)]
    for x in (0.2, 0.5):
        outer += [(x - 2e-5, 0), (x, -5e-5), (x + 2e-5, 0)]
    outer += [(1, 0), (1, 1), (0, 1)]
    poly = shapely.Polygon(outer)
    return poly, divroute.build(poly, vertices=4000, sites=30)


@pytest.mark.parametrize("a, b", [((0.5, -2e-5), (0.2, -4e-5)),   # pocket to pocket
                                  ((0.5, -2e-5), (0.45, 0.9)),    # pocket to open floor
                                  ((0.45, 0.9), (0.2, -4e-5))])
def test_routes_leave_pockets_through_their_mouths(notched, a, b):
    """Routes from points in such pockets went straight through the pockets' walls, outside
    the domain, with reached=True and shorter than optimal (a QA sweep): paths are now
    pulled taut in the domain's rings, and a route from the sliver first goes to where the
    mesh located the point."""
    poly, p = notched
    room = poly.buffer(1e-12)
    best = p.route(a, b, method="optimal").length
    for method in ("mesh", "descent", "graph", "astar"):
        r = p.route(a, b, method=method)
        assert r.reached
        assert room.covers(shapely.LineString(r.points)), method
        assert room.covers(shapely.LineString(r.raw_points)), method
        assert r.length >= best * (1 - 1e-9), method
        assert r.length == pytest.approx(best, rel=1e-6), method  # one way round here


# -- regressions a verification sweep found in this session's changes ----------------------

def test_thin_walls_are_not_narrow_free_space():
    """A wall 1e-6 thick brings its two faces close across the obstacle, where Triangle puts
    no vertex: not refused (the narrow-gap estimate counts gaps across free space only)."""
    wall = [(0.5, 0.1), (0.5 + 1e-6, 0.1), (0.5 + 1e-6, 0.9), (0.5, 0.9)]
    p = divroute.build(divroute.Domain([(0, 0), (1, 0), (1, 1), (0, 1)], [wall]),
                       vertices=3000)
    assert p.n_vertices < 3 * 3000
    assert p.route((0.25, 0.5), (0.75, 0.5), method="mesh").reached


def test_corner_contacts_are_not_long_passages():
    """A checkerboard of squares touching at corners (the domain joins them at each
    contact): the mesh grades away from each contact point, and is built (Triangle: about
    5x the target), not refused as a passage 1.5e-4 wide."""
    squares = [shapely.box(x, y, x + 1, y + 1) for x in range(5, 25) for y in range(5, 25)
               if (x + y) % 2 == 0 and x % 4 < 2]
    poly = shapely.box(0, 0, 30, 30).difference(shapely.union_all(squares))
    from divroute.errors import DivrouteWarning

    with pytest.warns(DivrouteWarning, match="features narrower than its spacing"):
        p = divroute.build(poly, vertices=2000, coords=8)
    assert p.n_vertices < 20 * 2000


def test_more_sites_than_vertices_refused_before_the_build():
    import time

    t = time.perf_counter()
    with pytest.raises(ParameterError, match=r"sites: 5,000 sites exceed the mesh's "
                                             r"3,000 vertices"):
        divroute.build("holes3", vertices=3000, sites=5000)
    assert time.perf_counter() - t < 1.0


def test_a_point_in_a_slit_narrower_than_the_simplification_routes():
    """A slit 1e-5 wide and 0.006 deep (spacing 0.019): the mesher's simplification made it
    a sliver of tiny triangles, the median boundary edge (and with it how far a point may
    be snapped) collapsed to 2.9e-7, and a start in the slit was 'outside the domain' for
    every mesh method (a QA sweep)."""
    w = 1e-5
    poly = shapely.Polygon([(0, 0), (1, 0), (1, 1), (0.5 + w / 2, 1), (0.5 + w / 2, 1.006),
                            (0.5 - w / 2, 1.006), (0.5 - w / 2, 1), (0, 1)])
    p = divroute.build(poly, vertices=5000, coords=8)
    start, goal = (0.5, 1.004), (0.1, 0.1)
    best = p.route(start, goal, method="optimal").length
    for method in ("mesh", "descent", "astar"):
        r = p.route(start, goal, method=method)
        assert r.reached and poly.buffer(1e-12).covers(shapely.LineString(r.points))
        assert r.length == pytest.approx(best, rel=1e-9)
