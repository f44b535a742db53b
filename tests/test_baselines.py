"""Baselines on the dense mesh graph: Dijkstra and A* against networkx and a plain twin."""

import networkx as nx
import numpy as np
import pytest

import divroute
from divroute import gallery
from divroute.baselines.graphsearch import reference_search


@pytest.fixture(scope="module", params=["nonconvex", "holes3", "office"])
def planner(request):
    return divroute.build(request.param, vertices=3000, coords=12)


def _nx_graph(p, s, g, tri):
    V, F = p.mesh.vertices, p.mesh.triangles
    G = nx.Graph()
    A = p.mesh.adjacency.tocoo()
    G.add_weighted_edges_from(zip(A.row.tolist(), A.col.tolist(), A.data.tolist()))
    for c in F[tri[0]]:
        G.add_edge("start", int(c), weight=float(np.linalg.norm(V[c] - s)))
    for c in F[tri[1]]:
        G.add_edge(int(c), "goal", weight=float(np.linalg.norm(V[c] - g)))
    pos = {i: V[i] for i in range(len(V))} | {"start": s, "goal": g}
    return G, pos


@pytest.mark.parametrize("method", ["dijkstra", "astar"])
def test_same_length_and_n_as_networkx(planner, method):
    starts = gallery.points_inside(planner.domain, 20, seed=1)
    goals = gallery.points_inside(planner.domain, 20, seed=2)
    for s, g in zip(starts, goals):
        r = planner.route(s, g, method=method, taut=False)  # the search's own path
        tri, _ = planner.mesh.locate(np.stack([s, g]))
        G, pos = _nx_graph(planner, s, g, tri)
        seen = set()

        def h(u, v, seen=seen, pos=pos):
            seen.add(u)
            return float(np.hypot(*(pos[u] - pos[v]))) if method == "astar" else 0.0

        length = nx.astar_path_length(G, "start", "goal", heuristic=h, weight="weight")
        assert r.length == pytest.approx(length, rel=1e-12)
        # networkx calls the heuristic once for every node it enqueues; ours counts the
        # vertices that got a distance, which are those minus the two end nodes.
        seen.discard("start")
        seen.discard("goal")
        assert r.evaluated == len(seen)
        assert r.reached and r.method == method


def test_plain_twin_and_dijkstra_astar_agree(planner):
    V, F = planner.mesh.vertices, planner.mesh.triangles
    A = planner.mesh.adjacency
    adj = {v: list(zip(A.indices[A.indptr[v]:A.indptr[v + 1]].tolist(),
                       A.data[A.indptr[v]:A.indptr[v + 1]].tolist())) for v in range(len(V))}
    pts = gallery.points_inside(planner.domain, 20, seed=3)
    for s, g in zip(pts[0::2], pts[1::2]):
        tri, _ = planner.mesh.locate(np.stack([s, g]))
        src = {int(c): float(np.linalg.norm(V[c] - s)) for c in F[tri[0]]}
        dst = {int(c): float(np.linalg.norm(V[c] - g)) for c in F[tri[1]]}
        for method in ("dijkstra", "astar"):
            r = planner.route(s, g, method=method, taut=False)  # the search's own path
            best, cost, n = reference_search(adj, V, src, dst, g, method == "astar")
            assert r.length == pytest.approx(cost, rel=1e-12)
            assert r.evaluated == n
        rd = planner.route(s, g, method="dijkstra", taut=False)
        ra = planner.route(s, g, method="astar", taut=False)
        assert rd.length == pytest.approx(ra.length, rel=1e-12)
        assert ra.evaluated <= rd.evaluated
        assert rd.length >= np.linalg.norm(g - s) * (1 - 1e-12)


