"""Taut paths: the coarse triangulation, then trace, cancel and funnel, against the exact
optimum on every gallery domain, against an independent construction of the shortest path
that winds once around a hole (the domain cut along rays), on hand-made degenerate inputs,
and the compiled kernels against their plain twins."""

import heapq
import math

import numpy as np
import pytest
import shapely
from _optimum import Optimal as _Optimal
from _optimum import covering as _covering
from _optimum import inside as _inside
from _optimum import loops_domain as _loops_domain
from _optimum import same_loops as _same_loops
from shapely.geometry import LineString, Point, Polygon

import divroute
from divroute import gallery
from divroute.baselines.optimal import VisibilityGraph, reflex_vertices
from divroute.errors import DivrouteError, OutsideDomainError, ParameterError
from divroute.navmesh import NavMesh, coarse_triangulation
from divroute.path import polyline_length
from divroute.taut import (
    GOAL,
    START,
    cancel_reference,
    funnel,
    funnel_reference,
    leaving_segment,
    sleeve,
    start_triangle,
    taut,
    taut_reference,
    trace_reference,
)
from divroute.walk import walk_segment

SIZES = {"disk": (3000, 12), "nonconvex": (4000, 12), "spiral": (5000, 12),
         "holes3": (5000, 12), "holes5": (6000, 16), "office": (8000, 30)}
PAIRS = 200
RAW = ("mesh", "descent", "astar")
REL = 1e-9


def _square_with_holes(*holes, size=(3.0, 3.0)):
    w, h = size
    return divroute.Domain([(0, 0), (w, 0), (w, h), (0, h)], list(holes))


class _Raw:
    """A method's own path: ``raw_points`` where the planner already pulls routes taut."""

    def __init__(self, result):
        self.points = getattr(result, "raw_points", None)
        self.length = getattr(result, "raw_length", None)
        if self.points is None:
            self.points, self.length = result.points, result.length
        self.reached = result.reached


# --------------------------------------------------------------------------- fixtures

_CACHE = {}


def _gallery_case(name):
    if name not in _CACHE:
        k, n = SIZES[name]
        planner = divroute.build(name, vertices=k, coords=n)
        nav = coarse_triangulation(planner.mesh)
        pts = gallery.points_inside(planner.domain, 2 * PAIRS, seed=12)
        optimal = _Optimal(planner)
        pairs = []
        for a, b in zip(pts[:PAIRS], pts[PAIRS:]):
            opt = optimal(a, b)
            raw = {m: _Raw(planner.route(a, b, method=m)) for m in RAW}
            pairs.append((a, b, opt, raw))
        _CACHE[name] = (planner, nav, pairs)
    return _CACHE[name]


@pytest.fixture(scope="module", params=gallery.names())
def case(request):
    return _gallery_case(request.param)


# --------------------------------------------------------------------------- navmesh

def test_coarse_triangulation_is_the_loops_without_steiner_points(case):
    planner, nav, _ = case
    mesh = planner.mesh
    L = mesh.loops.loops
    assert isinstance(nav, NavMesh)
    np.testing.assert_array_equal(nav.vertices, np.concatenate(L))  # bit for bit, in order
    h = len(L) - 1
    assert len(nav.triangles) == nav.n_vertices + 2 * h - 2
    assert np.all(nav.triangle_areas > 0)
    # Every vertex and every loop edge is on the boundary, and nothing else is.
    T = nav.topology
    got = {tuple(sorted(e)) for e in T.boundary_edges.tolist()}
    want = {tuple(sorted((int(a), int(b)))) for idx in nav.loop_vertices
            for a, b in zip(idx, np.roll(idx, -1))}
    assert got == want
    # Its union is the loops' polygon, which is the dense mesh's union.
    union = shapely.union_all(shapely.polygons(nav.vertices[nav.triangles]))
    target = Polygon(L[0], list(L[1:]))
    assert union.symmetric_difference(target).area <= 1e-12 * target.area
    assert nav.triangle_areas.sum() == pytest.approx(mesh.triangle_areas.sum(), rel=1e-12)
    for i in range(len(L)):
        np.testing.assert_allclose(nav.loop_arclength[i], mesh.loops.cumlength(i)[:-1],
                                   rtol=1e-13, atol=0)
    assert nav.departure == pytest.approx(0.01 * mesh.info["spacing"])
    # The reflex vertices are the loops' (those the exact optimum bends at).
    np.testing.assert_array_equal(
        np.sort(nav.vertices[nav.reflex].view("f8,f8").ravel()),
        np.sort(reflex_vertices(_loops_domain(mesh)).view("f8,f8").ravel()))


def _locator_agrees_with_brute_force(nav, P):
    G = nav.edge_lines
    D = np.einsum("tek,nk->nte", G[..., :2], P) + G[None, :, :, 2]  # (N, t, 3) distances
    holds = (D >= -nav.tolerance).all(axis=2)
    got = np.array([nav.triangle_at(x, y) for x, y in P])
    inside = got >= 0
    assert np.array_equal(inside, holds.any(axis=1))
    assert holds[np.flatnonzero(inside), got[inside]].all()
    return inside.mean()


def test_point_location_grid(case):
    planner, nav, _ = case
    rng = np.random.default_rng(8)
    lo, hi = nav.vertices.min(0), nav.vertices.max(0)
    P = np.concatenate([rng.uniform(lo - 0.1, hi + 0.1, (3000, 2)),
                        nav.vertices + rng.normal(scale=2 * nav.tolerance,
                                                  size=nav.vertices.shape),
                        0.5 * (nav.vertices[nav.edges[:, 0]] + nav.vertices[nav.edges[:, 1]])])
    assert 0.2 < _locator_agrees_with_brute_force(nav, P) < 1.0


