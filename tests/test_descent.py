"""Paths on the dense mesh: greedy walks and continuous descent (issue: paths)."""

import pickle
import threading

import numpy as np
import pytest
import shapely

import divroute
from divroute import gallery
from divroute.analytic import disk_harmonic_measure, disk_harmonic_measure_gradient
from divroute.descent import MeshDescent, _Tracer, greedy_walk_reference
from divroute.divergence import get_divergence, naive_distance
from divroute.errors import OutsideDomainError, ParameterError
from divroute.path import polyline_length
from divroute.query import Query, Workspace

PAIRS = 100


@pytest.fixture(scope="module", params=gallery.names())
def planner(request):
    return divroute.build(request.param, vertices=5000, coords=20)


def _pairs(planner, count=PAIRS, seed=11):
    pts = gallery.points_inside(planner.domain, 2 * count, seed=seed)
    return pts[0::2], pts[1::2]


def _engine(planner, **kw):
    return MeshDescent(planner.mesh, planner.coordinates, planner.partition.segment_lengths,
                       **kw)


def _query(planner, start, goal, divergence=None):
    div = planner.divergence if divergence is None else get_divergence(divergence)
    return Query.locate(planner.mesh, planner.coordinates, start, goal, div)


def _route(engine, q, ws, method, **options):
    if method == "mesh":
        return engine.route_mesh(q, ws)
    return engine.route_descent(q, ws, **options)


@pytest.mark.parametrize("method", ["mesh", "descent"])
@pytest.mark.parametrize("divergence", ["kl", "hellinger"])
def test_every_path_arrives_inside_with_right_endpoints(planner, method, divergence):
    poly = planner.domain.to_shapely().buffer(1e-9 * planner.domain.diameter)
    shapely.prepare(poly)
    engine, ws = _engine(planner), Workspace(planner.n_vertices)
    starts, goals = _pairs(planner)
    for s, g in zip(starts, goals):
        r = _route(engine, _query(planner, s, g, divergence), ws, method)
        assert r.reached
        assert r.method == method
        np.testing.assert_array_equal(r.points[0], s)
        np.testing.assert_array_equal(r.points[-1], g)
        assert poly.covers(shapely.LineString(r.points)), f"path leaves the domain: {s}->{g}"
        assert r.length == pytest.approx(polyline_length(r.points), rel=1e-12)
        assert r.length >= np.linalg.norm(g - s) * (1 - 1e-12)
        assert r.hops >= 0 and r.evaluated >= 1
        assert r.seconds == 0.0  # the facade times every method with one clock
        assert r.hops == len(r.points) - 1 or method == "mesh"


@pytest.mark.parametrize("divergence", ["kl", "hellinger"])
def test_mesh_walk_matches_plain_reference(planner, divergence):
    """The numba walk against the plain-Python walk: same vertices, same N, same stuck, and
    the workspace's stamps name exactly the vertices evaluated."""
    div = get_divergence(divergence)
    engine, ws = _engine(planner), Workspace(planner.n_vertices)
    mesh = planner.mesh
    starts, goals = _pairs(planner, 30, seed=5)
    tri, W = mesh.locate(np.concatenate([starts, goals]))
    F = mesh.triangles
    for i in range(30):
        y = np.maximum(W[30 + i] @ planner.coordinates[F[tri[30 + i]]], 1e-300)
        s_cand = mesh.interior_corners(tri[i])
        g_set = mesh.interior_corners(tri[30 + i], ring=True)
        path, ev, stuck = engine.walk(div, y, s_cand, g_set, ws)
        touched = set(ws.touched("mesh").tolist())
        calls = set()

        def dist(v, y=y, calls=calls):
            calls.add(v)
            return naive_distance(div, y, planner.coordinates[[v]])[0]

        ref_path, ref_ev, ref_stuck = greedy_walk_reference(
            lambda v: engine.neighbours(v).tolist(), dist, s_cand, g_set)
        if path.tolist() != ref_path:
            # Only a rounding tie may tell them apart: the fast kernel sums the affine form
            # T . w, the reference the plain formula (4).
            i = next(j for j, (a, b) in enumerate(zip(path.tolist(), ref_path)) if a != b)
            da, db = naive_distance(div, y, planner.coordinates[[path[i], ref_path[i]]])
            assert abs(da - db) <= 1e-12 * abs(db), (i, da, db)
            continue
        assert ev == ref_ev == len(calls)
        assert touched == calls
        assert stuck == ref_stuck
        # Greedy steps strictly lower d_f, except inside the recorded escapes.
        d = naive_distance(div, y, planner.coordinates[path])
        assert np.count_nonzero(np.diff(d) >= 0) <= 50 * stuck
        assert len(set(path.tolist())) == len(path) or stuck > 0


