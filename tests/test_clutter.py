"""Cluttered maps: coordinates grouped by proximity (partition rule "clusters") and routing
graphs from the sites' geodesic Voronoi diagram (issue 14, items 1 and 2)."""

from __future__ import annotations

import numpy as np
import pytest

import divroute
from divroute.errors import ModelFileError, ParameterError
from divroute.graphroute import vertex_catchment, voronoi_edges
from divroute.maps.raster import grid_to_domain
from divroute.mesh import BoundaryLoops
from divroute.partition import cluster_partition, make_partition, proximity_groups
from divroute.routing import mesh_geodesic, mesh_geodesics


def random_grid(size=40, blocked=0.08, seed=3):
    G = np.random.default_rng(seed).random((size, size)) > blocked
    G[0, :] = G[-1, :] = G[:, 0] = G[:, -1] = True
    return G


def maze(cells=6, width=3, seed=1):
    """A perfect maze (randomised depth-first search) of cells x cells rooms, corridors
    ``width`` cells wide and walls one cell thick."""
    rng = np.random.default_rng(seed)
    n = cells * (width + 1) + 1
    G = np.zeros((n, n), bool)

    def room(i, j):
        r, c = 1 + i * (width + 1), 1 + j * (width + 1)
        G[r:r + width, c:c + width] = True
        return r, c

    seen = {(0, 0)}
    stack = [(0, 0)]
    room(0, 0)
    while stack:
        i, j = stack[-1]
        nxt = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
               if 0 <= i + di < cells and 0 <= j + dj < cells and (i + di, j + dj) not in seen]
        if not nxt:
            stack.pop()
            continue
        a, b = nxt[rng.integers(len(nxt))]
        r0, c0 = room(i, j)
        r1, c1 = room(a, b)
        G[min(r0, r1):max(r0, r1) + width, min(c0, c1):max(c0, c1) + width] = True
        seen.add((a, b))
        stack.append((a, b))
    return G


@pytest.fixture(scope="module")
def cluttered():
    """A 48 x 48 grid with 10 % blocked cells: over 100 loops, so the default groups."""
    dom = grid_to_domain(random_grid(size=48, blocked=0.1))
    assert len(dom.loops) > 100
    return divroute.build(dom, vertices=8000, sites=60)


# -- grouping by proximity -------------------------------------------------------------------

def test_proximity_groups_are_exact_in_count_deterministic_and_nearest():
    rng = np.random.default_rng(0)
    P = np.concatenate([rng.normal(c, 0.3, (40, 2)) for c in ((0, 0), (5, 0), (0, 5))])
    g = proximity_groups(P, 3)
    assert sorted(set(g.tolist())) == [0, 1, 2]
    np.testing.assert_array_equal(g, proximity_groups(P, 3))
    # Three well separated blobs: one group each.
    for blob in range(3):
        assert len(set(g[40 * blob:40 * blob + 40].tolist())) == 1
    # Lloyd's fixed point: every point is nearest its own group's centre.
    G = proximity_groups(P, 7)
    centre = np.array([P[G == c].mean(axis=0) for c in range(7)])
    own = np.linalg.norm(P - centre[G], axis=1)
    best = np.linalg.norm(P[:, None] - centre[None], axis=2).min(axis=1)
    np.testing.assert_allclose(own, best, atol=1e-12)
    assert np.bincount(proximity_groups(P, len(P))).max() == 1  # one point each
    with pytest.raises(ParameterError):
        proximity_groups(P, 0)


def test_cluster_partition_covers_every_loop_and_bounds_n():
    dom = grid_to_domain(random_grid(blocked=0.1))
    loops = BoundaryLoops(tuple(np.asarray(r) for r in dom.loops))
    for n in (3, 10, 50):
        part = cluster_partition(loops, n)
        assert part.rule == "clusters" and part.n == n
        assert set(part.loop.tolist()) == set(range(len(loops.loops)))  # no loop left out
        assert sorted(set(part.coordinate.tolist())) == list(range(n))
        # A loop's segments are its own coordinates, or the whole loop in one group.
        for li in range(len(loops.loops)):
            cs = part.coordinate[part.loop == li]
            shared = [c for c in cs if (part.coordinate == c).sum() > 1 and
                      len(set(part.loop[part.coordinate == c].tolist())) > 1]
            assert not shared or len(cs) == 1
        # The outer ring is never grouped with a hole.
        outer = set(part.coordinate[part.loop == 0].tolist())
        assert not outer & set(part.coordinate[part.loop != 0].tolist())
        np.testing.assert_allclose(part.segment_lengths.sum(), loops.lengths.sum())
        assert part.segment_lengths.shape == (n,)
    # Enough coordinates for every loop: the uniform split, one coordinate per segment.
    few = grid_to_domain(random_grid(size=20, blocked=0.03))
    fl = BoundaryLoops(tuple(np.asarray(r) for r in few.loops))
    a, b = cluster_partition(fl, 40), make_partition(fl, 40, "uniform")
    assert a.coordinate is None
    np.testing.assert_array_equal(a.arclength, b.arclength)