def test_navmesh_pickles_without_its_caches(case):
    import pickle

    planner, nav, pairs = case
    _ = nav.topology, nav.edge_lines, nav.grid
    again = pickle.loads(pickle.dumps(nav))
    assert isinstance(again, NavMesh) and "topology" not in again.__dict__
    for _a, _b, _opt, raw in pairs[:10]:
        np.testing.assert_array_equal(taut(again, raw["mesh"].points)[0],
                                      taut(nav, raw["mesh"].points)[0])


def test_coarse_triangulation_of_many_holes_and_its_refusals():
    rng = np.random.default_rng(3)
    # 150 squares of side 0.6 on a jittered grid in a 40 x 40 square, none touching.
    centres = np.stack(np.meshgrid(np.arange(15), np.arange(10)), -1).reshape(-1, 2) * 2.6 + 2
    centres = centres + rng.uniform(-0.4, 0.4, centres.shape)
    holes = [[(x - 0.3, y - 0.3), (x + 0.3, y - 0.3), (x + 0.3, y + 0.3), (x - 0.3, y + 0.3)]
             for x, y in centres]
    d = divroute.Domain([(0, 0), (40, 0), (40, 30), (0, 30)], holes)
    nav = coarse_triangulation(d)
    assert nav.n_vertices == 4 + 4 * 150 and len(nav.triangles) == nav.n_vertices + 300 - 2
    assert nav.triangle_areas.sum() == pytest.approx(d.area, rel=1e-13)
    assert nav.departure == 0.0 and not nav.reflex[:4].any() and nav.reflex[4:].all()
    P = rng.uniform((-1, -1), (41, 31), (4000, 2))
    assert 0.5 < _locator_agrees_with_brute_force(nav, P) < 1.0
    # Walks work on it: across the field of holes, some segments pass, some are blocked.
    P = rng.uniform((0, 0), (40, 30), (200, 2))
    P = P[d.contains(P)]
    ok = [walk_segment(nav, a, b).inside for a, b in zip(P[:-1], P[1:])]
    cover = _covering(d)
    assert ok == [bool(cover.covers(LineString([a, b]))) for a, b in zip(P[:-1], P[1:])]
    # Crossing loops are refused (Triangle would add a vertex where they cross).
    from divroute.mesh import BoundaryLoops

    bow = BoundaryLoops((np.array([[0, 0], [2, 0], [2, 2], [0, 2.0]]),
                         np.array([[1, 1], [3, 1.5], [1, 1.5]])))
    with pytest.raises(divroute.InvalidDomainError):
        coarse_triangulation(bow)
    with pytest.raises(divroute.InvalidDomainError):
        coarse_triangulation("office")
    with pytest.raises(divroute.InvalidDomainError, match="at least 3"):
        coarse_triangulation(BoundaryLoops((np.array([[0, 0], [1, 0.0]]),)))
    from divroute.mesh import Mesh

    toy = Mesh(np.array([[0, 0], [1, 0], [0, 1.0]]), np.array([[0, 1, 2]]), (), (), None)
    with pytest.raises(divroute.InvalidDomainError, match="no boundary loops"):
        coarse_triangulation(toy)


def test_point_location_grid_with_long_thin_triangles():
    """A thin diagonal band, 200 vertices along one side and 2 on the other: its fan of
    long triangles would fill every cell of a fine grid, so the grid is made coarser."""
    s = np.linspace(0, 1, 200)[1:-1]
    lower = np.stack([100 * s + 0.05, 100 * s - 0.05], axis=1)
    d = divroute.Domain(np.vstack([[[0, 0]], lower, [[100, 100], [99.9, 100.1], [-0.1, 0.1]]]))
    nav = coarse_triangulation(d)
    assert repr(nav) == f"NavMesh(vertices={nav.n_vertices}, triangles=200, holes=0)"
    x0, y0, inv_h, nx, ny, ptr, tri = nav.grid
    assert len(tri) <= 16 * len(nav.triangles) and nx * ny < len(nav.triangles)
    rng = np.random.default_rng(4)
    u = rng.uniform(0, 100, 3000)
    P = np.stack([u, u], axis=1) + rng.normal(scale=0.1, size=(3000, 2))
    assert 0.3 < _locator_agrees_with_brute_force(nav, P) < 1.0


# --------------------------------------------------------------------------- gallery

def test_taut_is_between_the_optimum_and_the_raw_path(case):
    planner, nav, pairs = case
    poly = _covering(planner.domain)
    checked = 0
    for a, b, opt, raw in pairs:
        for m, r in raw.items():
            if not r.reached:
                continue
            P, info = taut(nav, r.points)
            checked += 1
            assert np.array_equal(P[0], a) and np.array_equal(P[-1], b), m
            assert info["length"] == pytest.approx(polyline_length(P), rel=1e-15)
            assert info["length"] <= r.length * (1 + REL), (m, info["length"], r.length)
            assert info["length"] >= opt.length * (1 - REL), (m, info["length"], opt.length)
            assert _inside(poly, P), (m, a.tolist(), b.tolist())
            # It bends only at reflex boundary vertices.
            assert nav.reflex[info["vertices"]].all(), m
    assert checked >= 0.95 * len(RAW) * len(pairs)


def test_the_optimal_class_gives_the_optimum(case):
    """taut(optimal) is the optimum; taut(A*) is for most pairs (A* on the mesh graph
    mostly finds the optimal class)."""
    planner, nav, pairs = case
    same = []
    for _a, _b, opt, raw in pairs:
        P, info = taut(nav, opt.points)
        assert info["length"] == pytest.approx(opt.length, rel=REL, abs=0)
        assert len(P) <= len(opt.points)
        r = raw["astar"]
        if r.reached:
            same.append(abs(taut(nav, r.points)[1]["length"] / opt.length - 1) <= REL)
    fraction = float(np.mean(same))
    # Measured 1.0 (disk, nonconvex, spiral), 0.98 (holes3), 0.985 (holes5), 0.965 (office);
    # the others are another class within 1.2 % of the optimum's length.
    assert fraction >= 0.95, fraction