@pytest.mark.parametrize("divergence", ["kl", "rkl", "hellinger", "chi2", "l2"])
def test_mesh_route_in_one_call_equals_its_plain_twin(planner, divergence):
    """route_mesh (walk, legs and length in one compiled call) against route_mesh_reference
    (the walk, then the legs by the mesh walk of segments, then the length): the same
    result bit for bit, the same stamps and epoch, from a used workspace too, also with the
    descent's kernel arrays made (the walk then takes the descent's mesh tuple)."""
    div = get_divergence(divergence)
    engine = _engine(planner)
    ws, ws_ref = Workspace(planner.n_vertices), Workspace(planner.n_vertices)
    starts, goals = _pairs(planner, 60, seed=17)
    V = planner.mesh.vertices
    corners = V[planner.mesh.triangles[:8].ravel()]  # ends on mesh vertices: ties
    starts = np.concatenate([starts, corners[:12]])
    goals = np.concatenate([goals, corners[12:]])
    for i, (s, g) in enumerate(zip(starts, goals)):
        if not planner.domain.contains(np.array([s, g])).all():
            continue
        if i == len(starts) // 2:
            engine.route_descent(_query(planner, s, g, divergence), Workspace(planner.n_vertices))
            assert engine._kernel_arrays is not None
        q = Query.locate(planner.mesh, planner.coordinates, s, g, div)
        r, ref = engine.route_mesh(q, ws), engine.route_mesh_reference(q, ws_ref)
        np.testing.assert_array_equal(r.points, ref.points)
        np.testing.assert_array_equal(r.vertices, ref.vertices)
        assert (r.length, r.hops, r.evaluated, r.stuck, r.reached, r.method, r.info) == (
            ref.length, ref.hops, ref.evaluated, ref.stuck, ref.reached, ref.method, ref.info)
        assert type(r.length) is type(ref.length) and type(r.evaluated) is int
        np.testing.assert_array_equal(ws.touched("mesh"), ws_ref.touched("mesh"))
        assert ws.epoch == ws_ref.epoch



@pytest.mark.parametrize("divergence", ["kl", "hellinger"])
def test_mesh_route_pulled_in_the_same_call_equals_the_walk_then_the_pull(planner, divergence):
    """route_mesh given the navmesh pulls the walk taut in the compiled call that walks
    (_walk_route_taut): the raw path, counts, stamps and epoch of route_mesh without it, and
    the points of divroute.taut.taut of that raw path, bit for bit; route() takes it."""
    from divroute.taut import taut

    div = get_divergence(divergence)
    engine = _engine(planner)
    nav = planner.navmesh()
    ws, ws_ref = Workspace(planner.n_vertices), Workspace(planner.n_vertices)
    starts, goals = _pairs(planner, 40, seed=23)
    pulled = 0
    for s, g in zip(starts, goals):
        q = Query.locate(planner.mesh, planner.coordinates, s, g, div)
        r = engine.route_mesh(q, ws, nav)
        ref = engine.route_mesh(Query.locate(planner.mesh, planner.coordinates, s, g, div),
                                ws_ref)
        np.testing.assert_array_equal(r.raw_points, ref.points)
        np.testing.assert_array_equal(r.vertices, ref.vertices)
        assert (r.raw_length, r.hops, r.evaluated, r.stuck) == (
            ref.length, ref.hops, ref.evaluated, ref.stuck)
        np.testing.assert_array_equal(ws.touched("mesh"), ws_ref.touched("mesh"))
        assert ws.epoch == ws_ref.epoch
        if r.raw_points is not r.points:
            pulled += 1
            P, info = taut(nav, ref.points)
            np.testing.assert_array_equal(r.points, P)
            assert r.length == info["length"]
        t = planner.route(s, g, method="mesh", divergence=div)
        np.testing.assert_array_equal(t.points, r.points)
        np.testing.assert_array_equal(t.raw_points, r.raw_points)
    assert pulled >= len(starts) - 2  # nearly every pull goes through in the same call

