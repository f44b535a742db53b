"""Numerics at the edges: underflowing coordinates, targets next to the boundary, sites very
close together. (pytest turns every warning into an error, so "no warnings" is checked too.)"""

from __future__ import annotations

import numpy as np
import pytest

import divroute
import divroute.divergence
import divroute.routing  # used as divroute.routing below; not imported by `import divroute`
from divroute import Domain
from divroute.coordinates import COORD_FLOOR
from divroute.errors import OutsideDomainError

LENGTH = 300.0  # a corridor 300 widths long: harmonic measures fall to exp(-pi 300) ~ 1e-409


@pytest.fixture(scope="module")
def corridor():
    d = Domain([[0, 0], [LENGTH, 0], [LENGTH, 1], [0, 1]], name="corridor")
    return divroute.build(d, vertices=8000, coords=16, sites=60)


def test_underflowing_coordinates_are_floored_and_finite(corridor):
    p = corridor
    C = p.coordinates
    inner = np.setdiff1d(np.arange(len(C)), p.mesh.boundary)
    floored = C[inner] <= COORD_FLOOR
    assert floored.sum() > 1000  # the corridor really underflows double precision
    assert (C[inner] >= COORD_FLOOR).all() and np.isfinite(C).all()
    assert np.abs(C.sum(axis=1) - 1).max() < 1e-9
    # Above the floor the values keep their relative precision (one-signed substitutions):
    # the measure of a segment at the far end decays along the corridor's centre line as in
    # a strip of width 1, by exp(-pi) per unit of length, down to 1e-200 and below.
    far = int(np.argmax(p.coordinates_at((LENGTH - 0.5, 0.5))))
    xs = np.linspace(100, 250, 16)
    vals = p.coordinates_at(np.column_stack([xs, np.full_like(xs, 0.5)]))[:, far]
    assert vals[0] < 1e-200 and (vals > 1e-290).all()
    rate = np.diff(np.log(vals)) / np.diff(xs)
    np.testing.assert_allclose(rate, np.pi, rtol=0.02)


def test_fields_are_finite_inside_even_where_coordinates_underflow(corridor):
    p = corridor
    inner = np.setdiff1d(np.arange(p.n_vertices), p.mesh.boundary)
    for div in ("kl", "hellinger", "chi2", "rkl"):
        f = p.distance_field((LENGTH - 0.5, 0.5), divergence=div)
        assert np.isfinite(f[inner]).all() and (f[inner] >= 0).all()


@pytest.mark.parametrize("method", ["mesh", "descent", "graph"])
def test_routes_cross_the_underflow_region(corridor, method):
    a, b = (0.5, 0.5), (LENGTH - 0.5, 0.5)
    path = corridor.route(a, b, method=method)
    P = path.points
    assert path.reached and np.allclose(P[0], a) and np.allclose(P[-1], b)
    assert corridor.domain.contains(P, tol=1e-9).all()
    # Where every coordinate of the target's support underflows, the field is flat and the
    # walks escape plateaus; they still go roughly straight (measured: mesh 1.07 x).
    if method != "descent":
        assert path.length < 1.5 * (LENGTH - 1)


def test_greedy_graph_holds_across_the_underflow_region(corridor):
    rep = corridor.check_greedy()
    assert rep["ok"] and not rep["violations"] and not rep["routing_failures"]


@pytest.fixture(scope="module")
def disk_with_graph():
    # Its own planner: building a graph on the session's disk_planner would make what later
    # tests see depend on the order they run in.
    return divroute.build("disk", vertices=8000, coords=12, sites=60)


@pytest.mark.parametrize("gap", [1e-3, 1e-6, 1e-9, 1e-12])
@pytest.mark.parametrize("method", ["mesh", "descent", "graph", "astar"])
def test_targets_next_to_the_boundary(disk_with_graph, method, gap):
    p = disk_with_graph
    O = p.domain.outer
    mid = 0.5 * (O[40] + O[41])  # an edge's midpoint, then gap inwards (to the centre)
    goal = mid - gap * mid / np.linalg.norm(mid)
    assert p.domain.contains(goal)
    assert p.domain.boundary_distance(goal) == pytest.approx(gap, rel=1e-3, abs=1e-15)
    path = p.route((-0.3, -0.2), goal, method=method)
    assert path.reached and np.allclose(path.points[-1], goal, atol=0, rtol=0)
    assert p.domain.contains(path.points[1:-1], tol=1e-12).all()
    y = p.coordinates_at(goal)
    assert np.isfinite(y).all() and abs(y.sum() - 1) < 1e-9


def test_a_target_on_the_boundary_is_refused(disk_planner):
    on = disk_planner.domain.outer[3]
    with pytest.raises(OutsideDomainError, match="on the boundary"):
        disk_planner.route((0.0, 0.0), tuple(on), method="mesh")