def test_taut_is_idempotent_and_the_twins_agree(case):
    planner, nav, pairs = case
    for i, (_a, _b, _opt, raw) in enumerate(pairs):
        for m, r in raw.items():
            P, info = taut(nav, r.points)
            Q, again = taut(nav, P)
            np.testing.assert_array_equal(Q, P)
            assert again["length"] == info["length"]
            if i % 4 == 0 or m == "mesh" and i % 2 == 0:  # the plain twin is slow
                R, ref = taut_reference(nav, r.points)
                np.testing.assert_array_equal(R, P)
                np.testing.assert_array_equal(ref["vertices"], info["vertices"])
                assert ref["length"] == pytest.approx(info["length"], rel=1e-12)
                for key in ("crossings", "cancelled", "sleeve", "slack"):
                    assert ref[key] == info[key], key


def test_sleeve_is_reduced_and_its_twin_agrees(case):
    """The compiled trace cancels on the fly; the plain one traces everything and a
    separate pass rescans: the same reduced sleeve, a chain of shared edges."""
    planner, nav, pairs = case
    F = nav.triangles
    seen_cancel = 0
    for _a, _b, _opt, raw in pairs:
        for m in ("mesh", "astar"):
            pts = raw[m].points
            tris, portals = sleeve(nav, pts)
            full_t, full_p = sleeve(nav, pts, reduced=False)
            ref_t, ref_p, dropped = cancel_reference(full_t, full_p)
            np.testing.assert_array_equal(tris, ref_t)
            np.testing.assert_array_equal(portals, ref_p)
            seen_cancel += dropped > 0
            assert np.all(tris[:-2] != tris[2:])  # reduced
            for (l, r), t, u in zip(portals, tris[:-1], tris[1:]):
                assert {int(l), int(r)} == set(F[t]) & set(F[u])
    # Raw paths often step back over a coarse edge: measured in 18 (disk) to 192 (spiral)
    # of these 400 paths.
    assert seen_cancel >= 10


def test_leaving_segment_and_its_twin_agree(case):
    """The route's inside check (the compiled call that locates the start and traces)
    against the plain trace: every raw path stays inside; random polylines across the
    domain, many through holes, leave at the same segment."""
    planner, nav, pairs = case
    for _a, _b, _opt, raw in pairs[:40]:
        for r in raw.values():
            assert leaving_segment(nav, r.points) == -1
    rng = np.random.default_rng(8)
    pts = gallery.points_inside(planner.domain, 400, seed=31)
    left = 0
    for i in range(0, 400, 4):
        P = pts[i:i + 1 + int(rng.integers(1, 4))]
        bad = leaving_segment(nav, P)
        assert bad == trace_reference(nav, P, start_triangle(nav, P[0]))[3]
        left += bad >= 0
    assert leaving_segment(nav, pts[:1]) == -1
    assert leaving_segment(nav, [(1e6, 1e6), pts[0]]) == 0
    if len(planner.domain.holes):
        assert left >= 10, left


# --------------------------------------------------------------------------- winding

def _orient(a, b, c):
    return (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])


def _crosses(P, Q, a, b):
    """Whether segments P[i] Q[i] properly cross segment ab (vectorised)."""
    o1 = _orient(P.T, Q.T, a)
    o2 = _orient(P.T, Q.T, b)
    o3 = _orient(a, b, P.T)
    o4 = _orient(a, b, Q.T)
    return (o1 * o2 < 0) & (o3 * o4 < 0)


class _CutDomain:
    """The domain cut along one ray from each hole to the outer ring (simply connected):
    shortest paths by the visibility graph of the domain's reflex vertices, a segment being
    visible when shapely finds it in the domain and it properly crosses no ray.  Built from
    shapely and the gallery domain alone: no mesh, walk or funnel."""

    def __init__(self, domain, rays):
        self.poly = _covering(domain)
        self.rays = rays
        # The walls the segments must not cross: the rays grown by 1e-6 of their length at
        # both ends, into the hole and past the outer ring, so a segment along the hole's
        # edge through a ray's foot crosses it whatever the rounding of that foot.
        self.walls = [(a - 1e-6 * (b - a), b + 1e-6 * (b - a)) for a, b in rays]
        self.nodes = reflex_vertices(domain)

    def visible(self, P, Q, skip=-1):
        """Segments P[i] Q[i] in the cut domain; ray ``skip`` is not checked (segments
        ending on it, which cannot cross it elsewhere; their end, rounded, may lie a hair
        beyond it)."""
        P = np.atleast_2d(P).astype(float)
        Q = np.broadcast_to(np.atleast_2d(Q).astype(float), P.shape)
        ok = shapely.covers(self.poly, shapely.linestrings(np.stack([P, Q], axis=1)))
        for j, (a, b) in enumerate(self.walls):
            if j != skip:
                ok &= ~_crosses(P, Q, a, b)
        return ok

    def distances(self, s):
        """Shortest distances in the cut domain from point s to every node (Dijkstra)."""
        N = self.nodes
        r = len(N)
        i, j = np.triu_indices(r, 1)
        vis = self.visible(N[i], N[j])
        adj = [[] for _ in range(r + 1)]
        for u, v in zip(i[vis], j[vis]):
            w = float(np.hypot(*(N[u] - N[v])))
            adj[u].append((v, w))
            adj[v].append((u, w))
        for u in np.flatnonzero(self.visible(np.repeat([s], r, 0), N)):
            adj[r].append((int(u), float(np.hypot(*(N[u] - s)))))
        dist = np.full(r + 1, np.inf)
        dist[r] = 0.0
        heap = [(0.0, r)]
        while heap:
            d, u = heapq.heappop(heap)
            if d > dist[u]:
                continue
            for v, w in adj[u]:
                if d + w < dist[v]:
                    dist[v] = d + w
                    heapq.heappush(heap, (d + w, v))
        return dist  # the last entry is s itself

    def to_ray_point(self, s, dist, x, side, j):
        """The shortest distance from s to point x on ray j, arriving from ``side`` (the
        sign of the orientation of the ray and the last point before x)."""
        a, b = self.rays[j]
        cand = np.concatenate([self.nodes, [s]])
        on_side = np.sign(_orient(a, b, cand.T)) == side
        ok = on_side & np.isfinite(dist)
        idx = np.flatnonzero(ok)
        if not len(idx):
            return np.inf
        vis = self.visible(cand[idx], x, skip=j)
        idx = idx[vis]
        if not len(idx):
            return np.inf
        return float(np.min(dist[idx] + np.linalg.norm(cand[idx] - x, axis=1)))

    def through_ray(self, s, g, j, side):
        """The shortest path from s to g crossing ray j once, from ``side`` to the other,
        and no other ray: min over the crossing point of the two legs (each a distance in
        the simply connected cut domain, convex along the ray: golden-section search)."""
        ds, dg = self.distances(s), self.distances(g)
        a, b = (np.asarray(c, float) for c in self.rays[j])

        def f(u):
            x = a + u * (b - a)
            return (self.to_ray_point(s, ds, x, side, j)
                    + self.to_ray_point(g, dg, x, -side, j))

        lo, hi = 0.0, 1.0
        phi = (math.sqrt(5) - 1) / 2
        x1, x2 = hi - phi * (hi - lo), lo + phi * (hi - lo)
        f1, f2 = f(x1), f(x2)
        for _ in range(90):
            if f1 <= f2:
                hi, x2, f2 = x2, x1, f1
                x1 = hi - phi * (hi - lo)
                f1 = f(x1)
            else:
                lo, x1, f1 = x1, x2, f2
                x2 = lo + phi * (hi - lo)
                f2 = f(x2)
        return min(f1, f2, f(0.0), f(1.0))