def test_compiled_interior_corners_are_the_meshs():
    """The walk's own start and goal vertices (descent._interior_corners: a sort by hand)
    are Mesh.interior_corners, in the same order, for every triangle, with and without
    the ring; a corridor one triangle wide has triangles with no interior vertex near."""
    from divroute.descent import _interior_corners

    outer = [(0, 0), (4, 0), (4, 1.98), (6, 1.98), (6, 0), (10, 0), (10, 4), (6, 4),
             (6, 2.02), (4, 2.02), (4, 4), (0, 4)]
    p = divroute.build(divroute.Domain(outer), vertices=2000, coords=6)
    mesh = p.mesh
    M = _engine(p)._walk_inputs()
    widened = 0
    for t in range(len(mesh.triangles)):
        for ring in (False, True):
            got = _interior_corners(M, t, ring)
            want = mesh.interior_corners(t, ring=ring)
            assert got.dtype == np.int64 and got.tolist() == want.tolist(), (t, ring)
        widened += mesh.is_boundary[mesh.triangles[t]].all()
    assert widened > 0


def test_mesh_route_legs_through_a_corner_in_one_call_and_plain(monkeypatch):
    """Ends in a corridor one triangle wide, next to where it opens into a room: the walk
    starts (ends) on a vertex around the room's reflex corner, and the straight leg would
    leave the mesh, so the leg runs through the corner; the compiled call and the plain twin
    agree, and both kinds of leg occur.  (The mesher now puts vertices in such a corridor,
    see divroute.mesh.triangulate's Passages; they are turned off here to keep the corridor
    bare, as the triangles around a corner of an ear or a leftover chord still are.)"""
    import divroute.mesh as mesh_mod

    monkeypatch.setattr(mesh_mod, "_PASSAGE_ROUNDS", 0)
    outer = [(0, 0), (4, 0), (4, 1.98), (6, 1.98), (6, 0), (10, 0), (10, 4), (6, 4),
             (6, 2.02), (4, 2.02), (4, 4), (0, 4)]
    p = divroute.build(divroute.Domain(outer), vertices=3000, coords=8)
    engine = _engine(p)
    ws, ws_ref = Workspace(p.n_vertices), Workspace(p.n_vertices)
    V = p.mesh.vertices
    rng = np.random.default_rng(1)
    ends = np.column_stack([np.r_[rng.uniform(3.9, 4.1, 10), rng.uniform(5.9, 6.1, 10)],
                            rng.uniform(1.985, 2.015, 20)])
    far = [(1.0, 1.0), (9.0, 3.0)]
    lead = tail = 0
    for e in ends:
        for s, g in [(e, f) for f in far] + [(f, e) for f in far]:
            q = _query(p, s, g)
            r, ref = engine.route_mesh(q, ws), engine.route_mesh_reference(q, ws_ref)
            assert _same(r, ref) and r.length == ref.length and r.hops == ref.hops
            lead += not np.array_equal(r.points[1], V[r.vertices[0]])
            tail += not np.array_equal(r.points[-2], V[r.vertices[-1]])
    assert lead >= 3 and tail >= 3, (lead, tail)


def test_route_result_evaluated_is_independent_count():
    p = divroute.build("holes3", vertices=5000, coords=20)
    starts, goals = _pairs(p, 20, seed=2)
    engine, ws = _engine(p), Workspace(p.n_vertices)
    for s, g in zip(starts, goals):
        q = _query(p, s, g)
        r = engine.route_mesh(q, ws)
        seen = set()

        def dist(v, y=q.target, seen=seen):
            seen.add(v)
            return naive_distance("kl", y, p.coordinates[[v]])[0]

        path, _, _ = greedy_walk_reference(lambda v: engine.neighbours(v).tolist(), dist,
                                           p.mesh.interior_corners(q.start_tri),
                                           p.mesh.interior_corners(q.goal_tri, ring=True))
        assert r.evaluated == len(seen) == len(ws.touched("mesh"))
        assert r.vertices.tolist() == path


