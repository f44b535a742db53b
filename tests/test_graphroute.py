"""Graph routes in one compiled call (divroute.graphroute._route_ends: locate the ends,
route, measure, count) against the steps one by one (the mesh's point location, the route
kernel, the polyline's length, the sites' degrees), on many random pairs of every gallery
domain, on mesh vertices and edges, at the sites, and in the boundary sliver."""

import numpy as np
import pytest

import divroute
from divroute import gallery
from divroute import graphroute as gr
from divroute.path import polyline_length
from divroute.query import Query, Workspace
from divroute.routing import route_points
from divroute.taut import taut_reference

PAIRS = 150


@pytest.fixture(scope="module", params=gallery.names())
def planner(request):
    return divroute.build(request.param, vertices=5000, coords=12, sites=80)


def _query(p, a, b):
    ends = np.array([a, b], dtype=np.float64)
    return Query.locate(p.mesh, p.coordinates, ends[0], ends[1], p.divergence, ends=ends)


def _steps(p, q):
    """The route of query q step by step: located by the mesh (its snapping of the sliver
    too), routed by the plain call of the route kernel, measured and counted in numpy."""
    g, mesh, catch = p.graph, p.mesh, p.graph.catchment
    poly, off = gr.edge_polylines(g)
    out, sites = np.empty((gr.capacity(g, mesh), 2)), np.empty(g.m + 1, np.int64)
    n, a, _ = gr._route(mesh.vertices, mesh.triangles, q.start, q.goal, q.start_tri,
                        q.start_weights, q.goal_tri, q.goal_weights, catch.site,
                        catch.parent, g.points, g.vertices, g.indptr, g.indices,
                        g.edge_index, g.edges, g.R, poly, off, sites, out)
    assert n > 0
    P, hops = out[:n].copy(), sites[:a].copy()
    evaluated = int(g.degree[hops[:-1]].sum()) + 1 if len(hops) > 1 else 1
    return P, hops, polyline_length(P), evaluated


def _assert_route(r, steps):
    P, hops, length, evaluated = steps
    np.testing.assert_array_equal(r.points, P)
    np.testing.assert_array_equal(r.vertices, hops)
    assert r.points.dtype == np.float64 and r.vertices.dtype == np.int64
    assert (r.length, r.hops, r.evaluated, r.stuck, r.reached) == (
        length, len(hops) - 1, evaluated, 0, True)
    assert type(r.length) is float and type(r.evaluated) is int
    assert r.info == {"entry_site": int(hops[0]), "exit_site": int(hops[-1])}
    assert all(type(v) is int for v in r.info.values())


def test_one_call_equals_the_steps(planner):
    p = planner
    nav = p.navmesh()
    ws = Workspace(p.n_vertices)
    pts = gallery.points_inside(p.domain, 2 * PAIRS, seed=21)
    for i, (a, b) in enumerate(zip(pts[:PAIRS], pts[PAIRS:])):
        q = _query(p, a, b)
        r = route_points(p.graph, p.mesh, q, ws)  # located in the compiled call
        assert q.location is None
        steps = _steps(p, _query(p, a, b))
        _assert_route(r, steps)
        q.start_tri  # noqa: B018 - located by the mesh now: the call takes its triangles
        assert q.location is not None
        _assert_route(route_points(p.graph, p.mesh, q, ws), steps)
        t = p.route(a, b, method="graph")
        np.testing.assert_array_equal(t.raw_points, steps[0])
        assert t.raw_length == steps[2]
        if i % 3 == 0:
            P, info = taut_reference(nav, steps[0])
            np.testing.assert_array_equal(t.points, P)
            assert t.length == pytest.approx(info["length"], rel=1e-12)


def test_ends_on_mesh_vertices_and_edges_and_at_the_sites(planner):
    """Ties in the point location (ends on mesh vertices and edges), ends at the sites
    themselves (a route of one point from a site to itself), and start == goal."""
    p = planner
    V, F = p.mesh.vertices, p.mesh.triangles
    inner = np.flatnonzero(~p.mesh.is_boundary)
    rng = np.random.default_rng(5)
    ends = [V[v] for v in rng.choice(inner, 20, replace=False)]
    ends += [0.5 * (V[F[t, 0]] + V[F[t, 1]]) for t in rng.choice(len(F), 20, replace=False)]
    ends += list(p.graph.points[:10])
    ends = [e for e in ends if p.domain.contains(np.asarray(e)[None])[0]]
    ws = Workspace(p.n_vertices)
    for a, b in zip(ends, ends[::-1]):
        _assert_route(route_points(p.graph, p.mesh, _query(p, a, b), ws),
                      _steps(p, _query(p, a, b)))
    for s in p.graph.points[:5]:
        r = route_points(p.graph, p.mesh, _query(p, s, s), ws)
        _assert_route(r, _steps(p, _query(p, s, s)))
        assert r.hops == 0 and len(r.points) == 1
        t = p.route(tuple(s), tuple(s), method="graph")
        assert t.reached and len(t.points) == 1