def _rays(domain, avoid, rng):
    """One ray per hole, from an edge midpoint to the first point of the outer ring it meets
    (no other hole on the way), crossing no ``avoid`` polyline and no other ray; None when
    some hole has none."""
    poly = domain.to_shapely()
    outer = LineString(np.vstack([domain.outer, domain.outer[:1]]))
    boundary = poly.boundary
    avoid = shapely.union_all([LineString(P) for P in avoid])
    rays = []
    for H in domain.holes:
        found = None
        edges = rng.permutation(len(H))
        for e in edges:
            p, q = H[e], H[(e + 1) % len(H)]
            mid = 0.5 * (p + q)
            d = q - p
            normal = np.array([-d[1], d[0]]) / np.hypot(*d)  # out of a clockwise hole
            for turn in rng.permutation(np.linspace(-1.1, 1.1, 9)) + 0.0123:
                c, s_ = math.cos(turn), math.sin(turn)
                u = np.array([c * normal[0] - s_ * normal[1], s_ * normal[0] + c * normal[1]])
                far = LineString([mid + 1e-7 * u, mid + 2 * domain.diameter * u])
                hit = far.intersection(boundary)
                pts = [g for g in getattr(hit, "geoms", [hit]) if not g.is_empty]
                if not pts:
                    continue
                end = min(pts, key=lambda g: Point(mid).distance(g))
                if end.geom_type != "Point" or outer.distance(end) > 1e-9:
                    continue
                ray = LineString([mid, (end.x, end.y)])
                if ray.intersects(avoid) or any(ray.intersects(LineString(r)) for r in rays):
                    continue
                found = (mid, np.array([end.x, end.y]))
                break
            if found is not None:
                break
        if found is None:
            return None
        rays.append(found)
    return rays


def _loop_around(domain, hole, start, direction, gap):
    """A closed polyline around ``hole`` at distance ``gap`` (counter-clockwise for
    direction +1), starting and ending at its point nearest ``start``."""
    ring = Polygon(hole).buffer(gap, join_style="mitre").exterior
    R = np.asarray(ring.coords)[:-1]
    if Polygon(R).exterior.is_ccw != (direction > 0):
        R = R[::-1]
    i = int(np.argmin(np.linalg.norm(R - start, axis=1)))
    R = np.roll(R, -i, axis=0)
    return np.vstack([R, R[:1]])


@pytest.mark.parametrize("name", ["holes3", "holes5", "office"])
def test_a_loop_around_a_hole_keeps_its_winding(name):
    planner, nav, _ = _gallery_case(name)
    domain = planner.domain
    assert _same_loops(planner)
    poly = _covering(domain)
    rng = np.random.default_rng(5)
    pts = gallery.points_inside(domain, 60, seed=21)
    done = 0
    for a, b in zip(pts[:30], pts[30:]):
        for hole_index in range(domain.n_holes):
            H = domain.holes[hole_index]
            gap = 0.2 * float(min(planner.mesh.info["spacing"], 0.1))
            loop_start = Polygon(H).exterior.interpolate(
                Polygon(H).exterior.project(Point(a)))
            # s -> (optimal) -> a point near the hole -> once around -> back -> (optimal) -> g
            near = np.array([loop_start.x, loop_start.y])
            R0 = _loop_around(domain, H, near, +1, gap)
            to_ring = planner.route(a, R0[0], method="optimal").points
            opt = planner.route(a, b, method="optimal").points
            if not (_inside(poly, R0) and _inside(poly, to_ring)):
                continue
            direction = int(rng.choice([-1, 1]))
            R = _loop_around(domain, H, R0[0], direction, gap)
            rays = _rays(domain, [opt, to_ring], rng)
            if rays is None:
                continue
            cut = _CutDomain(domain, rays)
            ray = cut.walls[hole_index]
            cross = np.flatnonzero(_crosses(R[:-1], R[1:], *ray))
            if len(cross) != 1 or any(_crosses(R[:-1], R[1:], *cut.walls[j]).any()
                                      for j in range(len(rays)) if j != hole_index):
                continue
            side = int(np.sign(_orient(ray[0], ray[1], R[cross[0]])))
            P = np.vstack([to_ring, R[1:], to_ring[::-1][1:], opt[1:]])
            assert _inside(poly, P)
            want = cut.through_ray(a, b, hole_index, side)
            T, info = taut(nav, P)
            assert info["length"] == pytest.approx(want, rel=REL), (name, hole_index)
            assert info["length"] > polyline_length(opt) * (1 + 1e-6)
            assert _inside(poly, T)
            np.testing.assert_array_equal(taut_reference(nav, P)[0], T)
            done += 1
        if done >= 8:
            break
    assert done >= 4, done