def test_descent_evaluated_counts_every_evaluation(monkeypatch):
    p = divroute.build("office", vertices=5000, coords=20)
    counts = {"n": 0}
    orig_coef, orig_value = _Tracer.coef, _Tracer.value
    orig_vd, orig_walk = MeshDescent.vertex_distance, MeshDescent.walk

    def coef(self, phi):
        counts["n"] += 1
        return orig_coef(self, phi)

    def value(self, phi):
        counts["n"] += 1
        return orig_value(self, phi)

    def vd(self, div, y, v):
        out = orig_vd(self, div, y, v)
        counts["n"] += len(out)
        return out

    def walk(self, *a, **kw):
        out = orig_walk(self, *a, **kw)
        counts["n"] += out[1]
        return out

    starts, goals = _pairs(p, 15, seed=9)
    engine, ws = _engine(p), Workspace(p.n_vertices)
    for s, g in zip(starts, goals):
        counts["n"] = 0
        q = _query(p, s, g)
        monkeypatch.setattr(_Tracer, "coef", coef)
        monkeypatch.setattr(_Tracer, "value", value)
        monkeypatch.setattr(MeshDescent, "vertex_distance", vd)
        monkeypatch.setattr(MeshDescent, "walk", walk)
        # The plain twin, whose calls can be counted; the compiled descent gives the same
        # counts (tests/test_descent_kernel.py).
        r = engine.route_descent_reference(q, ws)
        monkeypatch.undo()
        # Every gradient/value evaluation, every vertex distance and the walk's own count.
        assert r.evaluated == counts["n"]


def _same(a, b):
    return (np.array_equal(a.points, b.points) and np.array_equal(a.vertices, b.vertices)
            and a.evaluated == b.evaluated and a.stuck == b.stuck and a.reached == b.reached)


def test_workspace_stamps_belong_to_one_query():
    """Nothing k-sized is reset between queries: a query in a used workspace (after other
    queries and other engines) equals the same query in a fresh one."""
    from divroute.baselines.graphsearch import MeshSearch

    p = divroute.build("holes5", vertices=5000, coords=20)
    mesh_engine, full_named = _engine(p), _engine(p, engine_name="full")
    search = MeshSearch(p.mesh)
    starts, goals = _pairs(p, 12, seed=4)
    queries = [_query(p, s, g) for s, g in zip(starts, goals)]
    fresh = [(mesh_engine.route_mesh(q, Workspace(p.n_vertices)),
              mesh_engine.route_descent(q, Workspace(p.n_vertices))) for q in queries]
    ws = Workspace(p.n_vertices)
    for rnd in range(2):
        for q, (rm, rd) in zip(queries[::-1] if rnd else queries, fresh[::-1] if rnd else fresh):
            assert _same(mesh_engine.route_mesh(q, ws), rm)
            assert len(ws.touched("mesh")) == rm.evaluated
            search.search(q, ws, heuristic=True)
            assert len(ws.touched("mesh")) == 0 and len(ws.touched("astar")) > 0
            assert _same(mesh_engine.route_descent(q, ws), rd)
            r = full_named.route_mesh(q, ws)
            assert r.method == "full" and _same(r, rm) and len(ws.touched("full")) == rm.evaluated


@pytest.mark.slow
def test_threads_share_one_engine():
    """8 threads, each with its own workspace, route on one engine: the results are the
    sequential ones (the numba kernels release the GIL)."""
    p = divroute.build("office", vertices=6000, coords=20)
    engine = _engine(p)
    starts, goals = _pairs(p, 40, seed=8)
    jobs = [(_query(p, s, g, div), method) for s, g in zip(starts, goals)
            for div in ("kl", "hellinger") for method in ("mesh", "descent")]
    ws = Workspace(p.n_vertices)
    want = [_route(engine, q, ws, method) for q, method in jobs]
    got = [None] * len(jobs)

    def work(offset):
        own = Workspace(p.n_vertices)
        for i in range(offset, len(jobs), 8):
            got[i] = _route(engine, *jobs[i][:1], own, jobs[i][1])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(_same(a, b) for a, b in zip(got, want))


def test_engine_pickles_without_its_cache():
    p = divroute.build("spiral", vertices=4000, coords=12)
    engine, ws = _engine(p), Workspace(p.n_vertices)
    s, g = _pairs(p, 1, seed=1)
    q = _query(p, s[0], g[0])
    r = engine.route_mesh(q, ws)
    assert engine.nbytes > 0
    copy = pickle.loads(pickle.dumps(engine))
    assert copy.nbytes == 0 and copy.engine_name == "mesh"
    assert _same(copy.route_mesh(q, Workspace(p.n_vertices)), r)