def test_uniform_with_too_few_coordinates_points_to_clusters():
    dom = grid_to_domain(random_grid(blocked=0.1))
    with pytest.raises(ParameterError, match="clusters"):
        divroute.build(dom, vertices=5000, coords=20, partition="uniform")


def test_grouped_coordinates_are_the_harmonic_measures_of_their_groups(cluttered):
    p = cluttered
    assert p.partition.rule == "clusters" and p.n_coords == 100
    Phi = p.coordinates
    assert np.abs(Phi.sum(axis=1) - 1).max() < 1e-9
    assert Phi.min() > -1e-12
    # Boundary data: 1 on the boundary of the coordinate's segments, 0 elsewhere.
    part, mesh = p.partition, p.mesh
    for li, (verts, s) in enumerate(zip(mesh.loop_vertices, mesh.loop_arclength)):
        seg = part.segment_of(li, s)
        want = part.coordinate[seg]
        got = Phi[verts].argmax(axis=1)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_allclose(Phi[verts, want], 1.0, atol=1e-9)
    # Harmonic inside: the cotangent Laplacian of every column vanishes at interior vertices.
    from divroute.laplacian import cotangent_laplacian

    L = cotangent_laplacian(mesh.vertices, mesh.triangles)
    inner = ~mesh.is_boundary
    R = L @ Phi
    assert np.abs(R[inner]).max() < 1e-9 * max(1.0, np.abs(L.data).max())