# --------------------------------------------------------------------------- hand-made

@pytest.fixture(scope="module")
def square():
    """A 3 x 3 square with the square hole [1, 2]^2."""
    d = _square_with_holes([(1, 1), (2, 1), (2, 2), (1, 2)])
    return d, coarse_triangulation(d)


def _both(nav, P):
    A, ia = taut(nav, P)
    B, ib = taut_reference(nav, P)
    np.testing.assert_array_equal(A, B)
    assert ia["length"] == pytest.approx(ib["length"], rel=1e-12)
    return A, ia


def test_single_points_empty_input_and_points_outside(square):
    d, nav = square
    P, info = _both(nav, [(0.5, 0.5)])
    assert P.tolist() == [[0.5, 0.5]] and info["length"] == 0.0
    with pytest.raises(OutsideDomainError, match="starts outside"):
        taut(nav, [(1.5, 1.5)])  # in the hole
    with pytest.raises(OutsideDomainError, match="starts outside"):
        taut(nav, [(-1.0, 0.5), (0.5, 0.5)])
    with pytest.raises(OutsideDomainError, match="segment 1 of the polyline"):
        taut(nav, [(0.5, 0.5), (0.5, 1.5), (2.5, 1.5)])  # straight through the hole
    with pytest.raises(OutsideDomainError, match="segment 0"):
        taut_reference(nav, [(0.5, 0.5), (4.0, 0.5)])
    for bad in ([], [[np.nan, 0.0]], [(0, 1, 2)], "x", [(0.5, 0.5), (0.6, np.inf)]):
        with pytest.raises(ParameterError):
            taut(nav, bad)
        with pytest.raises(ParameterError):
            taut_reference(nav, bad)
    # Only a navmesh: a dense mesh has interior vertices the funnel could wrap around.
    dense = divroute.build(d, vertices=400, coords=8).mesh
    with pytest.raises(ParameterError, match="NavMesh"):
        taut(dense, [(0.5, 0.5), (0.6, 0.5)])
    assert issubclass(OutsideDomainError, DivrouteError)


def test_start_equal_to_goal(square):
    d, nav = square
    s = (0.5, 1.5)
    # Contractible: a point, start and goal.
    P, info = _both(nav, [s, (0.5, 2.5), (0.2, 0.3), s])
    assert P.tolist() == [list(s), list(s)] and info["length"] == 0.0
    P, info = _both(nav, [s, s])
    assert P.tolist() == [list(s), list(s)]
    # Once around the hole: the shortest loop, s -> (1, 2) -> (2, 2) -> (2, 1) -> (1, 1) -> s.
    loop = [s, (0.5, 2.5), (2.5, 2.5), (2.5, 0.5), (0.5, 0.5), s]
    P, info = _both(nav, loop)
    assert P.tolist() == [list(s), [1, 2], [2, 2], [2, 1], [1, 1], list(s)]
    assert info["length"] == pytest.approx(3 + math.sqrt(2), rel=1e-15)
    # Twice around: twice the hole's perimeter plus the legs.
    P, info = _both(nav, loop + loop[1:])
    assert info["length"] == pytest.approx(7 + math.sqrt(2), rel=1e-15)
    assert len(P) == 10


def test_repeated_points_and_points_on_coarse_vertices_and_edges(square):
    d, nav = square
    base = [(0.5, 0.5), (0.5, 2.5), (2.5, 2.5), (2.7, 0.3)]
    want = _both(nav, base)
    rep = [base[0], base[0], base[1], base[1], base[1], base[2], base[3], base[3]]
    got = _both(nav, rep)
    np.testing.assert_array_equal(got[0], want[0])
    # Through coarse vertices (the hole's corner (1, 2), the outer corner (0, 3)) and the
    # midpoints of the coarse interior edges: the same class, the same path.
    V, E = nav.vertices, nav.edges
    B = {tuple(sorted(e)) for e in nav.topology.boundary_edges.tolist()}
    mids = [0.5 * (V[a] + V[b]) for a, b in E.tolist() if (a, b) not in B]
    assert len(mids) == 8  # n + 3 h - 3 interior edges
    via = [(0.5, 0.5), (1.0, 2.0), (0.0, 3.0), (2.5, 2.5), (2.7, 0.3)]
    P, info = _both(nav, via)
    assert info["length"] == pytest.approx(want[1]["length"], rel=1e-15)
    # From each midpoint to coarse vertices (of the hole, of the outer ring) along the
    # optimal path found by the visibility graph: the optimum again, ends kept.
    poly = _covering(d)

    def inside(P, Q):
        return shapely.covers(poly, shapely.linestrings(np.stack([P, Q], axis=1)))

    vg = VisibilityGraph(d, inside)
    for m in mids:
        for v in ((1.0, 2.0), (3.0, 3.0), (2.0, 1.0), (2.7, 0.3)):
            opt = vg.route(m, v, inside)
            Pv, iv = _both(nav, opt.points)
            assert Pv[0].tolist() == m.tolist() and Pv[-1].tolist() == list(v)
            assert iv["length"] == pytest.approx(opt.length, rel=1e-15)
            assert _inside(poly, Pv)