def _kl_custom(x):
    return -np.log(x)


def test_plain_walk_for_a_custom_divergence_stamps_the_workspace():
    """A custom f (no affine transform) or a target coordinate at 0 takes the plain walk;
    it still stamps what it evaluated, and a custom KL finds the built-in KL's path."""
    from divroute.divergence import custom

    p = divroute.build("holes3", vertices=4000, coords=12)
    engine, ws = _engine(p), Workspace(p.n_vertices)
    div = custom(_kl_custom, name="kl-custom")
    assert div.transform is None
    for s, g in zip(*_pairs(p, 6, seed=3)):
        r = engine.route_mesh(_query(p, s, g, div), ws)
        assert r.reached and len(ws.touched("mesh")) == r.evaluated
        assert r.vertices.tolist() == engine.route_mesh(_query(p, s, g), ws).vertices.tolist()
        q = _query(p, s, g)
        y = q.target.copy()
        y[0] = 0.0  # the plain walk, with +inf where the target has no coordinate
        path, ev, _ = engine.walk(q.divergence, y, p.mesh.interior_corners(q.start_tri),
                                  p.mesh.interior_corners(q.goal_tri, ring=True), ws)
        assert len(ws.touched("mesh")) == ev and len(path) >= 1


def test_final_leg_goes_through_a_corner_when_the_straight_leg_leaves():
    """From a vertex behind a wall, the last leg runs through a corner of the goal's triangle
    (the walk says the straight one leaves the mesh); with no corner joined to the vertex,
    through the triangle's first corner."""
    outer = [[0, 0], [4, 0], [4, 4], [0, 4]]
    wall = [[1, 1.9], [1, 2.1], [3, 2.1], [3, 1.9]]
    p = divroute.build(divroute.Domain(outer, [wall]), vertices=2000, coords=8)
    engine, mesh = _engine(p), p.mesh
    V, F = mesh.vertices, mesh.triangles
    goal = np.array([2.0, 2.3])
    tri = int(mesh.locate(goal)[0][0])
    below = int(np.argmin(np.linalg.norm(V - [2.0, 1.7], axis=1)))
    leg = engine._final_leg(below, tri, goal)
    assert len(leg) == 2 and leg[0][0].tolist() == V[F[tri][0]].tolist()
    np.testing.assert_array_equal(leg[1][0], goal)
    near = int(F[tri][1])
    assert len(engine._final_leg(near, tri, goal)) == 1  # straight


def test_no_stall_next_to_target():
    """Decisions in float64: walks end at the target even when neighbouring distances differ
    by less than float32 resolution, and never cycle."""
    p = divroute.build("disk", vertices=20000, coords=12)
    engine, ws = _engine(p), Workspace(p.n_vertices)
    rng = np.random.default_rng(3)
    for _ in range(40):
        g = rng.uniform(-0.5, 0.5, 2)
        s = g + rng.normal(scale=0.02, size=2)
        r = engine.route_mesh(_query(p, s, g), ws)
        assert r.reached and len(set(r.vertices.tolist())) == len(r.vertices)
        d64 = naive_distance("kl", p.coordinates_at(g), p.coordinates[r.vertices])
        assert np.all(np.diff(d64) < 0) or r.stuck


@pytest.mark.slow
def test_l2_is_trapped_on_the_spiral_and_kl_is_not():
    p = divroute.build("spiral", vertices=5000, coords=30)
    pts = gallery.points_inside(p.domain, 201, seed=3)
    target, sources = pts[0], pts[1:]
    engine, ws = _engine(p), Workspace(p.n_vertices)
    trapped = {div: sum(engine.route_descent(_query(p, s, target, div), ws).stuck > 0
                        for s in sources) for div in ("kl", "l2")}
    assert trapped["kl"] == 0
    assert trapped["l2"] > 20
    # The L2 field has genuine local minima away from the target; KL has its one minimum
    # near the target (plus discrete ones along the corridor's valley).
    crit = p.critical_points(target, divergence="l2")
    far = np.linalg.norm(crit.positions["minima"] - target, axis=1) > 1.0
    assert far.any()