def test_mesh_search_engine_with_workspaces(planner):
    """MeshSearch directly: the plain twin's cost and N, the topology's CSR, the scratch of
    the caller's workspace (stamped under "astar" / "dijkstra"), and the same answers from a
    used workspace, another one and 4 threads at once."""
    import threading

    from divroute.baselines.graphsearch import MeshSearch
    from divroute.query import Query, Workspace

    V, F = planner.mesh.vertices, planner.mesh.triangles
    T = planner.mesh.topology
    engine = MeshSearch(planner.mesh)
    assert engine.indices is T.indices and engine.weights is T.lengths
    adj = {v: list(zip(T.neighbours(v).tolist(),
                       T.lengths[T.indptr[v]:T.indptr[v + 1]].tolist())) for v in range(len(V))}
    pts = gallery.points_inside(planner.domain, 24, seed=6)
    queries = [Query.locate(planner.mesh, planner.coordinates, s, g, planner.divergence)
               for s, g in zip(pts[0::2], pts[1::2])]
    ws = Workspace(planner.n_vertices)
    first = {}
    for q in queries:
        src = {int(c): float(np.linalg.norm(V[c] - q.start)) for c in F[q.start_tri]}
        dst = {int(c): float(np.linalg.norm(V[c] - q.goal)) for c in F[q.goal_tri]}
        for method in ("dijkstra", "astar"):
            r = engine.search(q, ws, heuristic=method == "astar")
            _, cost, n = reference_search(adj, V, src, dst, q.goal, method == "astar")
            assert r.method == method and r.seconds == 0.0
            assert r.length == pytest.approx(cost, rel=1e-12) and r.evaluated == n
            assert len(ws.touched(method)) == n
            first[id(q), method] = r
    out = {}

    def work(offset):
        own = Workspace(planner.n_vertices)
        for q in queries[offset::4]:
            for method in ("astar", "dijkstra"):
                out[id(q), method] = engine.search(q, own, heuristic=method == "astar")

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for key, r in first.items():
        again = engine.search(queries[[id(q) for q in queries].index(key[0])], ws,
                              heuristic=key[1] == "astar")
        for other in (again, out[key]):
            np.testing.assert_array_equal(other.points, r.points)
            assert other.evaluated == r.evaluated


@pytest.mark.slow
def test_mesh_search_between_two_components_has_no_path():
    from divroute.baselines.graphsearch import MeshSearch
    from divroute.divergence import get_divergence
    from divroute.errors import NoPathError
    from divroute.mesh import Mesh
    from divroute.query import Query, Workspace

    V = np.array([[0, 0], [1, 0], [0, 1], [3, 0], [4, 0], [3, 1]], float)
    mesh = Mesh(V, np.array([[0, 1, 2], [3, 4, 5]]), (), (), None)
    q = Query.locate(mesh, np.full((6, 2), 0.5), (0.3, 0.3), (3.3, 0.3), get_divergence("kl"))
    assert (q.start_tri, q.goal_tri) == (0, 1)
    with pytest.raises(NoPathError, match="no path"):
        MeshSearch(mesh).search(q, Workspace(6), heuristic=True)


def test_optimal_is_shortest_and_straight_when_visible():
    for name in ("nonconvex", "spiral", "holes5", "office"):
        p = divroute.build(name, vertices=4000, coords=20, sites=80)
        poly = p.domain.to_shapely().buffer(1e-9 * p.domain.diameter)
        pts = gallery.points_inside(p.domain, 40, seed=6)
        import shapely

        for s, g in zip(pts[0::2], pts[1::2]):
            opt = p.route(s, g, method="optimal")
            assert poly.covers(shapely.LineString(opt.points))
            np.testing.assert_array_equal(opt.points[0], s)
            np.testing.assert_array_equal(opt.points[-1], g)
            if p.segment_inside(s, g):
                assert opt.length == pytest.approx(np.linalg.norm(g - s), rel=1e-12)
                assert len(opt.points) == 2
            for method in ("mesh", "descent", "graph", "dijkstra", "astar"):
                other = p.route(s, g, method=method).length
                assert opt.length <= other * (1 + 1e-9), (name, method)


def test_harmonic_log_space_arrives_and_plain_double_gets_stuck():
    p = divroute.build("spiral", vertices=8000, coords=20)
    pts = gallery.points_inside(p.domain, 60, seed=2)
    plain_stuck = 0
    for s, g in zip(pts[0::2], pts[1::2]):
        r = p.route(s, g, method="harmonic")
        assert r.reached and r.stuck == 0
        np.testing.assert_array_equal(r.points[-1], g)
        assert r.evaluated == p.n_vertices  # the whole potential per query
        plain = p.route(s, g, method="harmonic", log_space=False)
        plain_stuck += plain.stuck
        if plain.reached:  # same ordering up to rounding ties: same ends
            assert plain.vertices[-1] == r.vertices[-1]
        else:
            assert plain.stuck == 1 and not np.array_equal(plain.points[-1], g)
    # Expected to fail: far from the target 1 - G/G(y) rounds to exactly 1.
    assert plain_stuck > 5


def test_harmonic_fresh_solve_equals_green_function():
    p = divroute.build("holes3", vertices=4000, coords=12)
    a, b = gallery.points_inside(p.domain, 2, seed=0)
    p.route(a, b, method="harmonic")  # builds the planner
    h = p.peek_engine("harmonic")
    assert h.solver is p.solver()  # the build's factor, not a second one
    y = int(np.flatnonzero(~p.mesh.is_boundary)[100])
    u_fresh, _ = h.potential(y, variant="fresh", log_space=False)
    u_green, _ = h.potential(y, variant="green", log_space=False)
    np.testing.assert_allclose(u_fresh, u_green, atol=1e-10)
    # Discrete harmonic away from the target and the boundary.
    from divroute.laplacian import cotangent_laplacian

    L = cotangent_laplacian(p.mesh.vertices, p.mesh.triangles)
    r = L @ u_green
    mask = ~p.mesh.is_boundary
    mask[y] = False
    assert np.abs(r[mask]).max() < 1e-10