def test_grouped_model_round_trips_and_a_corrupt_grouping_is_refused(cluttered, tmp_path):
    import io
    import zipfile

    path = cluttered.save(tmp_path / "c.npz")
    q = divroute.load(path)
    np.testing.assert_array_equal(q.partition.coordinate, cluttered.partition.coordinate)
    np.testing.assert_array_equal(q.partition.segment_lengths,
                                  cluttered.partition.segment_lengths)
    bad = tmp_path / "bad.npz"
    with zipfile.ZipFile(path) as zin, zipfile.ZipFile(bad, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "partition_coordinate.npy":
                arr = np.load(io.BytesIO(data))
                arr[0] = arr.max() + 5  # a coordinate beyond n, leaving gaps
                buf = io.BytesIO()
                np.save(buf, arr)
                data = buf.getvalue()
            zout.writestr(info, data)
    with pytest.raises(ModelFileError, match="partition_coordinate"):
        divroute.load(bad)


def test_routes_arrive_on_a_grouped_map(cluttered):
    p = cluttered
    rng = np.random.default_rng(5)
    V = p.mesh.vertices[~p.mesh.is_boundary]
    for _ in range(30):
        a, b = V[rng.integers(len(V), size=2)]
        for method in ("mesh", "descent", "graph"):
            r = p.route(a, b, method=method)
            assert r.reached, (method, a, b)
            assert p.path_inside(r.points) and p.path_inside(r.raw_points)


# -- geodesic Voronoi graphs -----------------------------------------------------------------

def test_voronoi_edges_join_exactly_the_sites_whose_regions_meet(cluttered):
    p = cluttered
    g, mesh = p.graph, p.mesh
    catch, dist = vertex_catchment(mesh, g.vertices, distances=True)
    E, polylines, cost = voronoi_edges(mesh, g.points, catch, dist)
    # Brute force over the mesh edges.
    meet: dict = {}
    V = mesh.vertices
    for u, v in mesh.topology.edges.tolist():
        a, b = int(catch.site[u]), int(catch.site[v])
        if a != b and a >= 0 and b >= 0:
            c = dist[u] + float(np.linalg.norm(V[u] - V[v])) + dist[v]
            key = (min(a, b), max(a, b))
            meet[key] = min(meet.get(key, np.inf), c)
    assert set(map(tuple, E.tolist())) == set(meet)
    for (a, b), q, c in zip(E, polylines, cost):
        assert c == pytest.approx(meet[(int(a), int(b))], rel=1e-12)  # the cheapest crossing
        np.testing.assert_array_equal(q[0], g.points[a])
        np.testing.assert_array_equal(q[-1], g.points[b])
        inner = q[1:-1]
        # The path between the two sites' vertices runs along mesh edges, of length `cost`.
        np.testing.assert_allclose(np.linalg.norm(np.diff(inner, axis=0), axis=1).sum(), c,
                                   rtol=1e-9)
        assert p.path_inside(q)
    assert g.stats["initial_graph"] == "voronoi"
    assert g.stats["delaunay_edges"] == len(E)
    # Every initial edge is in the graph, its polyline the Voronoi path pulled taut.
    edges = set(map(tuple, g.edges.tolist()))
    assert set(meet) <= edges


@pytest.mark.parametrize("grid", [random_grid(blocked=0.15, seed=8), maze(cells=6, width=3)],
                         ids=["random", "maze"])
def test_voronoi_graphs_pass_the_exhaustive_check(grid):
    p = divroute.build(grid_to_domain(grid), vertices=6000, sites=50)
    res = p.check_greedy()
    assert res["ok"] and res["pairs_checked"] == 50 * 49 and not res["routing_failures"]
    for q in p.graph.polylines:
        assert p.path_inside(q)
    assert p.graph.stats["initial_graph"] == "voronoi"


def test_the_paper_initial_graph_stays_available(cluttered):
    p = cluttered
    g = p.build_graph(40, initial="delaunay")
    assert g.stats["initial_graph"] == "delaunay" and p.check_greedy()["ok"]
    with pytest.raises(ParameterError, match="initial graph"):
        p.build_graph(40, initial="gabriel")
    p.build_graph(60)  # the fixture's graph again, for the tests after this one


def test_batched_geodesics_equal_one_search_per_pair(cluttered):
    p = cluttered
    mesh, vert = p.mesh, p.graph.vertices
    rng = np.random.default_rng(2)
    pairs = [tuple(int(x) for x in rng.choice(len(vert), 2, replace=False)) for _ in range(25)]
    pairs += [(pairs[0][1], pairs[0][0]), (pairs[1][0], pairs[2][1])]
    V = mesh.vertices
    for (a, b), path in zip(pairs, mesh_geodesics(mesh, vert, pairs)):
        assert path[0] == vert[a] and path[-1] == vert[b]
        ref = mesh_geodesic(mesh, int(vert[a]), int(vert[b]))
        length = np.linalg.norm(np.diff(V[path], axis=0), axis=1).sum()
        want = np.linalg.norm(np.diff(V[ref], axis=0), axis=1).sum()
        assert abs(length - want) <= 1e-9 * want
        # Consecutive vertices are mesh neighbours.
        for u, v in zip(path[:-1], path[1:]):
            assert v in mesh.topology.neighbours(int(u))


def test_sites_float32_cannot_tell_apart_are_kept_and_routed_by_distance():
    """Site 3 has site 1's float32 coordinates: d_f = 0 between them and equal values to
    every other site.  Both stay; the order R tells them apart by distance, and greedy
    routing reaches each of them from everywhere."""
    from divroute.divergence import get_divergence
    from divroute.routing import check_greedy
    from divroute.sitegraph import build_site_graph

    P = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.5, 0.5]])
    C = np.array([[0.5, 0.3, 0.2], [0.2, 0.5, 0.3], [0.3, 0.2, 0.5],
                  [0.2, 0.5, 0.3 + 1e-12], [0.4, 0.4, 0.2]])  # site 3 is site 1 in float32
    kw = dict(inside=lambda a, b: np.ones(len(a), bool), geodesics=lambda pairs: [])
    g = build_site_graph(P, C, get_divergence("kl"), vertices=np.arange(5), **kw)
    assert g.m == 5 and g.D[1, 3] == 0 and g.D[3, 1] == 0
    np.testing.assert_array_equal(g.D[1, [0, 2, 4]], g.D[3, [0, 2, 4]])
    assert not g.violations().size and check_greedy(g)["ok"]
    for s in range(5):
        for t in range(5):
            assert g.greedy_route(s, t)[-1] == t
    # Sites 1 and 3 tie in every row (equal columns), so every row holds ranks.
    assert g.stats["tied_rows"] == 5
    np.testing.assert_array_equal(np.sort(g.R, axis=1), np.tile(np.arange(5.0), (5, 1)))


def test_default_vertices_grow_with_a_long_boundary(monkeypatch):
    import divroute.planner as planner

    dom = grid_to_domain(random_grid(size=48, blocked=0.3, seed=4))
    monkeypatch.setattr(planner, "DEFAULT_VERTICES", 1000)
    with pytest.raises(ParameterError, match="the boundary alone needs"):
        divroute.build(dom, vertices=1000, coords=30)  # an explicit count is kept
    p = divroute.build(dom, coords=30)
    boundary = sum(len(L) for L in p.mesh.loops.loops)
    assert boundary > 500 and p.params["vertices"] >= 2 * boundary
    assert int(np.count_nonzero(~p.mesh.is_boundary)) > 0.2 * p.n_vertices  # an interior
    assert p.n_vertices >= boundary