def test_disk_descent_matches_closed_form_path():
    """On the unit disk with few coordinates, the descent path against the same path
    integrated from the closed-form coordinates of Appendix A (RK4 on -grad d_f)."""
    p = divroute.build("disk", vertices=40000, coords=5)
    th = np.arctan2(p.partition_points[:, 1], p.partition_points[:, 0])
    order = np.argsort(th)
    theta = th[order]
    fprime = get_divergence("kl").derivative
    engine, ws = _engine(p), Workspace(p.n_vertices)
    for start, goal in [((-0.6, 0.3), (0.4, -0.2)), ((0.5, 0.5), (-0.3, -0.4))]:
        goal_c = complex(*goal)
        y = disk_harmonic_measure(goal_c, theta)
        r = engine.route_descent(_query(p, start, goal), ws)

        def grad(z, y=y):
            phi = disk_harmonic_measure(z, theta)
            g = disk_harmonic_measure_gradient(z, theta)
            return np.sum(fprime(phi / y) * g)

        z = complex(*start)
        ref = [z]
        ds = 2e-3
        for _ in range(5000):
            if abs(z - goal_c) < 2 * ds:
                break
            k1 = grad(z)
            k1 = -k1 / abs(k1)
            k2 = grad(z + ds / 2 * k1)
            k2 = -k2 / abs(k2)
            k3 = grad(z + ds / 2 * k2)
            k3 = -k3 / abs(k3)
            k4 = grad(z + ds * k3)
            k4 = -k4 / abs(k4)
            z = z + ds / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            ref.append(z)
        ref = np.array([[c.real, c.imag] for c in ref] + [list(goal)])
        hd = shapely.hausdorff_distance(shapely.LineString(r.points), shapely.LineString(ref))
        assert hd < 0.03, hd


def test_critical_points_one_minimum_and_a_saddle_per_hole():
    for name in ("holes3", "holes5"):
        p = divroute.build(name, vertices=8000, coords=30)
        t = gallery.points_inside(p.domain, 1, seed=5)[0]
        c = p.critical_points(t)
        assert len(c.minima) == 1
        assert np.linalg.norm(c.positions["minima"][0] - t) < 0.2
        # Euler: minima - saddles (with multiplicity) = 1 - holes on a field with no maxima.
        assert len(c.maxima) == 0
        assert len(c.minima) - c.multiplicity.sum() == 1 - p.domain.n_holes


def test_critical_points_on_a_known_field():
    p = divroute.build("disk", vertices=3000, coords=8)
    from divroute.critical import critical_points

    x, y = p.mesh.vertices.T
    c = critical_points(p.mesh, x**2 - y**2)  # one saddle at the origin
    assert len(c.saddles) == 1 and np.linalg.norm(c.positions["saddles"][0]) < 0.1
    c = critical_points(p.mesh, (x - 0.3) ** 2 + y**2)
    assert len(c.minima) == 1 and len(c.saddles) == 0 and len(c.maxima) == 0


def test_bad_queries(disk_planner):
    with pytest.raises(OutsideDomainError, match=r"start \(2, 0\) is outside"):
        disk_planner.route((2.0, 0.0), (0.1, 0.1))
    with pytest.raises(OutsideDomainError, match=r"goal \(-1, 0\) is on the boundary"):
        disk_planner.route((0.1, 0.1), (-1.0, 0.0))
    with pytest.raises(ParameterError, match="method"):
        disk_planner.route((0.1, 0.1), (0.2, 0.2), method="teleport")
    with pytest.raises(OutsideDomainError, match="finite"):
        disk_planner.route((np.nan, 0.1), (0.2, 0.2))
    with pytest.raises(ParameterError, match="shape"):
        disk_planner.route((0.1, 0.1, 0.3), (0.2, 0.2))


def test_path_geojson(disk_planner):
    r = disk_planner.route((0.1, 0.1), (-0.3, 0.2), method="descent")
    gj = r.to_geojson()
    assert gj["type"] == "Feature" and gj["geometry"]["type"] == "LineString"
    assert gj["geometry"]["coordinates"][0] == [0.1, 0.1]
    for key in ("length", "hops", "evaluated", "stuck", "seconds", "reached", "method"):
        assert key in gj["properties"]