def test_ends_near_walls_and_on_a_reflex_bisector(square):
    d, nav = square
    poly = _covering(d)
    # Start 1e-9 from the outer wall, goal 1e-9 from the hole's wall, going around the hole.
    s, g = (1e-9, 1.5), (2.0 + 1e-9, 1.5)
    P, info = _both(nav, [s, (0.5, 2.5), (2.5, 2.5), g])
    assert P.tolist() == [list(s), [1, 2], [2, 2], list(g)] and _inside(poly, P)
    assert info["length"] == pytest.approx(math.hypot(1 - 1e-9, 0.5) + 1 + math.hypot(1e-9, 0.5),
                                           rel=1e-14)
    # Within the walk's tolerance outside a wall (rounding): accepted, ends kept.
    out = -0.3 * nav.tolerance
    P, info = _both(nav, [(out, 0.2), (out, 2.8), (2.5, 2.8)])
    assert P.tolist() == [[out, 0.2], [1, 2], [2.5, 2.8]]
    # On the bisector of the reflex corner (1, 1) of the hole: both ways round are
    # shortest, and the input's way is the one kept.
    s, g = (0.5, 0.5), (2.5, 2.5)
    up, _ = _both(nav, [s, (0.5, 2.5), g])
    down, _ = _both(nav, [s, (2.5, 0.5), g])
    assert up.tolist() == [list(s), [1, 2], list(g)]
    assert down.tolist() == [list(s), [2, 1], list(g)]
    # Start, reflex vertex and goal collinear: the string touches the corner, unbent.
    s, g = (0.5, 1.0), (1.25, 2.5)
    P, info = _both(nav, [s, (0.2, 2.0), g])
    assert info["length"] == pytest.approx(math.hypot(0.75, 1.5), rel=1e-15)
    assert _inside(poly, P)
    # The walk from the start along the bisector straight into the corner and out again.
    P, info = _both(nav, [s, (1.0, 2.0), (0.5, 2.2), (1.25, 2.5)])
    assert info["length"] == pytest.approx(math.hypot(0.75, 1.5), rel=1e-15)


def test_collinear_reflex_vertices_and_paths_along_boundary_edges():
    # Two holes whose top edges lie on one line y = 2.
    d = _square_with_holes([(1, 1), (2, 1), (2, 2), (1, 2)], [(3, 1), (4, 1), (4, 2), (3, 2)],
                           size=(6.0, 3.0))
    nav = coarse_triangulation(d)
    poly = _covering(d)
    s, g = (0.5, 1.5), (5.5, 1.5)
    want = math.hypot(0.5, 0.5) + 3 + math.hypot(1.5, 0.5)
    for raw in ([s, (0.5, 2.8), (5.5, 2.8), g],                        # over the top
                [s, (1, 2), (2, 2), (3, 2), (4, 2), g],               # along the edges
                [s, (1, 2), (1.5, 2), (2, 2), (2.5, 2), (2.5, 2.9), (4, 2), g]):
        P, info = _both(nav, raw)
        assert info["length"] == pytest.approx(want, rel=1e-15)
        assert _inside(poly, P)
        assert P[1].tolist() == [1, 2] and P[-2].tolist() == [4, 2]
        assert all(p[1] == 2.0 for p in P[1:-1])
    # The optimum agrees.
    planner_free = VisibilityGraph(d, lambda P, Q: shapely.covers(
        poly, shapely.linestrings(np.stack([P, Q], axis=1))))
    opt = planner_free.route(s, g, lambda P, Q: shapely.covers(
        poly, shapely.linestrings(np.stack([P, Q], axis=1))))
    assert opt.length == pytest.approx(want, rel=1e-15)
    # Under both holes instead, along the bottom edges.
    P, info = _both(nav, [s, (0.5, 0.2), (5.5, 0.2), g])
    assert info["length"] == pytest.approx(want, rel=1e-15)


def test_a_hole_of_three_vertices():
    tri = [(1.0, 1.0), (2.0, 1.2), (1.4, 2.0)]
    d = _square_with_holes(tri)
    nav = coarse_triangulation(d)
    assert len(nav.triangles) == 7 + 2 - 2
    poly = _covering(d)
    s, g = (0.5, 1.5), (2.5, 1.5)
    above, _ = _both(nav, [s, (0.5, 2.7), (2.5, 2.7), g])
    below, _ = _both(nav, [s, (0.5, 0.3), (2.5, 0.3), g])
    assert above.tolist() == [list(s), [1.4, 2.0], list(g)]
    assert below.tolist() == [list(s), [1.0, 1.0], [2.0, 1.2], list(g)]
    for P in (above, below):
        assert _inside(poly, P)
    # Around it once (clockwise) and back: the legs to the two corners s sees, and the
    # two edges it does not.
    loop = [s, (0.5, 2.7), (2.5, 2.7), (2.5, 0.3), (0.5, 0.3), s]
    P, info = _both(nav, loop)
    assert P.tolist() == [list(s), [1.4, 2.0], [2.0, 1.2], [1.0, 1.0], list(s)]
    want = (math.dist(s, tri[2]) + math.dist(tri[2], tri[1]) + math.dist(tri[1], tri[0])
            + math.dist(tri[0], s))
    assert info["length"] == pytest.approx(want, rel=1e-15)


