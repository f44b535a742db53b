"""The discrete routing graph: sites, augmentation, greedy routing, routing tables."""

import numpy as np
import pytest
import shapely

import divroute
from divroute import gallery
from divroute.divergence import naive_distance
from divroute.errors import ModelFileError, OutsideDomainError, ParameterError
from divroute.routing import load_table


@pytest.fixture(scope="module", params=gallery.names())
def base(request):
    return {n: divroute.build(request.param, vertices=5000, coords=n) for n in (10, 30)}


def plain_key(graph, t, s):
    """Where site s stands in the order towards target t, the slow, obvious way: t first,
    then d_f, then the distance to site t, then the index (``graph.R`` is this order)."""
    return _key(graph.D, graph.points, t, s)


def _key(D, P, t, s):
    dx, dy = float(P[s, 0]) - float(P[t, 0]), float(P[s, 1]) - float(P[t, 1])
    return (s != t, float(D[t, s]), dx * dx + dy * dy, s)


def plain_violations(graph):
    """Property (7) checked the slow, obvious way, in the order of :func:`plain_key`."""
    bad = []
    for s in range(graph.m):
        nb = graph.neighbours(s).tolist()
        for t in range(graph.m):
            if t != s and not any(plain_key(graph, t, r) < plain_key(graph, t, s) for r in nb):
                bad.append((s, t))
    return bad


@pytest.mark.parametrize("n", [10, 30])
@pytest.mark.parametrize("m", [50, 200])
def test_greedy_property_routes_and_edges(base, n, m):
    p = base[n]
    g = p.build_graph(m, method="random", seed=m + n)
    rep = p.check_greedy()
    assert rep["ok"] and rep["violations"] == [] and rep["routing_failures"] == []
    assert rep["pairs_routed"] == m * (m - 1)
    if m == 50:
        assert plain_violations(g) == []
    # The distances are those of eq. (4) on the stored float32 coordinates (renormalised).
    C = g.coords.astype(np.float64)
    C /= C.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(g.D[3], np.maximum(naive_distance(g.divergence, C[3], C), 0),
                               rtol=1e-9, atol=1e-12)
    assert g.D.min() >= 0 and np.all(np.diag(g.D) == 0)
    # Every ordered pair routes greedily without revisiting a site.
    rng = np.random.default_rng(0)
    for s, t in rng.integers(0, m, (300, 2)):
        path = g.greedy_route(int(s), int(t))
        assert path[0] == s and path[-1] == t
        assert len(set(path.tolist())) == len(path)
        assert all(plain_key(g, t, b) < plain_key(g, t, a) for a, b in zip(path, path[1:]))
    # Every edge lies inside the domain.
    poly = p.domain.to_shapely().buffer(1e-9 * p.domain.diameter)
    assert all(poly.covers(shapely.LineString(q)) for q in g.polylines)
    np.testing.assert_array_equal(g.edges[:, 0] < g.edges[:, 1], True)


def test_augmentation_fixes_a_non_greedy_delaunay_graph():
    p = divroute.build("spiral", vertices=8000, coords=10)
    g = p.build_graph(200, method="random", seed=1)
    assert g.stats["augmented_edges"] > 0
    # The plain constrained Delaunay graph alone is not greedy ...
    from divroute.sitegraph import SiteGraph

    plain = SiteGraph(g.points, g.coords, g.D, g.edges[~g.augmented],
                      np.zeros(int((~g.augmented).sum()), bool),
                      [q for q, a in zip(g.polylines, g.augmented) if not a], g.divergence)
    assert len(plain.violations()) > 0
    # ... and the augmented one is.
    assert len(g.violations()) == 0