METHODS = ("mesh", "descent", "graph", "dijkstra", "astar", "harmonic", "diffusion", "full",
           "optimal")


@pytest.mark.parametrize("name", gallery.names())
def test_every_method_reaches_the_target(name):
    import shapely

    p = divroute.build(name, vertices=3000, coords=20, sites=60)
    poly = p.domain.to_shapely().buffer(1e-9 * p.domain.diameter)
    pts = gallery.points_inside(p.domain, 100, seed=13)
    for s, g in zip(pts[0::2], pts[1::2]):
        lengths = {}
        for method in METHODS:
            r = p.route(s, g, method=method)
            assert r.reached, (name, method, s, g)
            assert r.method == method
            np.testing.assert_array_equal(r.points[0], s)
            np.testing.assert_array_equal(r.points[-1], g)
            assert poly.covers(shapely.LineString(r.points)), (name, method)
            lengths[method] = r.length
        assert lengths["optimal"] <= min(lengths.values()) * (1 + 1e-9)
        assert lengths["dijkstra"] == pytest.approx(lengths["astar"], rel=1e-12)


def test_ompl_peer_paths_stay_inside():
    pytest.importorskip("ompl")
    import shapely

    from divroute.baselines import peers

    dom = gallery.get("holes3")
    poly = dom.to_shapely().buffer(1e-9 * dom.diameter)
    pts = gallery.points_inside(dom, 4, seed=5)
    for planner in peers.PLANNERS:
        for s, g in zip(pts[0::2], pts[1::2]):
            r = peers.plan(dom, s, g, planner=planner, budget=0.3)
            if r.reached:
                assert poly.covers(shapely.LineString(r.points))
                np.testing.assert_allclose(r.points[0], s)
                np.testing.assert_allclose(r.points[-1], g, atol=1e-9)
            else:
                assert r.info["cuts_a_wall"] or len(r.points) == 1
    with pytest.raises(divroute.ParameterError, match="planner"):
        peers.plan(dom, pts[0], pts[1], planner="rrt-connect")


@pytest.fixture(scope="module")
def corridor():
    dom = divroute.Domain([[0, 0], [10, 0], [10, 1], [0, 1]], name="corridor")
    return divroute.build(dom, vertices=3000, coords=8)


def test_diffusion_distance_grows_with_geodesic_distance(corridor):
    """Along a 10 x 1 corridor the diffusion distance is monotone in the geodesic one (a
    constant or zero embedding is not: it makes every distance 0)."""
    from scipy.sparse.csgraph import dijkstra
    from scipy.stats import spearmanr

    from divroute.baselines.diffusion import DiffusionMap

    m = corridor.mesh
    dm = DiffusionMap(m, corridor.domain.width)
    E = dm.embedding
    assert E.shape == (m.n_vertices, 18) and np.isfinite(E).all()
    g = int(np.argmin(np.linalg.norm(m.vertices - [0.5, 0.5], axis=1)))
    geo = dijkstra(m.adjacency, indices=g)
    emb = np.linalg.norm(E - E[g], axis=1)
    assert spearmanr(geo, emb).statistic > 0.99  # measured 0.9994
    means = [emb[b].mean() for b in np.array_split(np.argsort(geo), 20)]
    assert np.all(np.diff(means) > 0) and means[-1] > 50 * means[0]  # measured 200 x


@pytest.mark.parametrize("start, goal, share", [((1, 0.5), (2, 0.5), 0.03),
                                                ((1, 0.5), (4, 0.5), 0.08),
                                                ((2, 0.2), (8, 0.8), 0.15)])
def test_diffusion_search_is_guided_not_breadth_first(corridor, start, goal, share):
    """Best-first search always arrives, so arriving proves nothing; the embedding shows in
    how few vertices it evaluates. Measured: 3.4-3.8 per hop of the path, 50, 149 and 306 of
    the 2922 vertices (1.7, 5.1 and 10.5 %); with a zero embedding the search is breadth-first
    and evaluates 541, 1183 and 2374."""
    r = corridor.route(start, goal, method="diffusion")
    assert r.reached and r.method == "diffusion"
    assert r.evaluated <= 5 * (r.hops + 2)
    assert r.evaluated < share * corridor.n_vertices