def test_a_start_in_the_sliver_the_simplification_cuts_off():
    """A domain vertex 0.4 % of the mesh spacing outside the line of its neighbours is
    dropped from the loops; a start just inside the domain there lies outside the navmesh
    by more than its tolerance, and is taken with the slack (the departure)."""
    k = 3000
    area = 100.0
    from divroute.mesh import mesh_spacing

    h = mesh_spacing(area, k)
    bump = 0.004 * h
    d = divroute.Domain([(0, 0), (5, -bump), (10, 0), (10, 10), (0, 10)],
                        [[(4, 4), (6, 4), (6, 6), (4, 6)]])
    planner = divroute.build(d, vertices=k, coords=10)
    nav = coarse_triangulation(planner.mesh)
    assert nav.n_vertices == 4 + 4
    assert nav.departure == pytest.approx(0.01 * planner.mesh.info["spacing"])
    s, g = (5.0, -0.5 * bump), (5.0, 9.0)
    raw = _Raw(planner.route(s, g, method="mesh"))
    assert raw.reached
    assert nav.find_triangles(np.array([s]), nav.tolerance)[0][0] < 0  # outside the triangles
    P, info = _both(nav, raw.points)
    assert np.array_equal(P[0], s) and np.array_equal(P[-1], g)
    assert _inside(_covering(d), P)
    # A polyline dipping into the sliver between two points of the navmesh: walked with the
    # slack, pulled straight.
    P, info = _both(nav, [(4.0, 1.0), s, (6.0, 1.0)])
    assert info["slack"] == 1 and P.tolist() == [[4.0, 1.0], [6.0, 1.0]]
    # Built from the domain itself, the navmesh holds the sliver.
    own = coarse_triangulation(d)
    assert own.n_vertices == 9 and own.departure == 0.0
    P, info = _both(own, [(4.0, 1.0), s, (6.0, 1.0)])
    assert info["slack"] == 0 and P.tolist() == [[4.0, 1.0], [6.0, 1.0]]
    with pytest.raises(ParameterError, match="departure"):
        coarse_triangulation(d, departure=-1.0)
    # Beyond the slack the polyline is refused.
    with pytest.raises(OutsideDomainError):
        taut(nav, [(5.0, -0.5), (5.0, 2.0)])
    with pytest.raises(OutsideDomainError):
        taut(nav, [(5.0, 2.0), (5.0, -0.5)])


def test_a_reflex_vertex_of_the_domain_is_kept_so_taut_paths_stay_in_the_domain():
    """A vertex within the simplification's tolerance of its neighbours' chord is dropped
    only where that shrinks free space. A hole's top bulging up by ``dent`` (a reflex vertex
    of the domain, an obstacle's corner) is kept: the taut path bends at it, equals the
    domain's optimum, and stays in the domain's own rings (before, the vertex was dropped and
    the path crossed the bump, shorter than the optimum by up to the departure). A dent
    down into the hole (a convex vertex of the free space) is still dropped."""
    k = 3000
    from divroute.mesh import mesh_spacing

    h = mesh_spacing(100.0, k)
    dent = 0.004 * h
    d = divroute.Domain([(0, 0), (10, 0), (10, 10), (0, 10)],
                        [[(2, 4), (8, 4), (8, 6), (5, 6 + dent), (2, 6)]])
    planner = divroute.build(d, vertices=k, coords=10)
    nav = coarse_triangulation(planner.mesh)
    assert nav.n_vertices == 4 + 5
    s, g = (1.0, 5.5), (9.0, 5.5)  # over the hole, bending at the bump
    raw = _Raw(planner.route(s, g, method="astar"))
    P, info = taut(nav, raw.points)
    opt_domain = planner.route(s, g, method="optimal").length
    assert info["length"] == pytest.approx(opt_domain, rel=REL)
    own = coarse_triangulation(d)  # the domain's own rings, no slack
    Q, info = taut(own, raw.points)
    assert info["length"] == pytest.approx(opt_domain, rel=REL)
    dented = divroute.Domain([(0, 0), (10, 0), (10, 10), (0, 10)],
                             [[(2, 4), (8, 4), (8, 6), (5, 6 - dent), (2, 6)]])
    assert coarse_triangulation(divroute.build(dented, vertices=k, coords=10).mesh
                                ).n_vertices == 4 + 4


# --------------------------------------------------------------------------- the pieces

def test_funnel_twins_on_fans_and_strips():
    """The funnel alone: a zig-zag strip and a fan, compiled and plain, against closed
    forms."""
    # A strip of triangles between y = 0 and y = 1: the straight line, no bend.
    top = [(x, 1.0) for x in range(6)]
    bottom = [(x + 0.5, 0.0) for x in range(6)]
    V = np.array(top + bottom)
    portals = []
    for i in range(5):  # crossing left to right: top vertices on the left
        portals += [(i, 6 + i), (i + 1, 6 + i)]
    s, g = (0.1, 0.5), (5.2, 0.5)
    for f in (funnel, funnel_reference):
        assert f(V, portals, s, g).tolist() == [START, GOAL]
    # The goal below the strip's end: bends at the last bottom vertex it must pass.
    g = (5.9, -2.0)
    for f in (funnel, funnel_reference):
        ids = f(V, portals, s, g).tolist()
        assert ids[0] == START and ids[-1] == GOAL and all(6 <= v for v in ids[1:-1])
    np.testing.assert_array_equal(funnel(V, portals, s, g), funnel_reference(V, portals, s, g))
    # No portal: the straight segment.
    assert funnel(V, np.zeros((0, 2), np.int64), s, g).tolist() == [START, GOAL]