def test_export_load_route_identical(tmp_path):
    p = divroute.build("holes5", vertices=6000, coords=20, sites=150)
    path = p.export_table(tmp_path / "table.npz")
    table = load_table(path)
    assert table.m == 150 and table.n_values == 150 * 20 + 150 * 2
    for s, t in np.random.default_rng(2).integers(0, 150, (100, 2)):
        a = p.graph.greedy_route(int(s), int(t))
        b = table.route(int(s), int(t))
        assert b.vertices.tolist() == a.tolist()
    # The table keeps no m x m matrix; the rows it computes are the verified ones, bit for bit.
    assert not any(isinstance(v, np.ndarray) and v.shape == (150, 150)
                   for v in vars(table).values())
    for t in range(150):
        np.testing.assert_array_equal(table.row(t), p.graph.D[t])
    pts = gallery.points_inside(p.domain, 2, seed=4)
    r = table.route(pts[0], pts[1])
    assert r.reached and r.method == "table"
    np.testing.assert_array_equal(r.points[0], pts[0])
    np.testing.assert_array_equal(r.points[-1], pts[1])
    with pytest.raises(ModelFileError):
        load_table(tmp_path / "nope.npz")
    p.save(tmp_path / "model.npz")
    with pytest.raises(ModelFileError, match="not a divroute routing-table"):
        load_table(tmp_path / "model.npz")


def test_graph_saved_with_the_model(tmp_path):
    p = divroute.build("office", vertices=6000, coords=20, sites=100)
    q = divroute.load(p.save(tmp_path / "m.npz"))
    assert q.graph is not None
    np.testing.assert_array_equal(q.graph.edges, p.graph.edges)
    np.testing.assert_array_equal(q.graph.D, p.graph.D)
    assert q.check_greedy()["ok"]


def test_route_between_points_through_the_graph():
    p = divroute.build("office", vertices=6000, coords=30, sites=200)
    poly = p.domain.to_shapely().buffer(1e-9 * p.domain.diameter)
    pts = gallery.points_inside(p.domain, 60, seed=8)
    for s, t in zip(pts[0::2], pts[1::2]):
        r = p.route(s, t, method="graph")
        assert r.reached and r.method == "graph"
        np.testing.assert_array_equal(r.points[0], s)
        np.testing.assert_array_equal(r.points[-1], t)
        assert poly.covers(shapely.LineString(r.points))


def test_routing_tree_is_greedy_next_hop():
    p = divroute.build("holes3", vertices=5000, coords=20, sites=120)
    g = p.graph
    nxt = p.routing_tree(7)
    assert nxt[7] == -1 and np.all(nxt[np.arange(g.m) != 7] >= 0)
    for s in range(g.m):
        if s != 7:
            nb = g.neighbours(s).tolist()
            assert nxt[s] == min(nb, key=lambda r: plain_key(g, 7, r))
            assert plain_key(g, 7, int(nxt[s])) < plain_key(g, 7, s)


def test_fps_sites_cover_evenly_and_user_sites():
    p = divroute.build("holes3", vertices=6000, coords=20)
    g = p.build_graph(100)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(g.points).query(g.points, k=2)
    spacing = np.sqrt(p.domain.area / 100)
    assert d[:, 1].min() > 0.3 * spacing  # no two sites crowd together
    pts = gallery.points_inside(p.domain, 30, seed=3)
    g2 = p.build_graph(pts)
    np.testing.assert_array_equal(g2.points, pts)
    assert p.check_greedy()["ok"]
    np.testing.assert_allclose(g2.coords, np.maximum(p.coordinates_at(pts), 1.2e-38)
                               .astype(np.float32))


def test_bad_sites():
    p = divroute.build("disk", vertices=3000, coords=8)
    with pytest.raises(OutsideDomainError, match=r"site 1 \(2, 0\)"):
        p.build_graph([(0.1, 0.1), (2.0, 0.0)])
    with pytest.raises(ParameterError, match="same point"):
        p.build_graph([(0.1, 0.1), (0.2, 0.2), (0.1, 0.1)])
    with pytest.raises(ParameterError, match="at least 2"):
        p.build_graph([(0.1, 0.1)])
    with pytest.raises(ParameterError, match="at least 2"):
        p.build_graph(1)
    with pytest.raises(ParameterError, match="exceed"):
        p.build_graph(10**6)
    with pytest.raises(ParameterError, match="no routing graph"):
        p.route((0.1, 0.1), (0.2, 0.2), method="graph")