def test_sites_very_close_together(disk_planner):
    p = disk_planner
    base = divroute.gallery.points_inside(p.domain, 30, seed=2)
    close = np.vstack([base, base[0] + [1e-5, 0.0]])  # distinguishable in float32
    g = divroute.routing.make_site_graph(p.mesh, p.domain, p.coordinates, p._divergence, close,
                                         coordinates_at=p.coordinates_at)
    assert g.m == 31 and g.D.shape == (31, 31) and np.isfinite(g.D).all()
    off = ~np.eye(31, dtype=bool)
    assert (np.diag(g.D) == 0).all() and (g.D[off] > 0).all()
    # The site 1e-5 from site 0 is told apart from it, and is the nearest to it both ways.
    assert np.argmin(np.where(off[0], g.D[0], np.inf)) == 30
    assert np.argmin(np.where(off[30], g.D[30], np.inf)) == 0
    # D against the plain formula (4) on the sites' own coordinates (float32, renormalised).
    C = p.coordinates_at(close).astype(np.float32).astype(np.float64)
    C /= C.sum(axis=1, keepdims=True)
    ref = np.array([divroute.divergence.naive_distance("kl", y, C) for y in C])
    np.testing.assert_allclose(g.D, ref, rtol=1e-6, atol=1e-13)
    assert g.D[0, 30] == pytest.approx(ref[0, 30], rel=1e-3)  # ~2e-10, above the atol
    rep = divroute.routing.check_greedy(g)
    assert rep["ok"]
    twins = np.vstack([base, base[0] + [1e-12, 0.0]])  # equal to float32 precision
    g = divroute.routing.make_site_graph(p.mesh, p.domain, p.coordinates, p._divergence,
                                         twins, coordinates_at=p.coordinates_at)
    assert g.D[0, 30] == 0 and g.D[30, 0] == 0  # d_f cannot tell them apart ...
    assert g.R[0, 30] > 0 and g.R[30, 0] > 0  # ... the order can, by distance
    assert divroute.routing.check_greedy(g)["ok"]
    assert g.greedy_route(0, 30)[-1] == 30 and g.greedy_route(30, 0)[-1] == 0
    # The routing table decides from one row at a time: the same order, bit for bit.
    table = divroute.routing.table_from_graph(g)
    for t in range(g.m):
        np.testing.assert_array_equal(table.order(t), g.R[t])
    assert table.route(0, 30).reached and table.route(30, 0).reached


def test_points_in_the_sliver_between_domain_and_mesh(disk_planner):
    """The meshed boundary simplifies the domain's by up to 1 % of the spacing: a point of
    the domain cut off by it is located on the mesh boundary, and routes reach it."""
    p = disk_planner
    O = p.domain.outer
    mids = 0.5 * (O + np.roll(O, -1, axis=0))
    cand = mids * (1 - 1e-9)
    outside_mesh = p.mesh.locator.find(cand) < 0
    assert outside_mesh.sum() >= 10 and p.domain.contains(cand).all()
    sliver = cand[outside_mesh][:5]
    tri, W = p.mesh.locate(sliver)
    assert (tri >= 0).all() and np.allclose(W.sum(axis=1), 1) and (W >= 0).all()
    # Located on the boundary edge nearest to it: within the snap distance.
    located = np.einsum("ij,ijk->ik", W, p.mesh.vertices[p.mesh.triangles[tri]])
    gap = np.linalg.norm(located - sliver, axis=1)
    assert (gap <= p.mesh.snap_distance).all() and (gap > 0).all()
    for goal in sliver[:3]:
        path = p.route((0.1, -0.2), goal, method="descent")
        assert path.reached and np.array_equal(path.points[-1], goal)
    with pytest.raises(OutsideDomainError, match="outside the domain"):
        p.mesh.locate(mids[:1] * (1 + 10 * p.mesh.snap_distance))


def test_routes_from_the_sliver_take_no_detour():
    """A point in the domain but outside the meshed boundary (the mesh drops a 0.001 bump)
    routes as the point where it is located does: its first leg is tested from there."""
    h = 0.001
    dom = divroute.Domain([(0, 0), (5, 0), (5.05, -h), (5.1, 0), (10, 0), (10, 10), (0, 10)])
    p = divroute.build(dom, vertices=2000, coords=8, sites=40)
    sliver = np.array([5.05, -h / 2])
    tri, W = p.mesh.locate(sliver)
    on_mesh = W[0] @ p.mesh.vertices[p.mesh.triangles[tri[0]]]
    assert not np.allclose(on_mesh, sliver)  # the point was snapped onto the mesh
    gap = float(np.linalg.norm(on_mesh - sliver))
    for method in ("mesh", "descent", "graph"):
        for a, b in ((sliver, (5.0, 5.0)), ((5.0, 5.0), sliver)):
            r = p.route(a, b, method=method)
            moved = p.route(*(on_mesh if np.array_equal(x, sliver) else x for x in (a, b)),
                            method=method)
            assert r.reached and abs(r.length - moved.length) <= 2 * gap + 1e-12, method