def test_trace_twin_and_cancellation_on_a_zigzag(square):
    d, nav = square
    # Back and forth across one coarse edge many times, then on: all of it cancels.
    e = next(tuple(x) for x in nav.edges.tolist()
             if tuple(sorted(x)) not in {tuple(sorted(b))
                                         for b in nav.topology.boundary_edges.tolist()})
    m = 0.5 * (nav.vertices[e[0]] + nav.vertices[e[1]])
    n = nav.vertices[e[1]] - nav.vertices[e[0]]
    n = np.array([-n[1], n[0]]) / np.hypot(*n) * 0.05
    zig = [m + n * (1 if i % 2 else -1) for i in range(11)]
    tris, portals, slack, bad = trace_reference(nav, np.array(zig), nav.triangle_at(*zig[0]))
    assert bad == -1 and slack == 0 and len(portals) == 10
    t, p, dropped = cancel_reference(tris, portals)
    assert dropped == 10 and len(p) == 0 and len(t) == 1
    tt, pp = sleeve(nav, zig)
    np.testing.assert_array_equal(tt, t)
    P, info = _both(nav, zig)
    assert info["crossings"] == 10 and info["cancelled"] == 10 and info["sleeve"] == 0
    assert len(P) == 2


@pytest.mark.parametrize("bad, match", [(np.nan, "not finite"), (1e300, "not a valid domain")])
def test_loops_triangle_cannot_take_are_refused_not_crashed(bad, match):
    """NaN made Triangle crash the process, and a coordinate of 1e300 raised its bare
    RuntimeError: both are the loops' InvalidDomainError now."""
    from divroute.errors import InvalidDomainError
    from divroute.mesh import BoundaryLoops

    outer = np.array([[0, 0], [3, 0], [3, 3], [0, 3]], float)
    outer[1, 0] = bad
    hole = np.array([[1, 1], [1, 2], [2, 2], [2, 1]], float)
    with pytest.raises(InvalidDomainError, match=match):
        coarse_triangulation(BoundaryLoops((outer, hole)))


# --------------------------------------------------------------------------- collinear ends

def _grid_nav():
    """The navmesh of a small grid map: integer vertices, so points at quarters of its edges
    lie on them exactly (cell centres on diagonals, as scenario files give them)."""
    from divroute.maps.raster import grid_to_domain

    rng = np.random.default_rng(5)
    free = rng.random((12, 16)) > 0.2
    free[0, :] = free[-1, :] = True
    dom = grid_to_domain(free, cell=1.0, y_down=True)
    return coarse_triangulation(dom)


def test_start_and_goal_on_one_portal_pull_straight():
    """Both ends on one interior edge, the polyline out through either triangle and back:
    the shortest homotopic path is the segment between them along the edge (it went out to
    the edge's end and back: 4.24 instead of 0 for a route from a point to itself)."""
    nav = _grid_nav()
    V, F = nav.vertices, nav.triangles
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    edges, count = np.unique(E, axis=0, return_counts=True)
    owners = {}
    for t, tri in enumerate(F):
        for a, b in ((0, 1), (1, 2), (2, 0)):
            owners.setdefault(tuple(sorted((int(tri[a]), int(tri[b])))), []).append(t)
    checked = 0
    for a, b in edges[count == 2][::3]:
        A, B = V[a], V[b]
        for t in owners[(int(a), int(b))]:
            c = V[F[t]].mean(axis=0)
            for u, w in ((0.25, 0.75), (0.75, 0.25), (0.5, 0.5), (0.25, 0.5)):
                s, g = A + u * (B - A), A + w * (B - A)
                assert _cross_exact(A, B, s) and _cross_exact(A, B, g)
                P = np.array([s, c, g])
                for pull in (taut, taut_reference):
                    T, info = pull(nav, P)
                    assert info["length"] == pytest.approx(np.linalg.norm(g - s), abs=1e-12)
                    np.testing.assert_array_equal(T[[0, -1]], [s, g])
                checked += 1
    assert checked > 200


def _cross_exact(A, B, C):
    return (B[0] - A[0]) * (C[1] - A[1]) - (C[0] - A[0]) * (B[1] - A[1]) == 0.0


def test_funnel_tightens_onto_a_collinear_end_before_a_side_end():
    """The apex, a portal end and the goal on one line, the goal short of the side's end:
    the path is straight (it bent at the side's farther end)."""
    V = np.array([[2.0, 0.0], [6.0, 6.0], [0.0, 4.0]])
    # apex (start) at (0, 0); portal (left (0, 4), right (6, 6)), then the goal at (3, 3) on
    # the segment from the start to the right end; and the mirror image.
    for portals, goal in (([[2, 1]], (3.0, 3.0)), ([[1, 0]], (3.0, 3.0))):
        for f in (funnel, funnel_reference):
            ids = f(V, np.array(portals), (0.0, 0.0), goal)
            assert ids.tolist() == [START, GOAL], (f.__name__, portals, ids)


PLAIN_MAP = """type octile
height 10
width 20
map
@@@@@@@@@@@@@@@@@@@@
@..................@
@..GGGG....TTTT....@
@..GGGG....TTTT....@
@......SSSS........@
@......SSSS..WWW...@
@..OOO.......WWW...@
@..OOO.............@
@..................@
@@@@@@@@@@@@@@@@@@@@
"""


def test_a_route_from_a_point_to_itself_has_length_zero(tmp_path):
    """Cell centres of a Moving AI map, each routed to itself by every method that pulls
    taut (the mesh walk's went out to an obstacle corner and back from (4.5, 4.5): 4.24)."""
    from divroute.maps.movingai import read_movingai_map

    path = tmp_path / "plain.map"
    path.write_text(PLAIN_MAP)
    planner = divroute.build(read_movingai_map(path), vertices=5000, coords=8)
    planner.build_graph(40)
    xs, ys = np.meshgrid(np.arange(1, 19) + 0.5, np.arange(1, 9) + 0.5)
    centres = np.c_[xs.ravel(), ys.ravel()]
    centres = centres[planner.domain.contains(centres)]
    assert len(centres) > 80
    for p in centres:
        for method in ("mesh", "descent", "graph", "optimal", "astar"):
            res = planner.route(p, p, method=method)
            assert res.reached and res.length == 0.0, (method, p.tolist(), res.length)