def test_statistics_and_crossings():
    from divroute.sitegraph import edge_crossings

    p = divroute.build("nonconvex", vertices=6000, coords=30, sites=150)
    st = p.graph.stats
    assert st["delaunay_edges"] + st["augmented_edges"] == len(p.graph.edges)
    assert st["max_degree"] == p.graph.degree.max()
    crossings = edge_crossings(p.graph)
    assert crossings >= 0
    if st["augmented_edges"] == 0:
        assert crossings == 0  # a Delaunay graph is planar


def test_local_voronoi_cell_matches_definition_3():
    from divroute.plotting import local_voronoi_cell

    p = divroute.build("holes3", vertices=5000, coords=20, sites=80)
    g = p.graph
    s = 11
    cell = local_voronoi_cell(p, s)
    # Plain check on a sample of vertices: d(z, s) < d(z, r) for all neighbours r.
    rng = np.random.default_rng(0)
    Phi = np.maximum(p.coordinates, 1.2e-38)
    for z in rng.choice(p.n_vertices, 300, replace=False):
        d_s = naive_distance(g.divergence, Phi[z], g.coords[[s]].astype(np.float64))[0]
        d_r = naive_distance(g.divergence, Phi[z], g.coords[g.neighbours(s)].astype(np.float64))
        assert cell[z] == bool(np.all(d_s < d_r))
    # The cell holds no other site (Definition 4) ...
    V = p.mesh.vertices
    others = np.delete(np.arange(g.m), s)
    near = np.argmin(np.linalg.norm(V[:, None] - g.points[others][None], axis=2), axis=0)
    assert not np.any(cell[near] & np.all(V[near] == g.points[others], axis=1))
    # ... and contains the site itself.
    assert cell[g.vertices[s]]


def test_hellinger_graph_and_tree_figure(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from divroute.plotting import plot_graph, plot_local_voronoi, plot_routing_tree, save_figure

    p = divroute.build("holes5", vertices=5000, coords=20)
    g = p.build_graph(100, divergence="hellinger")
    assert g.divergence.name == "hellinger" and p.check_greedy()["ok"]
    fig, ax = plt.subplots()
    lc = plot_routing_tree(p, 5, ax, divergence="hellinger")
    assert len(lc.get_segments()) == g.m - 1
    plot_graph(g, ax)
    plot_local_voronoi(p, 5, ax)
    save_figure(fig, tmp_path / "tree.png")
    assert (tmp_path / "tree.png").read_bytes()[:4] == b"\x89PNG"


def test_routing_order_is_d_f_with_ties_broken_by_distance(rng):
    """routing_order against sorting the plain keys (d_f, distance to site t, index): every
    row orders the sites the same way, rows without a tie are d_f's own, only site t is 0,
    and order_row gives each row alone, bit for bit."""
    from divroute.sitegraph import order_row, routing_order

    m = 40
    P = rng.random((m, 2))
    P[7], P[5], P[9] = (0.0, 0.0), (0.3, 0.4), (-0.4, 0.3)  # 5 and 9: both 0.5 from 7
    D = rng.random((m, m))
    D[:, 20:30] = 0.25  # ties in every row
    D[1, :] = rng.random(m)  # some rows without one
    D[2, :] = rng.random(m)
    D[7, [5, 9]] = 0.5
    np.fill_diagonal(D, 0.0)
    D[3, 4] = 0.0  # d_f cannot tell site 4 from the target 3
    D[11, 12:16] = np.inf  # KL where a site's coordinate is 0: equal infinities
    P[31], D[31, 30] = P[30], 0.0  # site 30 at site 31's very point, d_f 0 too: 31 first
    R = routing_order(D, P)
    for t in range(m):
        want = sorted(range(m), key=lambda s: _key(D, P, t, s))
        assert np.argsort(R[t], kind="stable").tolist() == want
        assert len(set(R[t].tolist())) == m and R[t, t] == 0 and (np.delete(R[t], t) > 0).all()
        np.testing.assert_array_equal(order_row(D[t], P, t), R[t])
    np.testing.assert_array_equal(R[[1, 2]], D[[1, 2]])
    assert R[7, 5] < R[7, 9]  # equal d_f, equal distance: the index decides
    assert R[31, 31] == 0 < R[31, 30] and np.isfinite(R[11]).all()
    assert (R[11, 12:16] > R[11, np.isfinite(D[11])].max()).all()