def test_ends_in_the_sliver_are_located_by_the_mesh():
    """A point of the domain outside the meshed boundary lies in no triangle: the compiled
    call hands it back, the mesh locates it (snapped onto the boundary) and a second call
    routes, as the steps do."""
    p = divroute.build("disk", vertices=5000, coords=12, sites=60)
    O = p.domain.outer
    cand = 0.5 * (O + np.roll(O, -1, axis=0)) * (1 - 1e-9)
    sliver = cand[p.mesh.locator.find(cand) < 0][:4]
    assert len(sliver) and p.domain.contains(sliver).all()
    ws = Workspace(p.n_vertices)
    for s in sliver:
        for a, b in ((s, (0.1, -0.2)), ((0.1, -0.2), s)):
            q = _query(p, a, b)
            _assert_route(route_points(p.graph, p.mesh, q, ws), _steps(p, _query(p, a, b)))
            assert q.location is not None  # located by the mesh, for the second call
            assert p.route(a, b, method="graph").reached


def test_the_kernel_locates_or_hands_back():
    """The compiled call itself: ends it locates and the same ends located by the mesh give
    one route; an end in no triangle gives status 1 and nothing else."""
    p = divroute.build("holes3", vertices=3000, coords=10, sites=40)
    g, mesh = p.graph, p.mesh
    poly, off = gr.edge_polylines(g)
    out, sites = gr._buffers(g, mesh, Workspace(p.n_vertices))
    G = (g.catchment.site, g.catchment.parent, g.points, g.vertices, g.indptr, g.indices,
         g.edge_index, g.edges, g.R, poly, off)
    loc = mesh.locator.kernel_args
    for a, b in zip(*np.split(gallery.points_inside(p.domain, 40, seed=4), 2)):
        ends = np.ascontiguousarray([a, b])
        status, P, hops, length, evaluated, s0, s1 = gr._route_ends(
            loc, G, ends, -1, gr._NO_WEIGHTS, -1, gr._NO_WEIGHTS, out, sites)
        assert status == 0 and (s0, s1) == (hops[0], hops[-1])
        tri, W = mesh.locate_checked(ends)
        given = gr._route_ends(loc, G, ends, int(tri[0]), W[0], int(tri[1]), W[1], out, sites)
        assert given[0] == 0 and np.array_equal(given[1], P)
        assert given[3:] == (length, evaluated, s0, s1)
        np.testing.assert_array_equal(given[2], hops)
    far = np.array([a, [1e6, 1e6]])
    assert gr._route_ends(loc, G, far, -1, gr._NO_WEIGHTS, -1, gr._NO_WEIGHTS, out,
                          sites)[0] == 1


def test_the_pull_in_the_same_call_equals_the_taut_of_the_route(planner, monkeypatch):
    """A taut graph route is pulled in the compiled call that routes
    (_route_ends_taut): bit for bit divroute.taut.taut of the raw route, with no second
    pull; where the call leaves the pull to the facade (here forced), the facade's pull gives
    the same path."""
    import divroute.planner as planner_module
    from divroute.taut import taut

    p = planner
    nav = p.navmesh()
    pulls = []
    real = planner_module.pull_taut
    monkeypatch.setattr(planner_module, "pull_taut",
                        lambda *a: pulls.append(1) or real(*a))
    pts = gallery.points_inside(p.domain, 2 * PAIRS, seed=22)
    routes = []
    for a, b in zip(pts[:PAIRS], pts[PAIRS:]):
        r = p.route(a, b, method="graph")
        P, info = taut(nav, r.raw_points)
        np.testing.assert_array_equal(r.points, P)
        assert r.length == info["length"] and r.raw_points is not r.points
        routes.append(r)
    assert not pulls
    fused = gr._route_ends_taut

    def declined(*args):
        *head, ok, T, length = fused(*args)
        return (*head, False, T, length)

    monkeypatch.setattr(gr, "_route_ends_taut", declined)
    for (a, b), r in zip(zip(pts[:PAIRS], pts[PAIRS:]), routes):
        s = p.route(a, b, method="graph")
        np.testing.assert_array_equal(s.points, r.points)
        np.testing.assert_array_equal(s.raw_points, r.raw_points)
        assert (s.length, s.raw_length, s.hops, s.evaluated) == (
            r.length, r.raw_length, r.hops, r.evaluated)
    assert len(pulls) == PAIRS
